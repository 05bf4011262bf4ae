"""Tokenisation in the R2R convention: lower-case, split on non-alphanumerics, keep punctuation."""

from __future__ import annotations

import re

_TOKEN = re.compile(r"[a-z0-9]+|[^\sa-z0-9]")


def tokenize(text: str) -> list[str]:
    """Tokens of ``text``: lower-cased words and numbers, each punctuation mark its own token."""
    return _TOKEN.findall(text.lower())
