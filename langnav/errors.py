"""Error types shared by every loader and command.

Every error that reaches a user names the file, the record and the fault, so the CLI can print it
as one line and exit non-zero.
"""

from __future__ import annotations

from os import PathLike


class LangnavError(Exception):
    """Base class for errors langnav reports to users (the CLI prints them and exits 2)."""


class DataError(LangnavError, ValueError):
    """A file or record that cannot be used as it is.

    ``str(err)`` reads ``"<file>: <record>: <fault>"`` with the parts that are known.
    """

    def __init__(
        self,
        fault: str,
        *,
        file: str | PathLike[str] | None = None,
        record: str | None = None,
    ) -> None:
        self.fault = fault
        self.file = None if file is None else str(file)
        self.record = record
        parts = [p for p in (self.file, record, fault) if p]
        super().__init__(": ".join(parts))


class InvalidActionError(LangnavError, ValueError):
    """An action the environment cannot take in the current state."""


class InvalidArgumentError(LangnavError, ValueError):
    """An argument of an API call that cannot be honoured: an index out of range, a non-finite angle,
    a sampling request no data can satisfy. The message names the argument, the value and the
    valid range."""
