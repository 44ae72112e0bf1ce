"""ShutdownSignals and quiet_after_shutdown without a ROS graph."""

from __future__ import annotations

import os
import signal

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
