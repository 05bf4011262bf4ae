"""The speaker: route → instruction (Fried et al. 2018).

The route is a sequence of steps; each step's feature is what the agent saw in the direction it
took (the candidate's view feature and relative geometry), the mean of the panorama where it stood
and a STOP flag (the last step is the STOP step at the goal). An LSTM encodes the steps; an LSTM
decoder writes the instruction word by word, attending (dot product) over the encoded steps and,
with ``view_attention``, over every view of every step's panorama (each view's feature with its
direction relative to the agent), so a word like "sofa" can look at the view that shows it.

With ``landmark_classes`` > 0 (worlds with object annotations), a landmark head reads every
projected view and predicts, per step, which object categories are on or beside the route there
(max over the 36 views; trained with binary cross-entropy next to the word loss). Decoding then
adds ``grounding * log p(category on the route)`` to the logit of the word that starts each
category's name (``landmark_words``), so the speaker names what it has detected rather than what
the room type makes likely.

Decoding: greedy, sampling (temperature) and beam search; :meth:`Speaker.sequence_log_prob` scores
given instructions (for pragmatic re-ranking, log P(instruction | route); never biased).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from langnav.config import DropoutRate, NonNegFloat, Width


@dataclass
class SpeakerConfig:
    """Architecture of the speaker."""

    word_dim: Width = 128
    """Word embedding size (overridden by pretrained vectors' size)."""
    hidden: Width = 256
    """Route encoder and decoder size."""
    step_dim: Width = 128
    """Size route steps are projected to."""
    dropout: DropoutRate = 0.3
    """Dropout on words, encoded steps and the decoder output."""
    feature_dropout: DropoutRate = 0.2
    """Dropout on the step features."""
    view_attention: bool = True
    """Also attend over the 36 views of every step (landmarks beside the route)."""
    landmark_head: bool = True
    """Give the speaker a landmark head where the world has object annotations (its loss term is
    ``landmark``, weighted by the stage's ``loss_weights``)."""
    grounding: NonNegFloat = 3.0
    """Default decoding bias: ``grounding * log p(landmark)`` on category words (0: off; only
    speakers with a landmark head have one). 3 was chosen on the procedural val_seen routes."""


Memory = tuple[torch.Tensor, torch.Tensor, torch.Tensor | None, torch.Tensor | None, torch.Tensor | None]
"""What the decoder attends over: encoded steps (B, T, H), their mask (B, T), and projected
views (B, T * 36, H) with their mask, or None without view attention; last, a bias (B, vocab)
added to every step's logits, or None."""


class Speaker(nn.Module):
    """Route-to-instruction model (see the module docstring).

    Args:
        config: sizes and dropout.
        vocab_size: number of tokens; id 0 is padding.
        feature_dim: size of one route step's feature.
        view_dim: size of one panorama view (feature + 4 direction values) for view attention.
        bos_id, eos_id: the tokenizer's begin and end tokens.
        embeddings: optional initial word embedding matrix; ``freeze_embeddings`` keeps it fixed.
        landmark_classes: object categories of the landmark head (0: no head).
        landmark_words: (token id, category) pairs the grounding bias applies to.
        max_words: longest instruction decoded by default (tokens, including ``<EOS>``; the
            speaker task's ``text.max_length``).
    """

    def __init__(
        self,
        config: SpeakerConfig,
        vocab_size: int,
        feature_dim: int,
        view_dim: int = 0,
        *,
        bos_id: int,
        eos_id: int,
        embeddings: torch.Tensor | None = None,
        freeze_embeddings: bool = False,
        landmark_classes: int = 0,
        landmark_words: list[tuple[int, int]] | None = None,
        max_words: int,
    ) -> None:
        super().__init__()
        c = self.config = config
        self.bos_id, self.eos_id, self.vocab_size = bos_id, eos_id, vocab_size
        self.max_words = max_words
        self.step_proj = nn.Sequential(nn.Dropout(c.feature_dropout), nn.Linear(feature_dim, c.step_dim), nn.ReLU())
        self.route_lstm = nn.LSTM(c.step_dim, c.hidden, batch_first=True)
        self.init_h = nn.Linear(c.hidden, c.hidden)
        self.init_c = nn.Linear(c.hidden, c.hidden)
        word_dim = embeddings.shape[1] if embeddings is not None else c.word_dim
        self.embedding = nn.Embedding(vocab_size, word_dim, padding_idx=0)
        if embeddings is not None:
            with torch.no_grad():
                self.embedding.weight.copy_(torch.as_tensor(embeddings))
        self.embedding.weight.requires_grad_(not freeze_embeddings)
        self.decoder = nn.LSTM(word_dim, c.hidden, batch_first=True)
        self.attn_proj = nn.Linear(c.hidden, c.hidden, bias=False)
        self.use_views = c.view_attention and view_dim > 0
        if self.use_views:
            self.view_proj = nn.Sequential(nn.Dropout(c.feature_dropout), nn.Linear(view_dim, c.hidden), nn.ReLU())
            self.view_attn_proj = nn.Linear(c.hidden, c.hidden, bias=False)
        self.combine = nn.Linear((3 if self.use_views else 2) * c.hidden, c.hidden)
        self.out = nn.Linear(c.hidden, vocab_size)
        self.drop = nn.Dropout(c.dropout)
        self.landmark_head = nn.Linear(c.hidden, landmark_classes) if self.use_views and landmark_classes > 0 else None
        pairs = torch.tensor(landmark_words or [], dtype=torch.long).reshape(-1, 2)
        self.register_buffer("landmark_words", pairs, persistent=False)

    # ----- landmarks --------------------------------------------------------------------------
    def landmark_logits(self, views: torch.Tensor, *, projected: bool = False) -> torch.Tensor:
        """Per step, logits (B, T, C) that each object category is on or beside the route there
        (``projected``: ``views`` already went through ``view_proj``)."""
        if self.landmark_head is None:
            raise ValueError("this speaker has no landmark head")
        return self.landmark_head(views if projected else self.view_proj(views)).amax(dim=2)

    def grounding_bias(self, views: torch.Tensor, mask: torch.Tensor, weight: float, *, projected: bool = False) -> torch.Tensor | None:
        """(B, vocab) ``weight * log p`` of each landmark word's category somewhere on the route."""
        if weight <= 0 or self.landmark_head is None or len(self.landmark_words) == 0:
            return None
        logits = self.landmark_logits(views, projected=projected).masked_fill(~mask[:, :, None], float("-inf"))
        logp = F.logsigmoid(logits.amax(dim=1))  # (B, C): the best step
        bias = torch.zeros(views.shape[0], self.vocab_size, device=views.device)
        tok, cls = self.landmark_words[:, 0], self.landmark_words[:, 1]
        bias[:, tok] = weight * logp[:, cls]
        return bias

    # ----- encoder / decoder ------------------------------------------------------------------
    def encode(self, route: torch.Tensor, route_len: torch.Tensor, views: torch.Tensor | None = None, grounding: float = 0.0) -> tuple[Memory, tuple[torch.Tensor, torch.Tensor]]:
        """route (B, T, F), route_len (B,), views (B, T, 36, V) → decoder memory and initial state
        (with the grounding bias of weight ``grounding``, see :meth:`grounding_bias`)."""
        x = self.step_proj(route)
        out, _ = self.route_lstm(x)
        rows = torch.arange(route.shape[0], device=route.device)
        last = out[rows, (route_len - 1).clamp(min=0)]
        mask = torch.arange(route.shape[1], device=route.device)[None, :] < route_len[:, None]
        h0 = torch.tanh(self.init_h(last)).unsqueeze(0)
        c0 = self.init_c(last).unsqueeze(0)
        vmem = vmask = bias = None
        if self.use_views:
            if views is None:
                raise ValueError("this speaker attends over the panorama: pass views (see panorama_views)")
            b, t, n, _ = views.shape
            proj = self.view_proj(views)
            vmem = self.drop(proj).reshape(b, t * n, -1)
            vmask = mask[:, :, None].expand(b, t, n).reshape(b, t * n)
            bias = self.grounding_bias(proj, mask, grounding, projected=True)
        return (self.drop(out * mask[:, :, None]), mask, vmem, vmask, bias), (h0, c0)

    @staticmethod
    def _attend(query: torch.Tensor, keys: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        scores = torch.bmm(query, keys.transpose(1, 2)).masked_fill(~mask[:, None, :], float("-inf"))
        return torch.bmm(torch.softmax(scores, dim=2), keys)

    def decode(self, memory: Memory, state: tuple[torch.Tensor, torch.Tensor], inputs: torch.Tensor) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """Logits (B, L, V) of the next word after each of ``inputs`` (B, L); the new state."""
        ctx, mask, vmem, vmask, bias = memory
        h, state = self.decoder(self.drop(self.embedding(inputs)), state)
        parts = [self._attend(self.attn_proj(h), ctx, mask), h]
        if vmem is not None:
            parts.insert(1, self._attend(self.view_attn_proj(h), vmem, vmask))
        mixed = self.drop(torch.tanh(self.combine(torch.cat(parts, dim=2))))
        logits = self.out(mixed)
        return (logits if bias is None else logits + bias[:, None, :]), state

    @staticmethod
    def _repeat(memory: Memory, k: int) -> Memory:
        return tuple(None if m is None else m.repeat_interleave(k, 0) for m in memory)  # type: ignore[return-value]

    def forward(self, route: torch.Tensor, route_len: torch.Tensor, tokens: torch.Tensor, views: torch.Tensor | None = None) -> torch.Tensor:
        """Teacher-forced logits (B, L, V) for target ``tokens`` (B, L; ending in EOS, 0-padded)."""
        memory, state = self.encode(route, route_len, views)
        inputs = torch.cat([torch.full_like(tokens[:, :1], self.bos_id), tokens[:, :-1]], dim=1)
        logits, _ = self.decode(memory, state, inputs)
        return logits

    def sequence_log_prob(self, route: torch.Tensor, route_len: torch.Tensor, tokens: torch.Tensor, lengths: torch.Tensor, views: torch.Tensor | None = None) -> torch.Tensor:
        """log P(tokens | route) of each sequence (B,), summed over its ``lengths`` tokens."""
        logp = F.log_softmax(self.forward(route, route_len, tokens, views), dim=2)
        picked = logp.gather(2, tokens.unsqueeze(2)).squeeze(2)
        real = torch.arange(tokens.shape[1], device=tokens.device)[None, :] < lengths[:, None]
        return (picked * real).sum(1)

    # ----- decoding ---------------------------------------------------------------------------
    @torch.no_grad()
    def generate(
        self,
        route: torch.Tensor,
        route_len: torch.Tensor,
        views: torch.Tensor | None = None,
        *,
        sample: bool = False,
        temperature: float = 1.0,
        max_words: int | None = None,
        min_words: int = 1,
        generator: torch.Generator | None = None,
        grounding: float | None = None,
    ) -> list[list[int]]:
        """Greedy (or sampled) instructions, one token list per route (``<EOS>`` not included).

        ``<EOS>`` is not allowed before ``min_words`` words; ``max_words`` (default: the model's)
        bounds the tokens decoded; ``grounding`` (default: the config's) weighs the landmark bias."""
        max_words = max_words or self.max_words
        memory, state = self.encode(route, route_len, views, self.config.grounding if grounding is None else grounding)
        b = route.shape[0]
        word = torch.full((b, 1), self.bos_id, dtype=torch.long, device=route.device)
        done = torch.zeros(b, dtype=torch.bool, device=route.device)
        out = []
        for t in range(max_words):
            logits, state = self.decode(memory, state, word)
            logits = logits[:, 0]
            if t < min_words:
                logits[:, self.eos_id] = float("-inf")
            if sample:
                nxt = torch.multinomial(torch.softmax(logits / temperature, dim=1), 1, generator=generator).squeeze(1)
            else:
                nxt = logits.argmax(1)
            nxt = nxt.masked_fill(done, self.eos_id)
            out.append(nxt)
            done |= nxt == self.eos_id
            if done.all():
                break
            word = nxt.unsqueeze(1)
        seqs = torch.stack(out, 1).tolist()
        return [s[: s.index(self.eos_id)] if self.eos_id in s else s for s in seqs]

    @torch.no_grad()
    def beam_search(
        self,
        route: torch.Tensor,
        route_len: torch.Tensor,
        views: torch.Tensor | None = None,
        *,
        beam: int = 4,
        max_words: int | None = None,
        min_words: int = 0,
        grounding: float | None = None,
    ) -> list[list[tuple[list[int], float]]]:
        """Beam search: per route, up to ``beam`` (tokens without EOS, log-prob) best first.

        Hypotheses may not end before ``min_words`` words. With a ``grounding`` bias (default:
        the config's) the scores are of the biased distribution; ``max_words`` defaults to the model's."""
        max_words = max_words or self.max_words
        b = route.shape[0]
        memory, (h, c) = self.encode(route, route_len, views, self.config.grounding if grounding is None else grounding)
        k = beam
        # Every route's beam lives in rows b*k .. b*k + k - 1.
        memory = self._repeat(memory, k)
        state = (h.repeat_interleave(k, 1), c.repeat_interleave(k, 1))
        score = torch.full((b, k), float("-inf"), device=route.device)
        score[:, 0] = 0.0  # one live hypothesis at the start
        words = torch.full((b * k, 1), self.bos_id, dtype=torch.long, device=route.device)
        history = torch.zeros((b, k, 0), dtype=torch.long, device=route.device)
        finished: list[list[tuple[list[int], float]]] = [[] for _ in range(b)]
        v = self.vocab_size
        for t in range(max_words):
            logits, state = self.decode(memory, state, words)
            logp = F.log_softmax(logits[:, 0], dim=1).view(b, k, v)
            if t < min_words:
                logp[:, :, self.eos_id] = float("-inf")
            total = (score[:, :, None] + logp).view(b, k * v)
            top, idx = total.topk(2 * k, dim=1)  # room for hypotheses that end here
            src, tok = idx // v, idx % v
            new_score = torch.full((b, k), float("-inf"), device=route.device)
            new_src = torch.zeros((b, k), dtype=torch.long, device=route.device)
            new_tok = torch.zeros((b, k), dtype=torch.long, device=route.device)
            top_l, src_l, tok_l = top.tolist(), src.tolist(), tok.tolist()
            hist_l = history.tolist()
            for i in range(b):
                j = 0
                for s, parent, t in zip(top_l[i], src_l[i], tok_l[i]):
                    if s == float("-inf"):
                        break
                    if t == self.eos_id:
                        if len(finished[i]) < k:
                            finished[i].append((hist_l[i][parent], s))
                    elif j < k:
                        new_score[i, j], new_src[i, j], new_tok[i, j] = s, parent, t
                        j += 1
            # Stop a route's search once its best live hypothesis cannot beat its k-th finished one.
            score = new_score
            for i in range(b):
                if len(finished[i]) >= k and score[i].max().item() <= min(f[1] for f in finished[i]):
                    score[i] = float("-inf")
            if torch.isinf(score).all():
                break
            flat = (torch.arange(b, device=route.device)[:, None] * k + new_src).view(-1)
            state = (state[0][:, flat], state[1][:, flat])
            history = torch.cat([history.view(b * k, -1)[flat].view(b, k, -1), new_tok[:, :, None]], dim=2)
            words = new_tok.view(b * k, 1)
        for i in range(b):
            if not finished[i]:  # nothing ended within max_words: take the live hypotheses
                finished[i] = [(history[i, j].tolist(), float(score[i, j])) for j in range(k) if score[i, j] > float("-inf")]
            finished[i].sort(key=lambda x: -x[1])
            finished[i] = finished[i][:k]
        return finished
