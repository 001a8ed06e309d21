"""anisph's output on a terminal: numba's highlighted messages must not leave colour codes in
stdout (an MPI rank's stdout is a terminal; `anisph solve --json` writes JSON there)."""

from __future__ import annotations

import os
import pty
import subprocess
import sys


def test_numba_leaves_no_colour_reset_on_a_terminal():
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING"}
    code = "import anisph, numba.core.errors as e; e.termcolor().errmsg('x'); print('{}')"
    master, slave = pty.openpty()
    try:
        subprocess.run(
            [sys.executable, "-c", code],
            stdout=slave,
            stderr=subprocess.DEVNULL,
            check=True,
            env=env,
            timeout=120,
        )
        os.close(slave)
        out = os.read(master, 4096)
    finally:
        os.close(master)
    assert out.strip() == b"{}"
