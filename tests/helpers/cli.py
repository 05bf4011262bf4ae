"""Running ``langnav`` in the test's own process."""

from __future__ import annotations

from typing import Any


def run_cli(args: list[Any], capsys: Any, *, fresh: bool = False) -> tuple[int, str, str]:
    """``langnav ARGS`` in this process: (exit code, stdout, stderr, as captured by pytest's
    ``capsys`` since it was last read; ``fresh``: what was captured before is dropped first);
    argparse exits become codes."""
    from langnav.cli.main import main

    if fresh:
        capsys.readouterr()
    try:
        code = main([str(a) for a in args])
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else 1
    out = capsys.readouterr()
    return code, out.out, out.err
