"""Scene-graph object-search policies: a plain graph network over the HZG, and RTNet.

Both extend :class:`~langnav.models.policy.CandidatePolicy` with a graph encoder over the
detector's object *nodes* of the current panorama (:mod:`langnav.tasks.objectnav.scene_graph.detections`) and
the heterogeneous zone graph (:mod:`langnav.tasks.objectnav.scene_graph.hzg`), held as buffers. Its outputs
enter the actor-critic in three places: a per-candidate feature added to the candidate's embedding
(the encoded nodes lying in the candidate's heading sector, averaged, and the strongest tie of
any of them to the goal: the graph's weight between the two categories for the GCN, the relation
head's seven predicted relations for RTNet; and with ``zone_relations`` the zone guidance of
:meth:`SceneGraphPolicy.zone_guidance`: how strongly the goal lies in the zone the sector shows and
in the zones each zone relation leads to from it), a graph embedding added to
the goal embedding (so it reaches the recurrent cell, the STOP head and the critic), and a scalar
of that embedding added to the value.

**Room belief from zones.** The panorama's bag of detected categories is compared with every
zone's centroid; a soft-min over zones (a learned temperature) summed per room type is the belief
``p(room)``, and the graph the encoders use is ``Σ_r p(r) · A_r + I`` (room channels + the
self-connection channel). With a co-occurrence-only graph there are no zones: its one channel.

* ``gcn`` — the plain graph network (Yang et al.'s scene-prior GCN): every category of the goal
  vocabulary is a node with its GloVe vector, its largest detected share now and a goal flag; two
  graph-convolution layers over the row-normalised graph. A detected object's feature is its
  category node's output with its own detection; the graph embedding is the goal node's output.
* ``rtnet`` — the relation-wise transformer: a **node encoder** (self-attention over the detected
  object nodes and a goal token; node = detection share and depth proximity, the box, GloVe of the
  category and a sinusoidal encoding of its direction; the attention logits get a learned multiple
  of the graph between the two categories), an **edge decoder** (cross-attention from edge queries —
  the union box, both categories' GloVe vectors and a sinusoidal edge encoding — to the encoded
  nodes, with self-attention among the queries), and a **relation head** that classifies each edge
  into the HZG's seven directed relations (:meth:`SceneGraphPolicy.relation_loss`, a named loss
  term): an edge between two observed instances learns their own relation (their 3-D positions,
  as the HZG counts them), an edge to a goal the panorama does not show learns the zone graph's
  strength between the two categories (its soft label), which is what the policy reads of it. Queries are one edge from every node
  to the goal and the edges among the ``pair_nodes`` largest nodes. ``attention: false`` replaces
  both attentions by per-token MLPs and mean pooling (the "without attention" ablation).

Layer counts are ``layers: "E-D-H"`` (encoder layers, decoder layers, heads; the reference's
configurations are ``6-6-8`` and ``3-3-4``; the CPU default ``1-1-4``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from langnav.config import Probability, Range, Width
from langnav.models.policy import CandidatePolicy, CandidatePolicyConfig

ZONE_GUIDANCE = ("here", "left", "right", "front", "behind", "near")
"""What :meth:`SceneGraphPolicy.zone_guidance` gives per candidate: the goal's frequency in the
zone of the candidate's sector, then in the zones each zone relation leads to from it (the HZG's
:data:`~langnav.tasks.objectnav.scene_graph.hzg.ZONE_RELATIONS`, in its order)."""


def pair_edges(num_nodes: int, pair_nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) node indices of RTNet's pair edges: every ordered pair among the first (largest)
    ``min(pair_nodes, num_nodes)`` nodes; they follow the ``num_nodes`` edges from each node to the goal."""
    m = min(pair_nodes, num_nodes)
    return np.nonzero(~np.eye(m, dtype=bool))


NODE_FEATURES = 9
"""Per node: share, proximity, box (4), cos and sin of its heading relative to the agent, elevation."""
PE_DIM = 16


