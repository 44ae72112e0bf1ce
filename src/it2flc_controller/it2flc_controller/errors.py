"""The one error class of the fuzzy controller core."""

from __future__ import annotations

__all__ = ['FuzzyError']


class FuzzyError(ValueError):
    """Bad argument or configuration of a fuzzy set, rule base, reducer or controller.

    Messages name the offending value with ``!r``, e.g. ``"kp=nan is not finite"``.
    Layers above (the ROS node) translate it with ``raise X(*err.args) from err``.
    """
