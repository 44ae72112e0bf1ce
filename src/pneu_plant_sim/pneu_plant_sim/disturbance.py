"""Disturbance force input of the plant: a load-force step (paper section 3: at t = 7 s).

The force enters eq (2) as ``fd`` [N], opposing positive x (extension); the model saturates it
to ``+-FD_MAX``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import PlantError

__all__ = ['Disturbance']


@dataclass(frozen=True)
class Disturbance:
    """A step disturbance force (paper section 3: applied at t = 7 s).

    Attributes
    ----------
    step_time : float
        Time the force is switched on [s].
    force : float
        Force [N], opposing positive x (eq 2).

    Examples
    --------
    >>> Disturbance(0.5, 20.0).force_at([0.0, 0.5, 1.0]).tolist()
    [0.0, 20.0, 20.0]
    """

    step_time: float = 0.0
    force: float = 0.0

    def __post_init__(self) -> None:
        for name in ('step_time', 'force'):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise PlantError(f'Disturbance.{name} = {value!r} must be finite')

    def force_at(self, t: float | np.ndarray) -> np.ndarray:
        """Force [N] at time(s) ``t`` [s]: ``force`` for ``t >= step_time``, else 0."""
        t = np.asarray(t, dtype=np.float64)
        return np.where(t >= self.step_time - 1e-12, self.force, 0.0)
