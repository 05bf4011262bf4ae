"""Where the tests find the checkout: one definition, whatever folder a test sits in."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
"""The repository root (``langnav/``, ``configs/``, ``scripts/``, ``vocab/``, ``tests/``)."""
