"""The controller's fast path: an uncertain-std Gaussian IT2FLS merged into five levels.

("Compiled" means precomputed constants, :class:`~.rules.CompiledFLS`; numba is
:mod:`it2flc_controller.control.fast`.) Rules with the same consequent interval act on the
output only through the sum of their firings, and a sum of intervals is an interval, so the
nine rules of Table 2 are merged exactly into the five levels L1..L5::

    f_L1 = g1_Low g2_Low,   f_L2 = g1_Low g2_Med + g1_Med g2_Low,   ...,   f_L5 = g1_High g2_High

(lower and upper firings alike, product t-norm, eqs 14-15), then the exact switch-point search
(eqs 17-18, :mod:`.switch`) runs over the five sorted levels. Two implementations, equal in
every floating-point operation and its order:

* :func:`evaluate_levels`: one evaluation in scalar float math on a flat constants table
  (:func:`level_table`, rows named below) taken from a stack of members' tables. It is the
  compiled kernel's source: :mod:`~it2flc_controller.control.fast` compiles it with numba,
  the scalar :class:`~it2flc_controller.control.controller.Controller` runs it as Python;
* :func:`compiled_eval_batch`: the numpy reference over (B,) members (the reference engine
  of ``BatchController``), calling :func:`~.switch.switch_extreme`.

They differ only where ``math.exp`` and ``numpy.exp`` round differently (tests: 1e-12).
"""

from __future__ import annotations

import math
from collections.abc import MutableSequence, Sequence
from typing import NamedTuple

import numpy as np

from ..errors import FuzzyError
from .rules import CompiledFLS
from .switch import switch_extreme

__all__ = ['LEVEL_TABLE_ROWS', 'StackedFLS', 'compiled_eval', 'compiled_eval_batch',
           'evaluate_levels', 'level_table', 'stack_compiled']

# Rows of the flat constants table of one system (:func:`level_table`); the compiled engine
# stacks one table per member as the columns of a (LEVEL_TABLE_ROWS, B) array.
X1_CENTERS = 0               #: 3 rows: centres of Low, Medium, High of x1 [-]
X1_UPPER_SCALES = 3          #: 3 rows: 1/(2 sigma_upper^2) of x1's sets
X1_LOWER_SCALES = 6          #: 3 rows: 1/(2 sigma_lower^2) of x1's sets
X2_CENTERS = 9               #: 3 rows: as X1_CENTERS for x2
X2_UPPER_SCALES = 12         #: 3 rows
X2_LOWER_SCALES = 15         #: 3 rows
LEVELS_LOWER_ASCENDING = 18  #: 5 rows: lower ends of L1..L5 sorted ascending
LEVELS_UPPER_DESCENDING = 23  #: 5 rows: upper ends of L1..L5 sorted descending
LEVEL_TABLE_ROWS = 28


def level_table(p: CompiledFLS) -> tuple[float, ...]:
    """The flat constants table of ``p`` (rows as the ``X1_CENTERS``... constants)."""
    return (p.x1_centers + p.x1_upper_scales + p.x1_lower_scales + p.x2_centers
            + p.x2_upper_scales + p.x2_lower_scales + p.levels_lower_ascending
            + p.levels_upper_descending)


