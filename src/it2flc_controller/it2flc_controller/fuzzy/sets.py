"""Interval type-2 Gaussian fuzzy sets (paper 2.2.1, Fig. 3).

An interval type-2 (IT2) set is described by two type-1 membership functions (MF), the upper
MF ``upper(x)`` and the lower MF ``lower(x)`` with ``0 <= lower(x) <= upper(x) <= 1``; the area
between them is the footprint of uncertainty (FOU). Two standard Gaussian forms are provided:

- :class:`GaussianUncertainStd`: fixed mean ``m``, standard deviation in
  ``[sigma_lower, sigma_upper]``. The upper MF is the Gaussian with the larger sigma (wider,
  higher everywhere), the lower MF the one with the smaller sigma. Both are 1 at ``x = m``.
- :class:`GaussianUncertainMean`: fixed sigma, mean in ``[mean_lower, mean_upper]``. The upper
  MF is 1 on ``[mean_lower, mean_upper]`` and the outer Gaussian flanks elsewhere; the lower MF
  is the smaller of the two extreme Gaussians (the one whose mean is farther from ``x``).

Inputs ``x`` may be Python scalars (a ``float`` is returned) or arrays of any shape (an array of
the same shape is returned). NaN inputs raise :class:`FuzzyError`; ``+-inf`` give grade 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from ..errors import FuzzyError

__all__ = ['GaussianUncertainMean', 'GaussianUncertainStd', 'IT2Set']

ArrayLike = float | npt.ArrayLike


@runtime_checkable
class IT2Set(Protocol):
    """What the rule base needs from an interval type-2 set."""

    def upper(self, x: ArrayLike) -> float | np.ndarray:
        """Upper membership grade of ``x`` [-], in [0, 1]."""
        ...

    def lower(self, x: ArrayLike) -> float | np.ndarray:
        """Lower membership grade of ``x`` [-], in [0, upper(x)]."""
        ...


def _check_finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as err:
        msg = f'{name}={value!r} is not a real number'
        raise FuzzyError(msg) from err
    if not math.isfinite(v):
        msg = f'{name}={value!r} is not finite'
        raise FuzzyError(msg)
    return v


def _as_input(x: ArrayLike) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if np.isnan(arr).any():
        msg = f'membership input x={x!r} contains NaN'
        raise FuzzyError(msg)
    return arr


def _out(arr: np.ndarray) -> float | np.ndarray:
    return float(arr) if arr.ndim == 0 else arr


def _check_positive(name: str, value: float) -> None:
    if not float(value) > 0.0:
        msg = f'{name}={value!r} must be > 0'
        raise FuzzyError(msg)


def _check_ordered(lo_name: str, lo: float, hi_name: str, hi: float) -> None:
    if float(lo) > float(hi):
        msg = (f'{lo_name}={lo!r} above {hi_name}={hi!r}: '
               'the lower MF would lie above the upper MF')
        raise FuzzyError(msg)


def _gauss(x: np.ndarray, mean: float, sigma: float) -> np.ndarray:
    d = (x - mean) / sigma
    return np.exp(-0.5 * d * d)


@dataclass(frozen=True)
class GaussianUncertainStd:
    """Gaussian IT2 set with uncertain standard deviation.

    ``upper(x) = exp(-(x - m)^2 / (2 sigma_upper^2))``,
    ``lower(x) = exp(-(x - m)^2 / (2 sigma_lower^2))``.

    Parameters
    ----------
    mean : float
        Centre ``m`` [universe units].
    sigma_lower : float
        Standard deviation of the lower MF [universe units], ``0 < sigma_lower``.
    sigma_upper : float
        Standard deviation of the upper MF [universe units], ``sigma_lower <= sigma_upper``.
        Equal sigmas give a type-1 set (zero footprint).

    Examples
    --------
    >>> s = GaussianUncertainStd(0.0, 0.4, 0.6)
    >>> round(s.upper(0.5), 4), round(s.lower(0.5), 4)
    (0.7066, 0.4578)
    """

    mean: float
    sigma_lower: float
    sigma_upper: float

    def __post_init__(self) -> None:
        m = _check_finite('mean', self.mean)
        sl = _check_finite('sigma_lower', self.sigma_lower)
        su = _check_finite('sigma_upper', self.sigma_upper)
        _check_positive('sigma_lower', self.sigma_lower)
        _check_ordered('sigma_lower', self.sigma_lower, 'sigma_upper', self.sigma_upper)
        object.__setattr__(self, 'mean', m)
        object.__setattr__(self, 'sigma_lower', sl)
        object.__setattr__(self, 'sigma_upper', su)

    def upper(self, x: ArrayLike) -> float | np.ndarray:
        """Upper membership grade [-] (the wider Gaussian)."""
        return _out(_gauss(_as_input(x), self.mean, self.sigma_upper))

    def lower(self, x: ArrayLike) -> float | np.ndarray:
        """Lower membership grade [-] (the narrower Gaussian)."""
        return _out(_gauss(_as_input(x), self.mean, self.sigma_lower))


@dataclass(frozen=True)
class GaussianUncertainMean:
    """Gaussian IT2 set with uncertain mean ``m in [mean_lower, mean_upper]``.

    ``upper(x)`` is ``N(x; mean_lower)`` left of ``mean_lower``, 1 on the interval and
    ``N(x; mean_upper)`` right of it; ``lower(x) = min(N(x; mean_lower), N(x; mean_upper))``,
    i.e. ``N(x; mean_upper)`` for ``x <= (mean_lower + mean_upper) / 2``, else
    ``N(x; mean_lower)``, where ``N(x; m) = exp(-(x - m)^2 / (2 sigma^2))``.

    Parameters
    ----------
    mean_lower, mean_upper : float
        Bounds of the uncertain mean [universe units], ``mean_lower <= mean_upper`` (equal:
        type-1 set).
    sigma : float
        Standard deviation [universe units], ``> 0``.
    """

    mean_lower: float
    mean_upper: float
    sigma: float

    def __post_init__(self) -> None:
        m1 = _check_finite('mean_lower', self.mean_lower)
        m2 = _check_finite('mean_upper', self.mean_upper)
        s = _check_finite('sigma', self.sigma)
        _check_positive('sigma', self.sigma)
        _check_ordered('mean_lower', self.mean_lower, 'mean_upper', self.mean_upper)
        object.__setattr__(self, 'mean_lower', m1)
        object.__setattr__(self, 'mean_upper', m2)
        object.__setattr__(self, 'sigma', s)

    def upper(self, x: ArrayLike) -> float | np.ndarray:
        """Upper membership grade [-] (1 on the interval of means)."""
        xa = _as_input(x)
        g1 = _gauss(xa, self.mean_lower, self.sigma)
        g2 = _gauss(xa, self.mean_upper, self.sigma)
        res = np.where(xa < self.mean_lower, g1, np.where(xa > self.mean_upper, g2, 1.0))
        return _out(np.asarray(res))

    def lower(self, x: ArrayLike) -> float | np.ndarray:
        """Lower membership grade [-] (the farther of the two extreme Gaussians)."""
        xa = _as_input(x)
        g1 = _gauss(xa, self.mean_lower, self.sigma)
        g2 = _gauss(xa, self.mean_upper, self.sigma)
        return _out(np.asarray(np.minimum(g1, g2)))
