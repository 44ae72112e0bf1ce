"""Rule base of Table 2, firing intervals (eqs 14-15) and the IT2 TSK evaluator.

Two inputs, ``x1 = Kp e`` and ``x2 = Kd de/dt`` (scaled into the universe), each fuzzified by
three IT2 sets Low/Medium/High (index 0/1/2). Table 2 assigns rule ``(i, j)`` (``x1`` in set
``i``, ``x2`` in set ``j``) the zero-order TSK consequent interval of level
``L_{i+j+1}``, ``[levels_lower[i+j], levels_upper[i+j]]`` (0-based ``i+j``). The table is
symmetric, so which input labels the rows does not matter. Rule ``q = 3 i + j``.

Firing interval (product t-norm, eqs 14-15)::

    f_lower_q = lower_i(x1) * lower_j(x2),    f_upper_q = upper_i(x1) * upper_j(x2)

Type reduction (eqs 16-18, standard KM definitions, see :mod:`.reduce`) gives ``[z_l, z_r]``
and the crisp output is ``(z_l + z_r) / 2`` (eq 19).

:class:`IT2FLS` is the general evaluator (any :class:`~.sets.IT2Set`, any reducer, nine
rules). :meth:`IT2FLS.compile` gives the :class:`CompiledFLS` constants of the controller's
fast path for uncertain-standard-deviation Gaussian sets, evaluated by :mod:`.compiled`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ..errors import FuzzyError
from .reduce import REDUCERS
from .sets import GaussianUncertainStd, IT2Set

__all__ = ['CompiledFLS', 'IT2FLS', 'N_LEVELS', 'N_RULES', 'N_SETS', 'RULE_LEVEL',
           'firing_intervals']

N_SETS = 3
N_LEVELS = 5
N_RULES = N_SETS * N_SETS
#: Table 2: ``RULE_LEVEL[i][j]`` is the 0-based level index of rule ``(i, j)``.
RULE_LEVEL: tuple[tuple[int, ...], ...] = ((0, 1, 2), (1, 2, 3), (2, 3, 4))
_RULE_LEVEL_FLAT = np.array([RULE_LEVEL[i][j] for i in range(N_SETS) for j in range(N_SETS)])


def firing_intervals(mu1_lower: npt.ArrayLike, mu1_upper: npt.ArrayLike,
                     mu2_lower: npt.ArrayLike, mu2_upper: npt.ArrayLike
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Product t-norm firing intervals of the nine rules (eqs 14-15).

    Parameters
    ----------
    mu1_lower, mu1_upper : array_like, shape (..., 3)
        Lower/upper grades [-] of ``x1`` in Low, Medium, High.
    mu2_lower, mu2_upper : array_like, shape (..., 3)
        Same for ``x2``.

    Returns
    -------
    f_lower, f_upper : ndarray, shape (..., 9)
        Rule ``q = 3 i + j``: ``mu1[i] * mu2[j]``.
    """
    a_l = np.asarray(mu1_lower, dtype=float)
    a_u = np.asarray(mu1_upper, dtype=float)
    b_l = np.asarray(mu2_lower, dtype=float)
    b_u = np.asarray(mu2_upper, dtype=float)
    f_l = (a_l[..., :, None] * b_l[..., None, :]).reshape(*a_l.shape[:-1], N_RULES)
    f_u = (a_u[..., :, None] * b_u[..., None, :]).reshape(*a_u.shape[:-1], N_RULES)
    return f_l, f_u


def _as_levels(name: str, value: Sequence[float]) -> tuple[float, ...]:
    try:
        levels = tuple(float(v) for v in value)
    except (TypeError, ValueError) as err:
        msg = f'{name}={value!r} is not a sequence of {N_LEVELS} numbers'
        raise FuzzyError(msg) from err
    if len(levels) != N_LEVELS:
        msg = f'{name}={value!r} must have {N_LEVELS} entries (L1..L5)'
        raise FuzzyError(msg)
    if not all(math.isfinite(v) for v in levels):
        msg = f'{name}={value!r} is not finite'
        raise FuzzyError(msg)
    return levels