def evaluate_levels(tables: Sequence[Sequence[float]] | np.ndarray, member: int,
                    orders_lower: Sequence[Sequence[int]] | np.ndarray,
                    orders_upper: Sequence[Sequence[int]] | np.ndarray,
                    x1: float, x2: float, f_lower: MutableSequence[float] | np.ndarray,
                    f_upper: MutableSequence[float] | np.ndarray) -> tuple[float, float]:
    """``(z_l, z_r)`` of one system at ``(x1, x2)`` [-] (eqs 14-18, exact), scalar float math.

    Parameters
    ----------
    tables : sequence of tables
        :func:`level_table` of each member (tuples, or the rows of the compiled engine's
        (B, LEVEL_TABLE_ROWS) array); ``tables[member]`` is evaluated.
    member : int
        The member's index into ``tables``, ``orders_lower`` and ``orders_upper``.
    orders_lower, orders_upper : sequence of sequences of 5 int
        Each member's :class:`~.rules.CompiledFLS` ``order_lower`` and ``order_upper``.
    x1, x2 : float
        Scaled inputs [-].
    f_lower, f_upper : mutable sequence of 5 float
        Work space for the merged firings (overwritten).

    Returns
    -------
    z_l, z_r : float
        ``(0.0, 0.0)`` when no rule fires.

    The arguments are shaped for the compiled kernel (whole arrays and an index, work space
    from the caller: no array view and no allocation per member), and the body keeps to
    scalar operations numba compiles (no calls to other Python functions).
    """
    table = tables[member]
    # grades of x1 and x2 in Low, Medium, High: g = exp(-(x - centre)^2 scale)
    sq0 = x1 - table[X1_CENTERS]
    sq1 = x1 - table[X1_CENTERS + 1]
    sq2 = x1 - table[X1_CENTERS + 2]
    sq0 = sq0 * sq0
    sq1 = sq1 * sq1
    sq2 = sq2 * sq2
    x1_upper0 = math.exp(-sq0 * table[X1_UPPER_SCALES])
    x1_upper1 = math.exp(-sq1 * table[X1_UPPER_SCALES + 1])
    x1_upper2 = math.exp(-sq2 * table[X1_UPPER_SCALES + 2])
    x1_lower0 = math.exp(-sq0 * table[X1_LOWER_SCALES])
    x1_lower1 = math.exp(-sq1 * table[X1_LOWER_SCALES + 1])
    x1_lower2 = math.exp(-sq2 * table[X1_LOWER_SCALES + 2])
    sq0 = x2 - table[X2_CENTERS]
    sq1 = x2 - table[X2_CENTERS + 1]
    sq2 = x2 - table[X2_CENTERS + 2]
    sq0 = sq0 * sq0
    sq1 = sq1 * sq1
    sq2 = sq2 * sq2
    x2_upper0 = math.exp(-sq0 * table[X2_UPPER_SCALES])
    x2_upper1 = math.exp(-sq1 * table[X2_UPPER_SCALES + 1])
    x2_upper2 = math.exp(-sq2 * table[X2_UPPER_SCALES + 2])
    x2_lower0 = math.exp(-sq0 * table[X2_LOWER_SCALES])
    x2_lower1 = math.exp(-sq1 * table[X2_LOWER_SCALES + 1])
    x2_lower2 = math.exp(-sq2 * table[X2_LOWER_SCALES + 2])
    # firing of the five merged levels (rules with the same consequent summed)
    f_upper[0] = x1_upper0 * x2_upper0
    f_upper[1] = x1_upper0 * x2_upper1 + x1_upper1 * x2_upper0
    f_upper[2] = x1_upper0 * x2_upper2 + x1_upper1 * x2_upper1 + x1_upper2 * x2_upper0
    f_upper[3] = x1_upper1 * x2_upper2 + x1_upper2 * x2_upper1
    f_upper[4] = x1_upper2 * x2_upper2
    f_lower[0] = x1_lower0 * x2_lower0
    f_lower[1] = x1_lower0 * x2_lower1 + x1_lower1 * x2_lower0
    f_lower[2] = x1_lower0 * x2_lower2 + x1_lower1 * x2_lower1 + x1_lower2 * x2_lower0
    f_lower[3] = x1_lower1 * x2_lower2 + x1_lower2 * x2_lower1
    f_lower[4] = x1_lower2 * x2_lower2
    # z_l: levels ascending by lower end; start from all lower firings, switch one level at
    # a time to its upper firing, keep the minimum (exact switch points, module .switch)
    order = orders_lower[member]
    num = 0.0
    den = 0.0
    for j in range(5):
        level = order[j]
        num += f_lower[level] * table[LEVELS_LOWER_ASCENDING + j]
        den += f_lower[level]
    z_l = num / den if den > 0.0 else math.inf
    for j in range(5):
        level = order[j]
        step = f_upper[level] - f_lower[level]
        num += step * table[LEVELS_LOWER_ASCENDING + j]
        den += step
        if den > 0.0:
            centroid = num / den
            if centroid < z_l:
                z_l = centroid
    # z_r: levels descending by upper end, keep the maximum
    order = orders_upper[member]
    num = 0.0
    den = 0.0
    for j in range(5):
        level = order[j]
        num += f_lower[level] * table[LEVELS_UPPER_DESCENDING + j]
        den += f_lower[level]
    z_r = num / den if den > 0.0 else -math.inf
    for j in range(5):
        level = order[j]
        step = f_upper[level] - f_lower[level]
        num += step * table[LEVELS_UPPER_DESCENDING + j]
        den += step
        if den > 0.0:
            centroid = num / den
            if centroid > z_r:
                z_r = centroid
    if z_l == math.inf:  # no rule fires: output 0
        return 0.0, 0.0
    return z_l, z_r


