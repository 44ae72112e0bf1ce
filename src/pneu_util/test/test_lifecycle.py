"""ShutdownSignals and quiet_after_shutdown without a ROS graph."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from pneu_util.lifecycle import ShutdownSignals, quiet_after_shutdown
from pneu_util.stamps import stamp_msg, stamp_ns


def test_first_signal_sets_the_flag_second_interrupts() -> None:
    """SIGTERM then SIGINT: a flag first (callbacks finish), KeyboardInterrupt second; the
    handlers the process had before come back (SIG_IGN for SIGINT in a job started in the
    background by a shell without job control, Python's default handler otherwise)."""
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    stop = ShutdownSignals()
    try:
        assert not stop.requested
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.requested and stop.received == signal.SIGTERM
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
    finally:
        stop.restore()
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def test_interrupt_mode_raises_at_once() -> None:
    """interrupt=True: SIGTERM raises KeyboardInterrupt in the main thread."""
    stop = ShutdownSignals(interrupt=True)
    try:
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGTERM)
    finally:
        stop.restore()


class _Ctx:
    def __init__(self, ok: bool) -> None:
        self._ok = ok

    def ok(self) -> bool:
        return self._ok


class _Node:
    def __init__(self, ok: bool) -> None:
        self.context = _Ctx(ok)

    @quiet_after_shutdown
    def callback(self) -> None:
        raise RuntimeError("Failed to publish: publisher's context is invalid")


def test_quiet_after_shutdown_only_when_the_context_is_gone() -> None:
    """A failing callback is silent once the context is shut down, loud while it is up."""
    assert _Node(ok=False).callback() is None
    with pytest.raises(RuntimeError, match='context is invalid'):
        _Node(ok=True).callback()


def test_stamps_round_trip() -> None:
    """Integer nanoseconds survive the Time message exactly."""
    t_ns = 1_797_430_329_932_972_314
    msg = stamp_msg(t_ns)
    assert (msg.sec, msg.nanosec) == (1_797_430_329, 932_972_314)
    assert stamp_ns(msg) == t_ns


GUARD_SCRIPT = '''
import ctypes, sys, time
from pneu_util.lifecycle import TeardownGuard
block = sys.argv[1]
with TeardownGuard('prog', 3, bound_s=0.3):
    if block == 'sleep':  # blocked, the interpreter lock free
        time.sleep(30)
    elif block == 'locked':  # blocked in C while holding the interpreter lock
        ctypes.PyDLL(None).sleep(30)
time.sleep(1.0)  # past both bounds: the guard is off once the block ended
print('returned')
'''


def _run_guard(block: str) -> tuple[int, str, str, float]:
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, '-c', GUARD_SCRIPT, block], capture_output=True,
                          text=True, timeout=60, env={**os.environ, 'PYTHONFAULTHANDLER': ''})
    return proc.returncode, proc.stdout, proc.stderr, time.monotonic() - t0


def test_teardown_guard_ends_a_hung_teardown_with_the_programs_code() -> None:
    """A teardown blocked for 30 s ends after the 0.3 s bound with the given code and a line
    on stderr; one blocked while holding the interpreter lock ends at twice the bound with
    every thread's stack (exit code 1); one that ends in time is not cut."""
    code, out, err, wall = _run_guard('sleep')
    assert (code, out) == (3, ''), err
    assert err == ('prog: the ROS teardown did not end within 0.3 s after the nodes stopped; '
                   'ending the process without it\n')
    assert wall < 20.0
    code, out, err, wall = _run_guard('locked')
    assert (code, out) == (1, ''), err
    assert 'Timeout (0:00:00.600000)!' in err and 'line 9' in err
    assert wall < 20.0
    code, out, err, _ = _run_guard('none')
    assert (code, out, err) == (0, 'returned\n', '')
