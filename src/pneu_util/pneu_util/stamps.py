"""Header stamps as integer nanoseconds (the time base of every pneu-servo message).

Stamps are kept as ``int`` nanoseconds inside the nodes: floats in seconds since 1970 would round
each 1 ms period differently (a double has about 0.2 us of resolution at today's epoch seconds).
"""

from __future__ import annotations

from typing import Any

from builtin_interfaces.msg import Time

__all__ = ['stamp_msg', 'stamp_ns']

NS_PER_S = 1_000_000_000


def stamp_ns(stamp: Any) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time`` (rclpy or rosbags object)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def stamp_msg(t_ns: int) -> Time:
    """A ``builtin_interfaces/Time`` for ``t_ns`` [ns] (``t_ns >= 0``)."""
    sec, nanosec = divmod(int(t_ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)
