"""A fresh Python interpreter as a child process, importing what its parent imports."""

import os
import subprocess
import sys
from collections.abc import Sequence


def start_python(
    code: str, args: Sequence[str] = (), pass_fds: Sequence[int] = (), env: dict | None = None
) -> subprocess.Popen:
    """``python -c code *args`` with the parent's sys.path as PYTHONPATH, stdin closed and
    ``pass_fds`` inherited. ``env`` holds defaults: the parent's environment overrides them.
    Unlike multiprocessing's spawn it never re-runs the parent's __main__ script, and it
    works inside daemonic processes (Dask workers)."""
    environ = {**(env or {}), **os.environ}
    environ["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    return subprocess.Popen(
        [sys.executable, "-c", code, *args],
        pass_fds=tuple(pass_fds),
        env=environ,
        stdin=subprocess.DEVNULL,
    )
