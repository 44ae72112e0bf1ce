"""Sensor model of the plant's measured state: additive Gaussian noise, then quantization.

Applies to states ``[x [m], v [m/s], P1 [Pa abs], P2 [Pa abs], xv [m]]``
(:mod:`pneu_plant_sim.model`); both pressures share one noise level and one step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import PlantError
from .model import N_STATE

__all__ = ['SensorModel']


@dataclass(frozen=True)
class SensorModel:
    """Measurement of the state: additive Gaussian noise, then quantization.

    Attributes
    ----------
    noise_position, noise_velocity, noise_pressure, noise_spool : float
        Noise standard deviations [m], [m/s], [Pa], [m] (default 0: exact).
    q_position, q_velocity, q_pressure, q_spool : float
        Quantization steps [m], [m/s], [Pa], [m] (default 0: none).

    Examples
    --------
    >>> float(SensorModel(q_position=1e-3).apply([0.01234, 0.0, 3e5, 3e5, 0.0])[0])
    0.012
    """

    noise_position: float = 0.0
    noise_velocity: float = 0.0
    noise_pressure: float = 0.0
    noise_spool: float = 0.0
    q_position: float = 0.0
    q_velocity: float = 0.0
    q_pressure: float = 0.0
    q_spool: float = 0.0

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0.0:
                raise PlantError(f'SensorModel.{name} = {value!r} must be finite and >= 0')

    @property
    def noisy(self) -> bool:
        """Whether the model changes a state at all (some noise std or step is positive)."""
        return any(getattr(self, name) > 0.0 for name in self.__dataclass_fields__)

    def apply(self, x: np.ndarray, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """Measured copy of state(s) ``x`` (shape (..., 5)).

        Parameters
        ----------
        x : ndarray, shape (..., 5)
        rng : numpy.random.Generator or int or None
            Noise source (only drawn from when some noise std is positive).
        """
        x = np.array(x, dtype=np.float64, copy=True)
        if x.shape[-1:] != (N_STATE,):
            raise PlantError(f'state must have shape (..., 5), got {x.shape!r}')
        std = np.array([self.noise_position, self.noise_velocity, self.noise_pressure,
                        self.noise_pressure, self.noise_spool])
        if np.any(std > 0.0):
            gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
            x = x + gen.standard_normal(x.shape) * std
        q = np.array([self.q_position, self.q_velocity, self.q_pressure, self.q_pressure,
                      self.q_spool])
        if np.any(q > 0.0):
            qs = np.where(q > 0.0, q, 1.0)
            x = np.where(q > 0.0, np.round(x / qs) * qs, x)
        return x
