"""The records shared by the layers of ``ca_tuner``: runs, metrics and tuning results.

A :class:`Trace` is what every producer (the closed-loop simulator, a recorded bag) turns a run
into and what every consumer (metrics, cost functions, plots, reports) reads: one sample per
control step, on the time grid of the states, all in SI units. :class:`StepMetrics` and
:class:`TrackingMetrics` are what :mod:`ca_tuner.scoring.metrics` computes from it (definitions
there); :class:`LoopMargins` are the small-signal margins of one controller on one plant
(:mod:`ca_tuner.scoring.margins`); :class:`TuneResult` is the outcome of a tuner run
(:mod:`ca_tuner.optim`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ca_tuner.errors import TunerError

__all__ = ['LoopMargins', 'StepMetrics', 'TrackingMetrics', 'Trace', 'TuneResult']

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


@dataclass(frozen=True)
class StepMetrics:
    """Time-response metrics of one step (see the module docstring for definitions)."""

    ise_m2s: float
    iae_ms: float
    itae_ms2: float
    rise_time_s: float
    settling_time_s: float
    overshoot_pct: float
    peak_time_s: float
    steady_state_error_m: float
    effort_v2s: float
    effort_abs_vs: float
    saturation_share: float
    step_time_s: float
    step_size_m: float

    def to_dict(self) -> dict[str, float]:
        """Fields as a dict of floats."""
        return {k: float(v) for k, v in asdict(self).items()}


class TrackingMetrics(NamedTuple):
    """Tracking error summary: time-weighted RMS and peak of ``|r - y|`` [m]."""

    rms_m: float
    peak_m: float


@dataclass(frozen=True)
class LoopMargins:
    """Small-signal margins of the loop of one controller config on one plant.

    The loop is the linearized open loop broken at the valve input
    (:func:`ca_tuner.scoring.margins.loop_tf`, eqs 8-12 with the controller's slopes at the
    origin and the half-period delay of the zero-order hold); the margins are those of
    :func:`pneu_plant_sim.linear.stability_margins`. For an unstable closed loop
    (``closed_loop_stable`` False) the margins measure nothing: the loop has none.

    Attributes
    ----------
    gain_margin_db : float
        Gain margin [dB], the smallest over the phase crossovers; ``inf`` without one.
    phase_margin_deg : float
        Phase margin [deg] in (-180, 180], the smallest over the gain crossovers; ``inf``
        without one.
    delay_margin_s : float
        Extra loop delay [s] that first puts a closed-loop pole on the imaginary axis (the
        smallest ``PM_i / w_i`` over the gain crossovers); ``inf`` without a gain crossover.
    gain_crossover_rad_s : float
        Gain crossover [rad/s] of ``phase_margin_deg`` (``nan`` if none).
    phase_crossover_rad_s : float
        Phase crossover [rad/s] of ``gain_margin_db`` (``nan`` if none).
    closed_loop_stable : bool
        Every root of ``den + num`` of the loop has a negative real part.
    """

    gain_margin_db: float
    phase_margin_deg: float
    delay_margin_s: float
    gain_crossover_rad_s: float
    phase_crossover_rad_s: float
    closed_loop_stable: bool

    def to_dict(self) -> dict[str, float | bool]:
        """Fields as a dict (floats and the stability flag)."""
        return {k: (v if isinstance(v, bool) else float(v)) for k, v in asdict(self).items()}


@dataclass(frozen=True, eq=False)
class TuneResult:
    """Outcome of a tuning run (like scipy's ``OptimizeResult``).

    Attributes
    ----------
    x : ndarray, shape (n,)
        Best candidate found, external units (read-only).
    fun : float
        Its cost; ``inf`` if every evaluation was non-finite.
    nit : int
        Generations (iterations) completed after the initial population.
    nfev : int
        Cost evaluations used (rows evaluated).
    success : bool
        The run ended normally with a finite best cost.
    message : str
        Why the run ended (or ``'running'`` for an intermediate result).
    history : tuple of float
        Best cost so far after the initial population (index 0) and after each generation.
    x_dict : dict
        ``x`` by variable name.
    """

    x: NDArray[np.float64]
    fun: float
    nit: int
    nfev: int
    success: bool
    message: str
    history: tuple[float, ...] = field(default_factory=tuple)
    x_dict: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serializable dict (``inf`` costs as ``None``)."""
        return {
            'x': [float(v) for v in self.x], 'fun': _finite_or_none(self.fun), 'nit': self.nit,
            'nfev': self.nfev, 'success': self.success, 'message': self.message,
            'history': [_finite_or_none(v) for v in self.history], 'x_dict': dict(self.x_dict),
        }


def _finite_or_none(value: float) -> float | None:
    """Float for JSON: non-finite as None (only ever +inf here)."""
    value = float(value)
    return value if math.isfinite(value) else None
