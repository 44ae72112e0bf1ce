"""The one error class of the plant core."""

from __future__ import annotations

__all__ = ['PlantError']


class PlantError(ValueError):
    """A bad argument to the plant core (parameter, state, input or option).

    Messages name the offending value with ``!r``, e.g.
    ``PlantError("M = -1.0 [kg] is outside [0.1, 100.0]")``.
    """
