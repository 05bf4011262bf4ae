"""A test helper shared by the REPL tests: an output stream cut at each prompt."""

from __future__ import annotations

import io


class Recorder(io.StringIO):
    """An output stream cut at each prompt: ``chunks[0]`` is the banner, ``replies`` what followed each input line."""

    def __init__(self) -> None:
        super().__init__()
        self.chunks = [""]

    def write(self, text: str) -> int:
        if text == "> ":
            self.chunks.append("")
        else:
            self.chunks[-1] += text
        return super().write(text)

    @property
    def replies(self) -> list[str]:
        return [c.strip("\n") for c in self.chunks[1:]]
