"""Language: the package's one tokenizer (and, later, vocabularies and embeddings)."""

from langnav.text.tokenizer import tokenize

__all__ = ["tokenize"]
