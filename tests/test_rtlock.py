"""tests/rtlock.py: the machine-wide lock that keeps two suites' real-time flights apart waits for a holder in
another process, gives up (with a warning) after its limit, and is free again after the block."""
import subprocess
import time

import pytest

from conftest import PYTHON
from rtlock import machine_lock

HOLD = ("import fcntl,sys,time; f=open(sys.argv[1],'a'); fcntl.flock(f,fcntl.LOCK_EX); print('held',flush=True); "
        "time.sleep(float(sys.argv[2]))")

pytestmark = pytest.mark.process


def _holder(path, hold_s):
    p = subprocess.Popen([PYTHON, "-c", HOLD, str(path), str(hold_s)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "held"
    return p


def test_waits_for_another_process_then_holds(tmp_path):
    lock = tmp_path / "rt.lock"
    p = _holder(lock, 1.0)
    try:
        t0 = time.monotonic()
        with machine_lock(lock, wait_s=30.0, poll_s=0.05) as held:
            waited = time.monotonic() - t0
            assert held
            assert waited >= 0.8                    # the holder sleeps 1 s after saying 'held'
        assert p.wait(10) == 0
    finally:
        p.kill()


def test_gives_up_after_its_limit_with_a_warning(tmp_path):
    lock = tmp_path / "rt.lock"
    p = _holder(lock, 30.0)
    try:
        t0 = time.monotonic()
        with pytest.warns(UserWarning, match="still held"):
            with machine_lock(lock, wait_s=0.3, poll_s=0.05) as held:
                assert not held
        assert 0.3 <= time.monotonic() - t0 < 10.0
    finally:
        p.kill()
        p.wait()


def test_free_again_after_the_block(tmp_path):
    lock = tmp_path / "rt.lock"
    with machine_lock(lock, wait_s=1.0) as held:
        assert held
    with machine_lock(lock, wait_s=0.0) as again:
        assert again
