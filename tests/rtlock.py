"""A machine-wide exclusive lock for the real-time flights (tests/conftest.py `_one_realtime_flight_per_machine`):
an flock on a file every suite on the machine names the same way, waited for at most `wait_s`, then given up on with
a warning (a stuck holder must not hang a suite). POSIX only; elsewhere it does nothing."""
from __future__ import annotations

import contextlib
import time
import warnings
from pathlib import Path


@contextlib.contextmanager
def machine_lock(path: Path, wait_s: float, poll_s: float = 0.2):
    """Hold an exclusive flock on `path` for the block; yields True if held, False if given up after wait_s [s]."""
    try:
        import fcntl
    except ImportError:                        # not POSIX: nothing to share the machine with here
        yield False
        return
    with open(path, "a") as f:
        deadline = time.monotonic() + wait_s
        held = False
        while True:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                held = True
                break
            except OSError:
                if time.monotonic() >= deadline:
                    warnings.warn(f"{path} still held after {wait_s:.0f} s: running without it", stacklevel=3)
                    break
                time.sleep(poll_s)
        try:
            yield held
        finally:
            if held:
                fcntl.flock(f, fcntl.LOCK_UN)
