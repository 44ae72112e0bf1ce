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
rules). :class:`CompiledFLS` with :func:`compiled_eval` / :func:`compiled_eval_batch` is the
fast path of the controller for uncertain-standard-deviation Gaussian sets: the nine rules are
merged into the five levels first (rules with the same consequent interval act on the output
only through the sum of their firings, and a sum of intervals is an interval, so merging is
exact) and the exact switch-point search runs over five sorted levels in plain float math.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np
import numpy.typing as npt

from .errors import FuzzyError
from .reduce import REDUCERS
from .sets import GaussianUncertainStd, IT2Set

__all__ = ['CompiledFLS', 'IT2FLS', 'N_LEVELS', 'N_RULES', 'N_SETS', 'RULE_LEVEL',
           'compiled_eval', 'compiled_eval_batch', 'firing_intervals', 'stack_compiled']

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
    >>> from it2flc_controller.sets import GaussianUncertainStd as G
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
        ol = tuple(sorted(range(N_LEVELS), key=lambda k: self.levels_lower[k]))
        ou = tuple(sorted(range(N_LEVELS), key=lambda k: self.levels_upper[k], reverse=True))
        return CompiledFLS(
            c1=tuple(s.mean for s in s1),
            k1u=tuple(0.5 / (s.sigma_upper * s.sigma_upper) for s in s1),
            k1l=tuple(0.5 / (s.sigma_lower * s.sigma_lower) for s in s1),
            c2=tuple(s.mean for s in s2),
            k2u=tuple(0.5 / (s.sigma_upper * s.sigma_upper) for s in s2),
            k2l=tuple(0.5 / (s.sigma_lower * s.sigma_lower) for s in s2),
            order_l=ol, y_l=tuple(self.levels_lower[k] for k in ol),
            order_u=ou, y_u=tuple(self.levels_upper[k] for k in ou),
        )


class CompiledFLS(NamedTuple):
    """Precomputed constants of an uncertain-std Gaussian :class:`IT2FLS` (fast path).

    ``k*u = 1/(2 sigma_upper^2)``, ``k*l = 1/(2 sigma_lower^2)``; ``order_l``/``y_l``: levels
    sorted ascending by lower bound; ``order_u``/``y_u``: descending by upper bound.
    """

    c1: tuple[float, ...]
    k1u: tuple[float, ...]
    k1l: tuple[float, ...]
    c2: tuple[float, ...]
    k2u: tuple[float, ...]
    k2l: tuple[float, ...]
    order_l: tuple[int, ...]
    y_l: tuple[float, ...]
    order_u: tuple[int, ...]
    y_u: tuple[float, ...]


def compiled_eval(p: CompiledFLS, x1: float, x2: float) -> tuple[float, float]:
    """Scalar ``(z_l, z_r)`` of a compiled system (eqs 14-18, exact), pure float math.

    Merges the rules into the five levels (exact, see module docstring) and takes the best of
    the six switch points of each end. Returns ``(0.0, 0.0)`` when no rule fires.
    """
    exp = math.exp
    c0, c1_, c2_ = p.c1
    d0 = x1 - c0
    d1 = x1 - c1_
    d2 = x1 - c2_
    d0 *= d0
    d1 *= d1
    d2 *= d2
    ku0, ku1, ku2 = p.k1u
    kl0, kl1, kl2 = p.k1l
    au0 = exp(-d0 * ku0)
    au1 = exp(-d1 * ku1)
    au2 = exp(-d2 * ku2)
    al0 = exp(-d0 * kl0)
    al1 = exp(-d1 * kl1)
    al2 = exp(-d2 * kl2)
    c0, c1_, c2_ = p.c2
    d0 = x2 - c0
    d1 = x2 - c1_
    d2 = x2 - c2_
    d0 *= d0
    d1 *= d1
    d2 *= d2
    ku0, ku1, ku2 = p.k2u
    kl0, kl1, kl2 = p.k2l
    bu0 = exp(-d0 * ku0)
    bu1 = exp(-d1 * ku1)
    bu2 = exp(-d2 * ku2)
    bl0 = exp(-d0 * kl0)
    bl1 = exp(-d1 * kl1)
    bl2 = exp(-d2 * kl2)
    fu = (au0 * bu0, au0 * bu1 + au1 * bu0, au0 * bu2 + au1 * bu1 + au2 * bu0,
          au1 * bu2 + au2 * bu1, au2 * bu2)
    fl = (al0 * bl0, al0 * bl1 + al1 * bl0, al0 * bl2 + al1 * bl1 + al2 * bl0,
          al1 * bl2 + al2 * bl1, al2 * bl2)
    return _switch5(fl, fu, p.order_l, p.y_l, p.order_u, p.y_u)


