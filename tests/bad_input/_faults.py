"""Fault injection for the resume tests: ``python _faults.py ARGS`` runs ``langnav ARGS`` and sends
this process ``FAULT_SIGNAL`` (default SIGKILL) right after optimiser step ``FAULT_AT_STEP``."""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

# Run as a script, this file sees only its own folder on sys.path: add the repository root so that
# the toy task imports under the one name the tests use (tests.plugins.toy_task).
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from tests.plugins import toy_task  # noqa: E402,F401  (registers "toy")

from langnav.cli.main import main  # noqa: E402
from langnav.training.trainer import Trainer  # noqa: E402

AT = int(os.environ["FAULT_AT_STEP"])
SIGNAL = getattr(signal, os.environ.get("FAULT_SIGNAL", "SIGKILL"))
_step = Trainer._optimizer_step
_count = 0


def _faulty_step(self, *args, **kwargs):
    global _count
    _step(self, *args, **kwargs)
    _count += 1
    if _count == AT:
        os.kill(os.getpid(), SIGNAL)


Trainer._optimizer_step = _faulty_step
sys.exit(main(sys.argv[1:]))
