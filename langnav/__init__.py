"""langnav: language-conditioned navigation learning on navigation graphs, CPU-first."""

__version__ = "0.1.0"