@dataclass(frozen=True)
class IT2FLS:
    """Interval type-2 TSK fuzzy system of Table 2 (two inputs, 3 sets each, 9 rules).

    Parameters
    ----------
    sets1, sets2 : sequence of 3 IT2Set
        Low, Medium, High sets of ``x1`` and ``x2`` [universe units].
    levels_lower, levels_upper : sequence of 5 float
        Consequent intervals ``[L_k_lower, L_k_upper]``, k = 1..5 [output units],
        ``levels_lower <= levels_upper``.
    reducer : str
        ``'switch'`` (default), ``'ekm'``, ``'km'`` or ``'brute_force'`` (:mod:`.reduce`).

    Examples
    --------
    >>> from it2flc_controller.fuzzy.sets import GaussianUncertainStd as G
    >>> s = [G(-1.0, 0.4, 0.6), G(0.0, 0.4, 0.6), G(1.0, 0.4, 0.6)]
    >>> fls = IT2FLS(s, s, (-1, -0.5, 0, 0.5, 1), (-1, -0.5, 0, 0.5, 1))
    >>> fls.output(0.0, 0.0)
    0.0
    """

    sets1: tuple[IT2Set, ...]
    sets2: tuple[IT2Set, ...]
    levels_lower: tuple[float, ...]
    levels_upper: tuple[float, ...]
    reducer: str = 'switch'

    def __post_init__(self) -> None:
        for name in ('sets1', 'sets2'):
            sets = tuple(getattr(self, name))
            if len(sets) != N_SETS or not all(isinstance(s, IT2Set) for s in sets):
                msg = f'{name}={sets!r} must be 3 IT2 sets (Low, Medium, High)'
                raise FuzzyError(msg)
            object.__setattr__(self, name, sets)
        lo = _as_levels('levels_lower', self.levels_lower)
        up = _as_levels('levels_upper', self.levels_upper)
        for k, (a, b) in enumerate(zip(lo, up)):
            if a > b:
                msg = f'levels_lower[{k}]={a!r} above levels_upper[{k}]={b!r} (level L{k + 1})'
                raise FuzzyError(msg)
        object.__setattr__(self, 'levels_lower', lo)
        object.__setattr__(self, 'levels_upper', up)
        if self.reducer not in REDUCERS:
            msg = f'unknown type reducer {self.reducer!r}; choose one of {sorted(REDUCERS)!r}'
            raise FuzzyError(msg)

    def memberships(self, x1: npt.ArrayLike, x2: npt.ArrayLike
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Grades ``(mu1_lower, mu1_upper, mu2_lower, mu2_upper)``, each shape (..., 3)."""
        a = np.asarray(x1, dtype=float)
        b = np.asarray(x2, dtype=float)
        a, b = np.broadcast_arrays(a, b)
        m1l = np.stack([np.asarray(s.lower(a)) for s in self.sets1], axis=-1)
        m1u = np.stack([np.asarray(s.upper(a)) for s in self.sets1], axis=-1)
        m2l = np.stack([np.asarray(s.lower(b)) for s in self.sets2], axis=-1)
        m2u = np.stack([np.asarray(s.upper(b)) for s in self.sets2], axis=-1)
        return m1l, m1u, m2l, m2u

    def firing(self, x1: npt.ArrayLike, x2: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Firing intervals ``(f_lower, f_upper)``, shape (..., 9) (eqs 14-15)."""
        return firing_intervals(*self.memberships(x1, x2))

    def consequents(self) -> tuple[np.ndarray, np.ndarray]:
        """Rule consequent intervals ``(z_lower, z_upper)``, shape (9,), from Table 2."""
        return (np.asarray(self.levels_lower)[_RULE_LEVEL_FLAT],
                np.asarray(self.levels_upper)[_RULE_LEVEL_FLAT])

    def evaluate(self, x1: npt.ArrayLike, x2: npt.ArrayLike
                 ) -> tuple[float | np.ndarray, float | np.ndarray]:
        """Type-reduced interval ``(z_l, z_r)`` [output units] (eqs 14-18).

        Scalars in give floats out; arrays (broadcast together) give arrays of their shape.
        """
        f_l, f_u = self.firing(x1, x2)
        z_lo, z_up = self.consequents()
        zl, zr = REDUCERS[self.reducer](f_l, f_u, z_lo, z_up)
        if zl.ndim == 0:
            return float(zl), float(zr)
        return zl, zr

    __call__ = evaluate

    def output(self, x1: npt.ArrayLike, x2: npt.ArrayLike) -> float | np.ndarray:
        """Crisp output ``(z_l + z_r) / 2`` [output units] (eq 19)."""
        zl, zr = self.evaluate(x1, x2)
        return 0.5 * (zl + zr)

    def compile(self) -> CompiledFLS:
        """Constants of the fast path; needs :class:`~.sets.GaussianUncertainStd` sets."""
        for name in ('sets1', 'sets2'):
            for s in getattr(self, name):
                if not isinstance(s, GaussianUncertainStd):
                    msg = (f'{name} member {s!r} is not a GaussianUncertainStd set; '
                           'the compiled fast path supports only those')
                    raise FuzzyError(msg)
        s1: tuple[GaussianUncertainStd, ...] = self.sets1  # type: ignore[assignment]
        s2: tuple[GaussianUncertainStd, ...] = self.sets2  # type: ignore[assignment]
        order_lower = tuple(sorted(range(N_LEVELS), key=lambda k: self.levels_lower[k]))
        order_upper = tuple(sorted(range(N_LEVELS), key=lambda k: self.levels_upper[k],
                                   reverse=True))
        return CompiledFLS(
            x1_centers=tuple(s.mean for s in s1),
            x1_upper_scales=tuple(0.5 / (s.sigma_upper * s.sigma_upper) for s in s1),
            x1_lower_scales=tuple(0.5 / (s.sigma_lower * s.sigma_lower) for s in s1),
            x2_centers=tuple(s.mean for s in s2),
            x2_upper_scales=tuple(0.5 / (s.sigma_upper * s.sigma_upper) for s in s2),
            x2_lower_scales=tuple(0.5 / (s.sigma_lower * s.sigma_lower) for s in s2),
            order_lower=order_lower,
            levels_lower_ascending=tuple(self.levels_lower[k] for k in order_lower),
            order_upper=order_upper,
            levels_upper_descending=tuple(self.levels_upper[k] for k in order_upper),
        )


class CompiledFLS(NamedTuple):
    """Precomputed constants of an uncertain-std Gaussian :class:`IT2FLS` (fast path).

    A grade is ``exp(-(x - centre)^2 scale)`` with ``scale = 1/(2 sigma^2)`` of the upper
    (``sigma_upper``) or lower (``sigma_lower``) MF. ``order_lower`` lists the level indices
    ascending by lower end (``levels_lower_ascending`` are those ends), ``order_upper``
    descending by upper end (``levels_upper_descending``).
    """

    x1_centers: tuple[float, ...]
    x1_upper_scales: tuple[float, ...]
    x1_lower_scales: tuple[float, ...]
    x2_centers: tuple[float, ...]
    x2_upper_scales: tuple[float, ...]
    x2_lower_scales: tuple[float, ...]
    order_lower: tuple[int, ...]
    levels_lower_ascending: tuple[float, ...]
    order_upper: tuple[int, ...]
    levels_upper_descending: tuple[float, ...]
