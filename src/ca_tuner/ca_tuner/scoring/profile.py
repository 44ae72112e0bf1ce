"""Setpoint profiles (step, minimum-jerk move, sine, hold) relative to a start position, shared
by the closed-loop simulator, the tuners and the ROS episode runner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError

__all__ = ['Profile']

Array = NDArray[np.float64]

_KINDS = ('step', 'scurve', 'sine', 'hold')


@dataclass(frozen=True)
class Profile:
    """A setpoint profile, relative to the initial position of each trajectory.

    ``r(t) = x_0 + offset(t)`` with ``x_0`` the member's initial position [m]. Kinds:

    * ``'step'``: ``offset = size`` for ``t >= time``, else 0;
    * ``'scurve'``: a minimum-jerk move of ``size`` starting at ``time`` and lasting
      ``duration``: ``size (10 s^3 - 15 s^4 + 6 s^5)``, ``s = (t - time) / duration`` clipped
      to [0, 1] (zero velocity and acceleration at both ends; peak speed 1.875 size/duration);
    * ``'sine'``: ``offset = size sin(2 pi frequency (t - time))`` for ``t >= time``, else 0;
    * ``'hold'``: ``offset = 0`` (regulation, e.g. against a disturbance).

    Attributes
    ----------
    kind : str
        One of ``'step'``, ``'scurve'``, ``'sine'``, ``'hold'``.
    size : float
        Step or move size, or sine amplitude [m].
    time : float
        Start time [s], >= 0.
    duration : float
        Move duration of ``'scurve'`` [s], > 0.
    frequency : float
        Sine frequency [Hz], > 0.

    Examples
    --------
    >>> Profile.step(0.1).offset(np.array([0.0, 0.5]))
    array([0.1, 0.1])
    """

    kind: str = 'step'
    size: float = 0.1
    time: float = 0.0
    duration: float = 0.3
    frequency: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            msg = f'Profile.kind={self.kind!r} is not one of {_KINDS!r}'
            raise TunerError(msg)
        for name in ('size', 'time', 'duration', 'frequency'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                                  np.integer)) \
                    or not math.isfinite(float(value)):
                msg = f'Profile.{name}={value!r} must be a finite number'
                raise TunerError(msg)
            object.__setattr__(self, name, float(value))
        if self.time < 0.0:
            msg = f'Profile.time={self.time!r} [s] must be >= 0'
            raise TunerError(msg)
        if self.duration <= 0.0 or self.frequency <= 0.0:
            msg = (f'Profile.duration={self.duration!r} [s] and frequency={self.frequency!r} '
                   '[Hz] must be positive')
            raise TunerError(msg)

    @classmethod
    def step(cls, size: float = 0.1, time: float = 0.0) -> Profile:
        """A step of ``size`` [m] at ``time`` [s]."""
        return cls('step', size=size, time=time)

    @classmethod
    def scurve(cls, size: float = 0.1, duration: float = 0.3, time: float = 0.0) -> Profile:
        """A minimum-jerk move of ``size`` [m] over ``duration`` [s] from ``time`` [s]."""
        return cls('scurve', size=size, time=time, duration=duration)

    @classmethod
    def sine(cls, amplitude: float = 0.05, frequency: float = 1.0, time: float = 0.0
             ) -> Profile:
        """A sine of ``amplitude`` [m] and ``frequency`` [Hz] about the start, from ``time``."""
        return cls('sine', size=amplitude, time=time, frequency=frequency)

    @classmethod
    def hold(cls) -> Profile:
        """Hold the initial position."""
        return cls('hold', size=0.0)

    def offset(self, t_s: ArrayLike) -> Array:
        """Setpoint relative to the initial position [m] at times ``t_s`` [s]."""
        t = np.asarray(t_s, dtype=np.float64)
        on = t >= self.time
        if self.kind == 'step':
            return np.where(on, self.size, 0.0)
        if self.kind == 'scurve':
            s = np.clip((t - self.time) / self.duration, 0.0, 1.0)
            return self.size * s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
        if self.kind == 'sine':
            return np.where(on, self.size * np.sin(2.0 * math.pi * self.frequency
                                                   * (t - self.time)), 0.0)
        return np.zeros_like(t)

    def velocity(self, t_s: ArrayLike) -> Array:
        """Setpoint velocity [m/s] (feed-forward field of ``PositionSetpoint``); 0 for steps."""
        t = np.asarray(t_s, dtype=np.float64)
        if self.kind == 'scurve':
            s = np.clip((t - self.time) / self.duration, 0.0, 1.0)
            return self.size / self.duration * 30.0 * s * s * (1.0 - s) ** 2
        if self.kind == 'sine':
            w = 2.0 * math.pi * self.frequency
            return np.where(t >= self.time, self.size * w * np.cos(w * (t - self.time)), 0.0)
        return np.zeros_like(t)

    def to_dict(self) -> dict[str, Any]:
        """The record as a JSON-serializable dict."""
        return {'kind': self.kind, 'size': self.size, 'time': self.time,
                'duration': self.duration, 'frequency': self.frequency}
