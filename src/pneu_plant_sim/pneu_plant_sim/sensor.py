"""Sensor model of the plant's measured state: additive Gaussian noise, then quantization.

Applies to states ``[x [m], v [m/s], P1 [Pa abs], P2 [Pa abs], xv [m]]``
(:mod:`pneu_plant_sim.model`), one noise level and one quantization step per measured
quantity. The two chamber pressures have a shared level and step (``noise_pressure``,
``q_pressure``, the values of two transducers of one kind) that each chamber's own
(``noise_p1``, ``q_p1``, ``noise_p2``, ``q_p2``) overrides where it is positive. A sixth
column, the supply reservoir pressure (:data:`pneu_plant_sim.model.PR`), passes through
exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import PlantError
from .model import N_STATE, N_STATE_SUPPLY

__all__ = ['SensorModel']


@dataclass(frozen=True)
class SensorModel:
    """Measurement of the state: additive Gaussian noise, then quantization.

    Attributes
    ----------
    noise_position, noise_velocity, noise_pressure, noise_spool : float
        Noise standard deviations [m], [m/s], [Pa], [m] (default 0: exact); ``noise_pressure``
        applies to both chamber pressures unless overridden.
    q_position, q_velocity, q_pressure, q_spool : float
        Quantization steps [m], [m/s], [Pa], [m] (default 0: none); ``q_pressure`` applies to
        both chamber pressures unless overridden.
    noise_p1, noise_p2 : float
        Noise standard deviation of the chamber 1 and chamber 2 pressure [Pa]; 0 (default)
        takes ``noise_pressure``. To measure one chamber exactly and the other with noise, set
        ``noise_pressure = 0`` and the noisy chamber's own value.
    q_p1, q_p2 : float
        Quantization step of the chamber 1 and chamber 2 pressure [Pa]; 0 (default) takes
        ``q_pressure``.

    Examples
    --------
    >>> float(SensorModel(q_position=1e-3).apply([0.01234, 0.0, 3e5, 3e5, 0.0])[0])
    0.012
    >>> SensorModel(q_pressure=100.0, q_p2=1000.0).steps.tolist()
    [0.0, 0.0, 100.0, 1000.0, 0.0]
    """

    noise_position: float = 0.0
    noise_velocity: float = 0.0
    noise_pressure: float = 0.0
    noise_spool: float = 0.0
    q_position: float = 0.0
    q_velocity: float = 0.0
    q_pressure: float = 0.0
    q_spool: float = 0.0
    noise_p1: float = 0.0
    noise_p2: float = 0.0
    q_p1: float = 0.0
    q_p2: float = 0.0

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0.0:
                raise PlantError(f'SensorModel.{name} = {value!r} must be finite and >= 0')

    @property
    def noisy(self) -> bool:
        """Whether the model changes a state at all (some noise std or step is positive)."""
        return any(getattr(self, name) > 0.0 for name in self.__dataclass_fields__)

    @property
    def std(self) -> np.ndarray:
        """Noise standard deviation of each state [m, m/s, Pa, Pa, m], shape (5,), with the
        chambers' own values where positive."""
        return np.array([self.noise_position, self.noise_velocity,
                         self.noise_p1 if self.noise_p1 > 0.0 else self.noise_pressure,
                         self.noise_p2 if self.noise_p2 > 0.0 else self.noise_pressure,
                         self.noise_spool])

    @property
    def steps(self) -> np.ndarray:
        """Quantization step of each state [m, m/s, Pa, Pa, m], shape (5,) (0: none), with the
        chambers' own values where positive."""
        return np.array([self.q_position, self.q_velocity,
                         self.q_p1 if self.q_p1 > 0.0 else self.q_pressure,
                         self.q_p2 if self.q_p2 > 0.0 else self.q_pressure,
                         self.q_spool])

    def apply(self, x: np.ndarray, rng: np.random.Generator | int | None = None, *,
              normals: np.ndarray | None = None) -> np.ndarray:
        """Measured copy of state(s) ``x`` (shape (..., 5), or (..., 6) with the supply
        reservoir pressure, which is returned unchanged).

        Each state gets ``std`` times a standard normal draw (5 draws per state, in state
        order, only when some std is positive), then is rounded to the nearest multiple of its
        quantization step.

        Parameters
        ----------
        x : ndarray, shape (..., 5) or (..., 6)
        rng : numpy.random.Generator or int or None
            Noise source (only drawn from when some noise std is positive).
        normals : ndarray, shape (..., 5), optional
            The standard normal draws to use instead of drawing from ``rng`` (e.g. drawn ahead
            for many samples, or from one stream per group of states); the same numbers as
            ``rng.standard_normal(x[..., :5].shape)`` give the same result.
        """
        x = np.array(x, dtype=np.float64, copy=True)
        if x.shape[-1:] not in ((N_STATE,), (N_STATE_SUPPLY,)):
            raise PlantError(f'state must have shape (..., 5), got {x.shape!r} ((..., 6) '
                             'with the supply reservoir)')
        meas = x[..., :N_STATE]
        std = self.std
        if np.any(std > 0.0):
            if normals is not None:
                draws = np.asarray(normals, dtype=np.float64)
                if draws.shape != meas.shape:
                    raise PlantError(f'normals must have the shape {meas.shape!r} of the '
                                     f'states, got {draws.shape!r}')
            else:
                gen = rng if isinstance(rng, np.random.Generator) \
                    else np.random.default_rng(rng)
                draws = gen.standard_normal(meas.shape)
            meas = meas + draws * std
        q = self.steps
        if np.any(q > 0.0):
            qs = np.where(q > 0.0, q, 1.0)
            meas = np.where(q > 0.0, np.round(meas / qs) * qs, meas)
        x[..., :N_STATE] = meas
        return x
