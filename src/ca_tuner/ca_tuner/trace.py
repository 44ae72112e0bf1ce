"""The record of one run of an axis, shared by simulations, bags and the metrics.

A :class:`Trace` is what every producer (the closed-loop simulator, a recorded bag) turns a run
into and what every consumer (metrics, cost functions, plots, reports) reads: one sample per
control step, on the time grid of the states, all in SI units.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .errors import TunerError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Trace:
    """One run of an axis, sampled at the states' instants.

    Parameters
    ----------
    t_s : array (N,)
        Sample times [s], strictly increasing (from the state stamps for a bag).
    setpoint_m : array (N,)
        Reference position r [m] in force at each sample (zero-order hold of the setpoints).
    position_m : array (N,)
        Measured position y [m].
    command_v : array (N,)
        Valve command u [V] computed from this sample (NaN where none was seen).
    velocity_m_s, pressure_1_pa, pressure_2_pa : array (N,)
        Velocity [m/s] and absolute chamber pressures [Pa] (NaN where unknown).
    saturated : array (N,) of bool
        True where the controller clipped the command to its limits.
    """

    t_s: FloatArray
    setpoint_m: FloatArray
    position_m: FloatArray
    command_v: FloatArray
    velocity_m_s: FloatArray = field(default_factory=lambda: np.empty(0))
    pressure_1_pa: FloatArray = field(default_factory=lambda: np.empty(0))
    pressure_2_pa: FloatArray = field(default_factory=lambda: np.empty(0))
    saturated: NDArray[np.bool_] = field(default_factory=lambda: np.empty(0, dtype=bool))

    def __post_init__(self) -> None:
        n = len(self.t_s)
        for name in ('setpoint_m', 'position_m', 'command_v'):
            if len(getattr(self, name)) != n:
                msg = f'Trace.{name} has {len(getattr(self, name))} samples, t_s has {n}'
                raise TunerError(msg)
        for name in ('velocity_m_s', 'pressure_1_pa', 'pressure_2_pa'):
            if len(getattr(self, name)) == 0:
                object.__setattr__(self, name, np.full(n, np.nan))
            elif len(getattr(self, name)) != n:
                msg = f'Trace.{name} has {len(getattr(self, name))} samples, t_s has {n}'
                raise TunerError(msg)
        if len(self.saturated) == 0:
            object.__setattr__(self, 'saturated', np.zeros(n, dtype=bool))
        elif len(self.saturated) != n:
            msg = f'Trace.saturated has {len(self.saturated)} samples, t_s has {n}'
            raise TunerError(msg)

    def __len__(self) -> int:
        return len(self.t_s)
