"""ROS parameter descriptors from the cores' plain ranges (shared by the node shells).

The cores state each parameter's default, description and inclusive ``(min, max)`` range without
ROS; :func:`descriptor` turns one into the ``rcl_interfaces`` descriptor that ``ros2 param
describe`` shows and that rclpy enforces on every set (an integer range for an integer default,
a floating-point range otherwise).
"""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

__all__ = ['descriptor']


def descriptor(text: str, rng: tuple[float, float] | None = None, default: Any = None, *,
               read_only: bool = False) -> ParameterDescriptor:
    """The descriptor of a parameter described by ``text`` with the inclusive range ``rng``
    (None: no range); an ``int`` (not ``bool``) ``default`` gets an integer range."""
    desc = ParameterDescriptor(description=text, read_only=read_only)
    if rng is None:
        return desc
    if isinstance(default, int) and not isinstance(default, bool):
        desc.integer_range = [IntegerRange(from_value=int(rng[0]), to_value=int(rng[1]), step=1)]
    else:
        desc.floating_point_range = [FloatingPointRange(from_value=float(rng[0]),
                                                        to_value=float(rng[1]), step=0.0)]
    return desc
