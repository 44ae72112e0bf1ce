"""The error classes of the ``ca_tuner`` package.

Every bad argument raises :class:`TunerError` (a :class:`ValueError`); bag problems raise its
subclass :class:`BagError`. Messages name the offending value with ``!r``.
"""

from __future__ import annotations

__all__ = ['BagError', 'TunerError']


class TunerError(ValueError):
    """Bad argument or misuse of a tuner, search space or metrics function."""


class BagError(TunerError):
    """Unreadable bag, missing topic or unusable message content in a bag."""
