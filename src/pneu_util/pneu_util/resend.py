"""Service calls that survive a lost answer: send again until one is answered.

A ROS 2 service answer can be lost for good. A Fast DDS server waits only a short time (about
100 ms) for the client's answer reader to be matched and otherwise drops the answer; a busy
machine exceeds that wait just after start-up, and the client then waits forever. A client
whose requests are idempotent (the same parameters set again, a read, a reset to the same
state) can send the request again; :func:`call_until_answered` does that.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol

__all__ = ['NoAnswer', 'call_until_answered']


class _Future(Protocol):
    def done(self) -> bool: ...

    def result(self) -> Any: ...


class NoAnswer(TimeoutError):
    """No request of a :func:`call_until_answered` was answered in time."""


def call_until_answered(request: Callable[[], _Future], timeout_s: float, what: str, *,
                        resend_s: float = 3.0, poll_s: float = 0.002,
                        on_resend: Callable[[str], None] | None = None) -> Any:
    """Send ``request()`` (it returns a future) and return the answer to the latest request.

    The request is sent again every ``resend_s`` [s, wall] while unanswered, until
    ``timeout_s`` [s, wall]. Only the answer to the latest request counts: a server handles its
    requests in order, so that answer reports the last effect (a late answer to an earlier
    reset must not name the first stamp). ``on_resend`` gets one line each time the request is
    sent again.

    Raises
    ------
    NoAnswer
        Nothing answered the latest request by ``timeout_s``; the message names ``what`` and
        the number of requests sent.
    ValueError
        ``timeout_s`` or ``resend_s`` is not positive.
    """
    if not (timeout_s > 0.0 and resend_s > 0.0):
        raise ValueError(f'{what}: timeout_s ({timeout_s}) and resend_s ({resend_s}) must be > 0')
    deadline = time.monotonic() + timeout_s
    sends = 0
    while True:
        future = request()
        sends += 1
        resend_at = min(deadline, time.monotonic() + resend_s)
        while not future.done() and time.monotonic() < resend_at:
            time.sleep(poll_s)
        if future.done():
            return future.result()
        if time.monotonic() >= deadline:
            raise NoAnswer(f'{what}: no answer within {timeout_s} s ({sends} request(s) sent)')
        if on_resend is not None:
            on_resend(f'{what}: no answer after {resend_s} s, sending the request again')
