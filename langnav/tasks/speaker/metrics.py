"""Speaker metrics: corpus BLEU-4 against every reference instruction of a route (sacrebleu)."""

from __future__ import annotations

from collections.abc import Sequence

from langnav.text.tokenizer import tokenize
from langnav.text.vocab import UNK


def _words(text: str) -> str:
    # The R2R tokenizer on both sides; a decoded <UNK> stays one (wrong) word.
    return " ".join(tokenize(text.replace(UNK, " unk ")))


def bleu4(hypotheses: Sequence[str], references: Sequence[Sequence[str]]) -> float:
    """Corpus BLEU-4 (0–100) of one hypothesis per route against all of that route's references.

    Hypotheses and references go through the R2R tokenizer (lower case, punctuation split off);
    routes may have different numbers of references.
    """
    from sacrebleu.metrics import BLEU

    if len(hypotheses) != len(references):
        raise ValueError(f"{len(hypotheses)} hypotheses but {len(references)} reference lists")
    if not hypotheses:
        return 0.0
    width = max(len(r) for r in references)
    streams = [[_words(r[k]) if k < len(r) else None for r in references] for k in range(width)]
    return float(BLEU(tokenize="none").corpus_score([_words(h) for h in hypotheses], streams).score)
