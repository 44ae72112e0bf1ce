"""Exact switch-point search of the type reduction, numpy reference (paper eqs 17-18).

The one array implementation of the search; :func:`~.reduce.switch_reduce` (any number of
rules) and :func:`~.compiled.compiled_eval_batch` (the controller's five merged levels, the
reference engine of ``BatchController``) call it. Its scalar twin is the switch-point part
of :func:`~.compiled.evaluate_levels`, compiled with numba for the fast engine; both do the
same floating-point operations in the same order.

With the consequents ``y`` sorted in the walking direction (ascending lower ends for ``z_l``,
descending upper ends for ``z_r``), start from the all-lower-firing vertex and switch one rule
at a time to its upper firing::

    num_0 = sum_q f_lower_q y_q,           den_0 = sum_q f_lower_q
    num_k = num_{k-1} + (f_upper_k - f_lower_k) y_k,   den_k = den_{k-1} + (f_upper_k - f_lower_k)
    z_l = min_k num_k / den_k   (ascending y),   z_r = max_k num_k / den_k   (descending y)

over the ``Q + 1`` switch points with ``den_k > 0``. The increments of the denominator are
``>= 0`` (no cancellation), and the search is exact because the optimum of the
linear-fractional program over the box of firings lies at a switch point.
"""

from __future__ import annotations

import numpy as np

__all__ = ['switch_extreme']


def switch_extreme(f_lower: np.ndarray, f_upper: np.ndarray, y: np.ndarray,
                   minimum: bool) -> np.ndarray:
    """Best centroid over the switch points of firings sorted along the last axis.

    Parameters
    ----------
    f_lower, f_upper : ndarray, shape (..., Q)
        Lower and upper firing strengths [-] in the order of ``y``.
    y : ndarray, shape (..., Q) or broadcastable
        Consequents [output units], ascending for ``z_l`` (``minimum=True``), descending for
        ``z_r`` (``minimum=False``).
    minimum : bool
        ``True``: the minimum (``z_l``); ``False``: the maximum (``z_r``).

    Returns
    -------
    ndarray, shape (...)
        The extreme centroid; ``+inf`` (``minimum``) or ``-inf`` where no switch point has a
        positive denominator (no rule fires; the callers map that to 0).
    """
    q = f_lower.shape[-1]
    num = f_lower[..., 0] * y[..., 0]
    den = f_lower[..., 0].copy()
    for k in range(1, q):
        num = num + f_lower[..., k] * y[..., k]
        den = den + f_lower[..., k]
    with np.errstate(invalid='ignore', divide='ignore'):
        best = np.where(den > 0.0, num / den, np.inf if minimum else -np.inf)
        for k in range(q):
            step = f_upper[..., k] - f_lower[..., k]
            num = num + step * y[..., k]
            den = den + step
            centroid = num / den
            better = (centroid < best) if minimum else (centroid > best)
            best = np.where((den > 0.0) & better, centroid, best)
    return best