@dataclass
class ObjectNavModelConfig(CandidatePolicyConfig):
    """The object-search actor-critic and its optional scene graph."""

    graph: Literal["none", "gcn", "rtnet"] = "none"
    """``none`` (the plain actor-critic), ``gcn`` (HZG + a plain graph network) or ``rtnet``."""
    hzg: str = ""
    """The HZG file (``langnav data hzg --out FILE``); needed unless ``graph`` is ``none``."""
    graph_source: Literal["hzg", "cooccurrence"] = "hzg"
    """``hzg`` (room channels, zones, relations) or ``cooccurrence`` (one room-blind co-occurrence
    channel, no zones, no relations: the co-occurrence-only ablation)."""
    hzg_fraction: Annotated[float, Range(gt=0, le=1)] = 1.0
    """Share of the HZG's edges kept (a seeded draw; 0.25 / 0.5 / 0.75 for the ablation)."""
    attention: bool = True
    """RTNet with self- and cross-attention (false: MLPs and mean pooling)."""
    layers: str = "1-1-4"
    """RTNet ``encoder-decoder-heads`` layer counts (reference: ``6-6-8``, ``3-3-4``)."""
    graph_dim: Width = 64
    """Width of the graph encoder's tokens."""
    pair_nodes: Annotated[int, Range(ge=1, le=256)] = 4
    """RTNet decodes the edges among this many of the largest nodes (beside every node → goal), in
    [1, 256] (more than a graph's nodes means all of them)."""
    graph_dropout: Probability = 0.0
    """Dropout inside the transformer layers."""
    zone_relations: bool = True
    """Read the zone graph's relations for each candidate: how strongly the goal lies in the zone
    that the candidate's heading sector shows, and in the zones left, right, in front, behind and
    near of it (the reference's directional guidance between zones); false for a run saved before
    the setting existed."""

    def invalid_fields(self):
        """``layers`` is E-D-H with positive counts and graph_dim divisible by H."""
        try:
            e, d, h = (int(x) for x in str(self.layers).split("-"))
            ok = e >= 1 and d >= 1 and h >= 1
        except ValueError:
            ok = False
        if not ok:
            yield "layers", f"must be 'E-D-H' with positive integers (encoder layers, decoder layers, heads), e.g. '1-1-4', not {self.layers!r}"
        elif self.graph_dim % h:
            yield "graph_dim", f"must be divisible by the {h} heads of layers {self.layers!r}"

    @property
    def layer_counts(self) -> tuple[int, int, int]:
        """(encoder layers, decoder layers, heads)."""
        e, d, h = (int(x) for x in str(self.layers).split("-"))
        return e, d, h