def _switch5(fl: tuple[float, ...], fu: tuple[float, ...], order_l: tuple[int, ...],
             y_l: tuple[float, ...], order_u: tuple[int, ...], y_u: tuple[float, ...]
             ) -> tuple[float, float]:
    """Exact switch-point search over the five merged levels (scalar)."""
    num = 0.0
    den = 0.0
    for k, y in zip(order_l, y_l):
        num += fl[k] * y
        den += fl[k]
    zl = num / den if den > 0.0 else math.inf
    for k, y in zip(order_l, y_l):
        d = fu[k] - fl[k]
        num += d * y
        den += d
        if den > 0.0:
            v = num / den
            if v < zl:
                zl = v
    num = 0.0
    den = 0.0
    for k, y in zip(order_u, y_u):
        num += fl[k] * y
        den += fl[k]
    zr = num / den if den > 0.0 else -math.inf
    for k, y in zip(order_u, y_u):
        d = fu[k] - fl[k]
        num += d * y
        den += d
        if den > 0.0:
            v = num / den
            if v > zr:
                zr = v
    if zl == math.inf:
        return 0.0, 0.0
    return zl, zr


class StackedFLS(NamedTuple):
    """Per-member constants of ``B`` compiled systems: arrays of shape (B, 3) or (B, 5)."""

    c1: np.ndarray
    k1u: np.ndarray
    k1l: np.ndarray
    c2: np.ndarray
    k2u: np.ndarray
    k2l: np.ndarray
    order_l: np.ndarray
    y_l: np.ndarray
    order_u: np.ndarray
    y_u: np.ndarray


def stack_compiled(items: Sequence[CompiledFLS]) -> StackedFLS:
    """Stack compiled systems into per-member arrays for :func:`compiled_eval_batch`."""
    if len(items) == 0:
        msg = f'cannot stack an empty sequence of systems {items!r}'
        raise FuzzyError(msg)
    cols = list(zip(*items))
    return StackedFLS(*(np.array(c, dtype=np.intp if i in (6, 8) else float)
                        for i, c in enumerate(cols)))


def compiled_eval_batch(p: StackedFLS, x1: np.ndarray, x2: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Batched :func:`compiled_eval`: member ``b`` uses row ``b`` of ``p``; shape (B,).

    Same operations in the same order as the scalar path (results agree to the last bit
    except where ``numpy.exp`` and ``math.exp`` round differently).
    """
    x1 = np.asarray(x1, dtype=float)[:, None]
    x2 = np.asarray(x2, dtype=float)[:, None]
    d1 = x1 - p.c1
    d1 = d1 * d1
    d2 = x2 - p.c2
    d2 = d2 * d2
    au = np.exp(-d1 * p.k1u)
    al = np.exp(-d1 * p.k1l)
    bu = np.exp(-d2 * p.k2u)
    bl = np.exp(-d2 * p.k2l)
    fu = _levels_batch(au, bu)
    fl = _levels_batch(al, bl)
    zl = _switch_batch(np.take_along_axis(fl, p.order_l, 1), np.take_along_axis(fu, p.order_l, 1),
                       p.y_l, left=True)
    zr = _switch_batch(np.take_along_axis(fl, p.order_u, 1), np.take_along_axis(fu, p.order_u, 1),
                       p.y_u, left=False)
    dead = zl == np.inf
    if dead.any():
        zl = np.where(dead, 0.0, zl)
        zr = np.where(dead, 0.0, zr)
    return zl, zr


def _levels_batch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a0 * b0, a0 * b1 + a1 * b0, a0 * b2 + a1 * b1 + a2 * b0,
                     a1 * b2 + a2 * b1, a2 * b2], axis=1)


def _switch_batch(fl: np.ndarray, fu: np.ndarray, y: np.ndarray, left: bool) -> np.ndarray:
    num = fl[:, 0] * y[:, 0]
    den = fl[:, 0].copy()
    for k in range(1, N_LEVELS):
        num = num + fl[:, k] * y[:, k]
        den = den + fl[:, k]
    with np.errstate(invalid='ignore', divide='ignore'):
        best = np.where(den > 0.0, num / den, np.inf if left else -np.inf)
        for k in range(N_LEVELS):
            d = fu[:, k] - fl[:, k]
            num = num + d * y[:, k]
            den = den + d
            v = num / den
            if left:
                best = np.where((den > 0.0) & (v < best), v, best)
            else:
                best = np.where((den > 0.0) & (v > best), v, best)
    return best