def compiled_eval(p: CompiledFLS, x1: float, x2: float) -> tuple[float, float]:
    """Scalar ``(z_l, z_r)`` of a compiled system (eqs 14-18, exact): :func:`evaluate_levels`
    on ``p``'s table. Returns ``(0.0, 0.0)`` when no rule fires."""
    return evaluate_levels((level_table(p),), 0, (p.order_lower,), (p.order_upper,), x1, x2,
                           [0.0] * 5, [0.0] * 5)


class StackedFLS(NamedTuple):
    """Per-member constants of ``B`` compiled systems: the :class:`~.rules.CompiledFLS`
    fields as arrays of shape (B, 3) or (B, 5)."""

    x1_centers: np.ndarray
    x1_upper_scales: np.ndarray
    x1_lower_scales: np.ndarray
    x2_centers: np.ndarray
    x2_upper_scales: np.ndarray
    x2_lower_scales: np.ndarray
    order_lower: np.ndarray
    levels_lower_ascending: np.ndarray
    order_upper: np.ndarray
    levels_upper_descending: np.ndarray


_ORDER_FIELDS = ('order_lower', 'order_upper')


def stack_compiled(items: Sequence[CompiledFLS]) -> StackedFLS:
    """Stack compiled systems into per-member arrays for :func:`compiled_eval_batch`."""
    if len(items) == 0:
        msg = f'cannot stack an empty sequence of systems {items!r}'
        raise FuzzyError(msg)
    columns = dict(zip(CompiledFLS._fields, zip(*items)))
    return StackedFLS(**{name: np.array(col, dtype=np.intp if name in _ORDER_FIELDS else float)
                         for name, col in columns.items()})


def _merged_levels(g1: np.ndarray, g2: np.ndarray) -> np.ndarray:
    """(B, 5) firings of the merged levels from (B, 3) grades of x1 and x2."""
    g1_low, g1_med, g1_high = g1[:, 0], g1[:, 1], g1[:, 2]
    g2_low, g2_med, g2_high = g2[:, 0], g2[:, 1], g2[:, 2]
    return np.stack([g1_low * g2_low,
                     g1_low * g2_med + g1_med * g2_low,
                     g1_low * g2_high + g1_med * g2_med + g1_high * g2_low,
                     g1_med * g2_high + g1_high * g2_med,
                     g1_high * g2_high], axis=1)


def compiled_eval_batch(p: StackedFLS, x1: np.ndarray, x2: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Batched :func:`compiled_eval`: member ``b`` uses row ``b`` of ``p``; shape (B,).

    Same operations in the same order as the scalar path (results agree to the last bit
    except where ``numpy.exp`` and ``math.exp`` round differently).
    """
    x1 = np.asarray(x1, dtype=float)[:, None]
    x2 = np.asarray(x2, dtype=float)[:, None]
    sq1 = x1 - p.x1_centers
    sq1 = sq1 * sq1
    sq2 = x2 - p.x2_centers
    sq2 = sq2 * sq2
    f_upper = _merged_levels(np.exp(-sq1 * p.x1_upper_scales), np.exp(-sq2 * p.x2_upper_scales))
    f_lower = _merged_levels(np.exp(-sq1 * p.x1_lower_scales), np.exp(-sq2 * p.x2_lower_scales))
    z_l = switch_extreme(np.take_along_axis(f_lower, p.order_lower, 1),
                         np.take_along_axis(f_upper, p.order_lower, 1),
                         p.levels_lower_ascending, minimum=True)
    z_r = switch_extreme(np.take_along_axis(f_lower, p.order_upper, 1),
                         np.take_along_axis(f_upper, p.order_upper, 1),
                         p.levels_upper_descending, minimum=False)
    dead = z_l == np.inf  # no rule fires: output 0
    if dead.any():
        z_l = np.where(dead, 0.0, z_l)
        z_r = np.where(dead, 0.0, z_r)
    return z_l, z_r