class BiasedEncoderLayer(nn.Module):
    """A post-norm transformer encoder layer whose attention logits take an additive bias per
    (query, key) pair (the graph prior and the padding); written out because torch's layer takes
    another path in eval mode that mishandles a per-sample mask."""

    def __init__(self, dim: int, heads: int, dropout: float = 0.0) -> None:
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.out = nn.Linear(dim, dim)
        self.ff = nn.Sequential(nn.Linear(dim, 2 * dim), nn.ReLU(), nn.Dropout(dropout), nn.Linear(2 * dim, dim))
        self.norm1, self.norm2 = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        """x (B, S, d); bias (B, S, S) added to every head's logits."""
        B, S, d = x.shape
        q, k, v = self.qkv(x).view(B, S, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        a = F.scaled_dot_product_attention(q, k, v, attn_mask=bias.unsqueeze(1))
        x = self.norm1(x + self.dropout(self.out(a.transpose(1, 2).reshape(B, S, d))))
        return self.norm2(x + self.dropout(self.ff(x)))


def sinusoid(angle: torch.Tensor, elevation: torch.Tensor) -> torch.Tensor:
    """(…, PE_DIM) sinusoidal encoding of a direction: sin/cos of k·heading (k = 1..6) and of
    k·elevation (k = 1, 2)."""
    k = torch.arange(1, 7, dtype=angle.dtype, device=angle.device)
    e = torch.arange(1, 3, dtype=angle.dtype, device=angle.device)
    a = angle.unsqueeze(-1) * k
    b = elevation.unsqueeze(-1) * e
    return torch.cat([a.sin(), a.cos(), b.sin(), b.cos()], -1)


class SceneGraphPolicy(CandidatePolicy):
    """A :class:`CandidatePolicy` with a scene-graph encoder (module docstring).

    Args:
        config: the policy and graph settings; cand_dim, goal_dim, num_actions as the base class.
        adjacency: (R + 1, V, V) graph channels (room types, then self); relations: (V, V, 7);
        zones: (Z, V) centroids; zone_room: (Z,) room index of each; glove: (V, 50) category vectors.
    """

    def __init__(self, config: ObjectNavModelConfig, cand_dim: int, goal_dim: int, *, adjacency: np.ndarray, relations: np.ndarray, zones: np.ndarray, zone_room: np.ndarray, glove: np.ndarray,
                 zone_relations: np.ndarray | None = None, num_actions: int = 6) -> None:
        super().__init__(config, cand_dim, goal_dim, num_actions)
        h, d = config.hidden, config.graph_dim
        Z = len(zone_room)
        # not saved: rebuilt from the HZG the checkpoint carries (and absent from checkpoints before it)
        self.register_buffer("zone_relations", torch.as_tensor(np.zeros((len(ZONE_GUIDANCE) - 1, Z, Z)) if zone_relations is None else zone_relations, dtype=torch.float32), persistent=False)
        self.register_buffer("adjacency", torch.as_tensor(adjacency, dtype=torch.float32))
        self.register_buffer("relations", torch.as_tensor(relations, dtype=torch.float32))
        self.register_buffer("zones", torch.as_tensor(zones, dtype=torch.float32))
        self.register_buffer("zone_room", torch.as_tensor(zone_room, dtype=torch.int64))
        self.register_buffer("glove", torch.as_tensor(glove, dtype=torch.float32))
        self.zone_temperature = nn.Parameter(torch.tensor(0.0))  # log τ
        gdim = self.glove.shape[1]
        self.kind = config.graph
        if config.graph == "gcn":
            self.gcn_in = nn.Linear(gdim + 2, d)
            self.gcn = nn.ModuleList([nn.Linear(d, d) for _ in range(2)])
            self.gcn_self = nn.ModuleList([nn.Linear(d, d) for _ in range(2)])
            self.node_out = nn.Sequential(nn.Linear(d + NODE_FEATURES, d), nn.ReLU())
            out_dim = d
        else:
            enc, dec, heads = config.layer_counts
            self.heads = heads
            self.node_in = nn.Sequential(nn.Linear(NODE_FEATURES + gdim + PE_DIM, d), nn.ReLU(), nn.Linear(d, d))
            self.goal_in = nn.Linear(gdim, d)
            self.edge_in = nn.Sequential(nn.Linear(4 + 2 * gdim + PE_DIM, d), nn.ReLU(), nn.Linear(d, d))
            self.graph_bias = nn.Parameter(torch.ones(enc))
            if config.attention:
                self.encoder = nn.ModuleList([BiasedEncoderLayer(d, heads, config.graph_dropout) for _ in range(enc)])
                self.decoder = nn.TransformerDecoder(nn.TransformerDecoderLayer(d, heads, 2 * d, config.graph_dropout, batch_first=True), dec)
            else:
                self.encoder = nn.ModuleList([nn.Sequential(nn.Linear(d, 2 * d), nn.ReLU(), nn.Linear(2 * d, d)) for _ in range(enc)])
                self.decoder_mlp = nn.Sequential(nn.Linear(2 * d, 2 * d), nn.ReLU(), nn.Linear(2 * d, d))
            self.relation_head = nn.Linear(d, self.relations.shape[-1])
            out_dim = d
        self.to_cand = nn.Linear(out_dim + (1 if config.graph == "gcn" else self.relations.shape[-1]) + (len(ZONE_GUIDANCE) if config.zone_relations else 0), h)
        self.to_goal = nn.Linear(2 * out_dim, h)
        self.to_value = nn.Linear(2 * out_dim, 1)
        self.gates = nn.Parameter(torch.zeros(3))  # cand, goal, value: the fusion starts as the plain actor-critic (ReZero)

    # ----- the graph -----------------------------------------------------------------------------
    def room_graph(self, bag: torch.Tensor) -> torch.Tensor:
        """(B, V, V) the graph under the room belief of each panorama's bag (B, V)."""
        R = self.adjacency.shape[0] - 1
        if self.zones.shape[0] == 0:
            mix = torch.full((bag.shape[0], R), 1.0 / R, device=bag.device)
        else:
            dist = ((bag.unsqueeze(1) - self.zones.unsqueeze(0)) ** 2).sum(-1)  # (B, Z)
            pz = torch.softmax(-dist / self.zone_temperature.exp(), -1)
            mix = torch.zeros(bag.shape[0], R, device=bag.device).index_add_(1, self.zone_room, pz)
        return torch.einsum("br,rij->bij", mix, self.adjacency[:R]) + self.adjacency[R]

    def graph_features(self, node_cat: torch.Tensor, node_feat: torch.Tensor, node_cand: torch.Tensor, goal_cat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Per-candidate features (…, K, d), the graph embedding (…, 2d) and the decoded edges'
        relation logits with their (a, b) categories (for :meth:`relation_loss`), over any leading dims."""
        lead = node_cat.shape[:-1]
        N = node_cat.shape[-1]
        cat = node_cat.reshape(-1, N)
        feat = node_feat.reshape(-1, N, NODE_FEATURES)
        goal = goal_cat.reshape(-1)
        B, V = cat.shape[0], self.glove.shape[0]
        mask = cat >= 0
        safe = cat.clamp(min=0)
        bag = torch.zeros(B, V, device=mask.device).scatter_reduce_(1, safe, mask.float(), reduce="amax")  # padding (clamped to 0) must not erase category 0
        graph = self.room_graph(bag)
        if self.kind == "gcn":
            nodes, prior, emb, extra = self._gcn(safe, mask, feat, goal, graph)
        else:
            nodes, prior, emb, extra = self._rtnet(safe, mask, feat, goal, graph)
        cand = node_cand.reshape(B, -1, N)
        inside = (cand > 0).unsqueeze(-1)  # (B, K, N, 1)
        strongest = torch.where(inside, prior.unsqueeze(1), torch.zeros((), device=prior.device)).amax(2)  # (B, K, P): the strongest tie to the goal in each candidate's sector
        parts = [torch.bmm(cand, nodes), strongest]
        if self.config.zone_relations:
            parts.append(self.zone_guidance(cand > 0, F.one_hot(safe, V).float() * mask.unsqueeze(-1), goal))
        per_cand = torch.cat(parts, -1)
        return per_cand.reshape(*lead, -1, per_cand.shape[-1]), emb.reshape(*lead, -1), extra

    def zone_guidance(self, inside: torch.Tensor, onehot: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """(B, K, 6) :data:`ZONE_GUIDANCE` of each candidate: the zone its heading sector shows (a
        soft assignment of the sector's bag of categories to the zone centroids, the room belief's
        temperature) and the goal's frequency in that zone and in the zones each zone relation
        leads to from it; zeros for a sector without detections, or a graph without zones.
        ``inside`` (B, K, N): the nodes in each candidate's sector; ``onehot`` (B, N, V) their
        categories; ``goal`` (B,)."""
        B, K = inside.shape[:2]
        if self.zones.shape[0] == 0:
            return inside.new_zeros(B, K, len(ZONE_GUIDANCE), dtype=torch.float32)
        bag = torch.bmm(inside.float(), onehot).clamp(max=1.0)  # (B, K, V)
        dist = (bag * bag).sum(-1, keepdim=True) - 2 * bag @ self.zones.t() + (self.zones * self.zones).sum(-1)  # (B, K, Z)
        pz = torch.softmax(-dist / self.zone_temperature.exp(), -1)
        g = self.zones[:, goal].t()  # (B, Z): the goal's frequency in each zone
        here = (pz * g.unsqueeze(1)).sum(-1, keepdim=True)
        led = torch.einsum("bkz,rzy,by->bkr", pz, self.zone_relations, g)
        return torch.cat([here, led], -1) * inside.any(-1, keepdim=True)

    def _gcn(self, cat, mask, feat, goal, graph):
        B, N = cat.shape
        V = self.glove.shape[0]
        share = torch.zeros(B, V, device=feat.device).scatter_reduce_(1, cat, feat[..., 0] * mask, reduce="amax")
        is_goal = F.one_hot(goal, V).float()
        x = torch.cat([self.glove.expand(B, -1, -1), share.unsqueeze(-1), is_goal.unsqueeze(-1)], -1)
        norm = graph / graph.sum(-1, keepdim=True).clamp(min=1e-6)
        hdn = F.relu(self.gcn_in(x))
        for lin, slf in zip(self.gcn, self.gcn_self):
            hdn = F.relu(slf(hdn) + torch.bmm(norm, lin(hdn)))
        rows = torch.arange(B, device=feat.device)
        node = torch.gather(hdn, 1, cat.unsqueeze(-1).expand(-1, -1, hdn.shape[-1]))
        nodes = self.node_out(torch.cat([node, feat], -1)) * mask.unsqueeze(-1)
        pooled = nodes.sum(1) / mask.sum(1, keepdim=True).clamp(min=1)
        tie = torch.gather(norm, 1, cat.unsqueeze(-1).expand(-1, -1, V)).gather(2, goal.view(B, 1, 1).expand(-1, N, 1))  # graph weight node -> goal
        return nodes, tie * mask.unsqueeze(-1), torch.cat([hdn[rows, goal], pooled], -1), None

    def _rtnet(self, cat, mask, feat, goal, graph):
        B, N = cat.shape
        cfg = self.config
        angle = torch.atan2(feat[..., 7], feat[..., 6])
        pe = sinusoid(angle, feat[..., 8])
        g_cat = self.glove[cat]
        g_goal = self.glove[goal]
        tokens = torch.cat([self.goal_in(g_goal).unsqueeze(1), self.node_in(torch.cat([feat, g_cat, pe], -1))], 1)  # (B, 1 + N, d)
        pad = torch.cat([torch.zeros(B, 1, dtype=torch.bool, device=mask.device), ~mask], 1)
        cats = torch.cat([goal.unsqueeze(1), cat], 1)
        prior = torch.gather(graph, 1, cats.unsqueeze(-1).expand(-1, -1, graph.shape[-1]))
        prior = torch.gather(prior, 2, cats.unsqueeze(1).expand(-1, cats.shape[1], -1))  # (B, S, S)
        for i, layer in enumerate(self.encoder):
            if cfg.attention:
                tokens = layer(tokens, (self.graph_bias[i] * prior).masked_fill(pad.unsqueeze(1), float("-inf")))
            else:
                tokens = tokens + layer(tokens)
        tokens = tokens.masked_fill(pad.unsqueeze(-1), 0.0)
        # edge queries: every node -> goal, then the pairs among the largest `pair_nodes`
        ia, ib = (torch.as_tensor(x) for x in pair_edges(N, cfg.pair_nodes))
        box = feat[..., 2:6]
        union = torch.cat([torch.minimum(box[:, ia, :2], box[:, ib, :2]), torch.maximum(box[:, ia, 2:], box[:, ib, 2:])], -1)
        q_goal = torch.cat([box, g_cat, g_goal.unsqueeze(1).expand(-1, N, -1), pe], -1)
        q_pair = torch.cat([union, g_cat[:, ia], g_cat[:, ib], sinusoid(angle[:, ib] - angle[:, ia], feat[:, ib, 8] - feat[:, ia, 8])], -1)
        queries = self.edge_in(torch.cat([q_goal, q_pair], 1))
        q_mask = torch.cat([mask, mask[:, ia] & mask[:, ib]], 1)
        if cfg.attention:
            q_pad = ~q_mask
            q_pad[:, 0] = False  # a panorama without detections: keep one (finite) query so no row is all padding
            edges = self.decoder(queries, tokens, tgt_key_padding_mask=q_pad, memory_key_padding_mask=pad)
        else:
            mem = tokens.sum(1, keepdim=True) / (~pad).sum(1, keepdim=True).unsqueeze(-1)
            edges = queries + self.decoder_mlp(torch.cat([queries, mem.expand_as(queries)], -1))
        edges = edges.masked_fill(~q_mask.unsqueeze(-1), 0.0)
        to_goal = edges[:, :N]
        pooled = to_goal.sum(1) / mask.sum(1, keepdim=True).clamp(min=1)
        a = torch.cat([cat, cat[:, ia]], 1)
        b = torch.cat([goal.unsqueeze(1).expand(-1, N), cat[:, ib]], 1)
        logits = self.relation_head(edges)
        prior = torch.sigmoid(logits[:, :N]) * mask.unsqueeze(-1)  # each node's predicted relations to the goal
        return to_goal, prior, torch.cat([tokens[:, 0], pooled], -1), (logits, a, b, q_mask)

    def relation_loss(self, node_cat: torch.Tensor, node_feat: torch.Tensor, node_cand: torch.Tensor, goal_cat: torch.Tensor, relation_target: torch.Tensor,
                      relation_known: torch.Tensor) -> torch.Tensor:
        """Binary cross-entropy of the relation head's logits on every decoded edge (RTNet only),
        against ``relation_target`` (B, E, 7: the relations of the observed instances, or for an
        edge to an unseen goal the HZG's strength between the two categories), over the channels
        ``relation_known`` (B, E, 7) marks; edges in the order of :func:`pair_edges` (every node
        to the goal, then the pairs)."""
        if self.kind != "rtnet":
            raise ValueError("relation_loss needs graph: rtnet")
        _, _, (logits, _, _, valid) = self.graph_features(node_cat, node_feat, node_cand, goal_cat)
        weight = relation_known.float() * valid.unsqueeze(-1)
        loss = F.binary_cross_entropy_with_logits(logits, relation_target.float(), reduction="none")
        return (loss * weight).sum() / weight.sum().clamp(min=1)

    # ----- the actor-critic ----------------------------------------------------------------------
    def _encode(self, cand, cand_mask, goal, node_cat=None, node_feat=None, node_cand=None, goal_cat=None):
        c, g, pooled, _ = super()._encode(cand, cand_mask, goal)
        per_cand, emb, _ = self.graph_features(node_cat, node_feat, node_cand, goal_cat)
        c = (c + self.gates[0] * self.to_cand(per_cand)) * cand_mask.unsqueeze(-1)
        pooled = c.sum(-2) / cand_mask.sum(-1, keepdim=True).clamp(min=1)
        return c, g + self.gates[1] * self.to_goal(emb), pooled, self.gates[2] * self.to_value(emb).squeeze(-1)
