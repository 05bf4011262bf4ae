"""Vocabulary and the one tokenizer shared by follower, speaker, navigator and listener.

A vocabulary is a plain text file, one token per line; the first lines are the special tokens
``<PAD>`` (id 0), ``<UNK>`` and ``<EOS>`` (and ``<BOS>`` for decoders). Its hash (of the token list)
is stored in every checkpoint so a model is never run with another vocabulary.
"""

from __future__ import annotations

import hashlib
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from langnav.errors import DataError, LangnavError
from langnav.text.tokenizer import tokenize

PAD, UNK, EOS, BOS = "<PAD>", "<UNK>", "<EOS>", "<BOS>"
SPECIALS = (PAD, UNK, EOS, BOS)
"""Special tokens, always the first ids in this order."""


class VocabularyMismatch(LangnavError):
    """A checkpoint was built with a different vocabulary."""


@dataclass
class Tokenizer:
    """Text ↔ ids with a fixed vocabulary (R2R convention; see :func:`tokenize`)."""

    tokens: list[str]

    def __post_init__(self) -> None:
        if list(self.tokens[: len(SPECIALS)]) != list(SPECIALS):
            raise DataError(f"a vocabulary must start with {', '.join(SPECIALS)}")
        self.index = {t: i for i, t in enumerate(self.tokens)}
        if len(self.index) != len(self.tokens):
            dup = next(t for t, c in Counter(self.tokens).items() if c > 1)
            raise DataError(f"duplicate token {dup!r} in vocabulary")

    @property
    def pad_id(self) -> int:
        """Id of ``<PAD>`` (0)."""
        return 0

    @property
    def unk_id(self) -> int:
        """Id of ``<UNK>``."""
        return self.index[UNK]

    @property
    def eos_id(self) -> int:
        """Id of ``<EOS>``."""
        return self.index[EOS]

    @property
    def bos_id(self) -> int:
        """Id of ``<BOS>``."""
        return self.index[BOS]

    def __len__(self) -> int:
        return len(self.tokens)

    @property
    def hash(self) -> str:
        """Content hash of the token list (stored in checkpoints)."""
        return hashlib.sha1("\n".join(self.tokens).encode()).hexdigest()[:16]

    def encode(self, text: str, max_length: int | None = None, *, eos: bool = True) -> list[int]:
        """Token ids of ``text`` (unknown words → ``<UNK>``), truncated, ending in ``<EOS>``."""
        ids = [self.index.get(t, self.unk_id) for t in tokenize(text)]
        if max_length is not None:
            ids = ids[: max_length - (1 if eos else 0)]
        return ids + [self.eos_id] if eos else ids

    def decode(self, ids: Iterable[int]) -> str:
        """Text of ids, stopping at ``<EOS>`` and skipping padding."""
        words = []
        for i in ids:
            i = int(i)
            if i == self.eos_id:
                break
            if i in (self.pad_id, self.bos_id):
                continue
            words.append(self.tokens[i])
        return " ".join(words)

    def check(self, expected_hash: str, *, file: str = "checkpoint") -> None:
        """Raise :class:`VocabularyMismatch` unless this vocabulary has ``expected_hash``."""
        if expected_hash != self.hash:
            raise VocabularyMismatch(
                f"{file}: built with vocabulary {expected_hash}, but the vocabulary given has hash {self.hash}; "
                "use the vocabulary stored in the run folder (vocab.txt)"
            )

    def save(self, path: str | Path) -> None:
        """Write one token per line."""
        Path(path).write_text("".join(f"{t}\n" for t in self.tokens))

    @classmethod
    def load(cls, path: str | Path) -> Tokenizer:
        """Read a vocabulary file (one token per line)."""
        try:
            lines = Path(path).read_text(encoding="utf-8-sig").splitlines()  # a byte-order mark is no token
        except OSError as err:
            raise DataError(f"cannot read vocabulary ({err.strerror or err})", file=path) from None
        except UnicodeDecodeError as err:
            raise DataError(f"not UTF-8 text ({err.reason} at byte {err.start})", file=path) from None
        try:
            return cls([line for line in lines if line != ""])
        except DataError as err:
            raise DataError(err.fault, file=path) from None

    @classmethod
    def build(cls, texts: Iterable[str], *, min_count: int = 5, max_size: int | None = None) -> Tokenizer:
        """Vocabulary of words seen at least ``min_count`` times (most frequent first, ties by word)."""
        counts = Counter(t for text in texts for t in tokenize(text))
        words = sorted((w for w, c in counts.items() if c >= min_count and w not in SPECIALS), key=lambda w: (-counts[w], w))
        if max_size is not None:
            words = words[: max(0, max_size - len(SPECIALS))]
        return cls(list(SPECIALS) + words)


def pad_batch(seqs: Sequence[Sequence[int]], pad_id: int = 0) -> tuple[list[list[int]], list[int]]:
    """Right-pad id sequences to the longest; returns (padded, lengths)."""
    longest = max((len(s) for s in seqs), default=0)
    return [list(s) + [pad_id] * (longest - len(s)) for s in seqs], [len(s) for s in seqs]
