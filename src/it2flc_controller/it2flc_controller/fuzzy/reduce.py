r"""Centre-of-sets type reduction of an interval type-2 TSK system (paper eqs 16-18).

Given rule firing intervals ``[f_lower_q, f_upper_q]`` and consequent intervals
``[z_lower_q, z_upper_q]``, ``q = 1..Q``, the type-reduced set is the interval ``[z_l, z_r]``
with (standard Karnik-Mendel definitions)

.. math::

    z_l = \min_{f_q \in [\underline f_q, \bar f_q]}
          \frac{\sum_q f_q \underline z_q}{\sum_q f_q}, \qquad
    z_r = \max_{f_q \in [\underline f_q, \bar f_q]}
          \frac{\sum_q f_q \bar z_q}{\sum_q f_q}.

With the consequents sorted ascending (``z_lower`` for ``z_l``, ``z_upper`` for ``z_r``) the
optimum lies at a switch point ``L`` (resp. ``R``) in ``0..Q``:

- ``z_l``: the **upper** firing for the ``L`` smallest consequents, the lower firing above;
- ``z_r``: the lower firing for the ``R`` smallest consequents, the **upper** firing for the
  largest, from ``R + 1`` on.

The paper's eqs (17)-(18) print the opposite assignment (lower firing on the small consequents
of ``z_l``), which would give the *inner* bounds; we use the standard definitions
(doc/controller.md, section 'Type reduction').

Every reducer here

- takes ``f_lower, f_upper`` of shape ``(..., Q)`` and ``z_lower, z_upper`` of shape ``(Q,)``
  (shared by the batch) or ``(..., Q)`` (broadcastable to the firing shape), in any order
  (sorting happens inside);
- works on batches over the leading dimensions and returns ``(z_l, z_r)`` as arrays of the
  leading shape (0-d arrays for 1-D input);
- defines the all-zero case: when every upper firing of an evaluation is 0 (no rule fires) it
  returns ``z_l = z_r = 0.0``, so a controller built on it outputs 0 V rather than NaN or a
  consequent value; the centre of the consequents would command a move with no evidence.
  Switch points whose denominator is 0 (possible when lower firings are 0) are skipped.

Validation (every call): finite inputs, ``0 <= f_lower <= f_upper``, ``z_lower <= z_upper``;
violations raise :class:`FuzzyError`.

Functions: :func:`km_reduce` (Karnik-Mendel iteration), :func:`ekm_reduce` (Enhanced KM,
Wu & Mendel 2009), :func:`switch_reduce` (exact search over all switch points with prefix
sums, ``O(Q)`` per evaluation after sorting, no iteration), :func:`brute_force_reduce`
(oracle: every switch point summed from scratch, ``O(Q^2)``). All four are exact.
"""

from __future__ import annotations

from typing import cast

import numpy as np
import numpy.typing as npt

from ..errors import FuzzyError
from .switch import switch_extreme

__all__ = ['brute_force_reduce', 'ekm_reduce', 'km_reduce', 'reduce', 'switch_reduce',
           'REDUCERS']


def _check_ordered(name: str, lower: np.ndarray, upper: np.ndarray) -> None:
    """Raise FuzzyError naming the first element where ``lower`` is above ``upper``."""
    if (lower > upper).any():
        idx = tuple(int(i) for i in np.argwhere(lower > upper)[0])
        msg = (f'{name}_lower={float(lower[idx])!r} above {name}_upper={float(upper[idx])!r} '
               f'at index {idx!r}')
        raise FuzzyError(msg)


def _prepare(f_lower: npt.ArrayLike, f_upper: npt.ArrayLike, z_lower: npt.ArrayLike,
             z_upper: npt.ArrayLike, validate: bool = True
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validate, broadcast and sort.

    Returns ``(fl_l, fu_l, y_l, fl_r, fu_r, y_r)``, each ``(..., Q)``: firings and consequents
    sorted ascending by ``z_lower`` (``_l``) and by ``z_upper`` (``_r``).
    """
    fl = np.asarray(f_lower, dtype=float)
    fu = np.asarray(f_upper, dtype=float)
    zl = np.asarray(z_lower, dtype=float)
    zu = np.asarray(z_upper, dtype=float)
    if fl.ndim == 0 or fl.shape != fu.shape:
        msg = (f'f_lower shape {fl.shape!r} and f_upper shape {fu.shape!r} must be equal '
               'and at least 1-D (..., Q)')
        raise FuzzyError(msg)
    if zl.shape != zu.shape or zl.ndim == 0 or zl.shape[-1] != fl.shape[-1]:
        msg = (f'z_lower shape {zl.shape!r} and z_upper shape {zu.shape!r} must be equal and '
               f'end in Q={fl.shape[-1]!r}')
        raise FuzzyError(msg)
    if validate:
        if not (np.isfinite(fl).all() and np.isfinite(fu).all()):
            msg = f'firing strengths must be finite, got f_lower={fl!r}, f_upper={fu!r}'
            raise FuzzyError(msg)
        if not (np.isfinite(zl).all() and np.isfinite(zu).all()):
            msg = f'consequents must be finite, got z_lower={zl!r}, z_upper={zu!r}'
            raise FuzzyError(msg)
        if (fl < 0.0).any():
            msg = f'f_lower={float(fl[fl < 0.0].ravel()[0])!r} is negative'
            raise FuzzyError(msg)
        _check_ordered('f', fl, fu)
        _check_ordered('z', zl, zu)
    if zl.ndim == 1:
        il = np.argsort(zl, kind='stable')
        iu = np.argsort(zu, kind='stable')
        y_l = np.broadcast_to(zl[il], fl.shape)
        y_r = np.broadcast_to(zu[iu], fl.shape)
        return fl[..., il], fu[..., il], y_l, fl[..., iu], fu[..., iu], y_r
    try:
        zl = np.broadcast_to(zl, fl.shape)
        zu = np.broadcast_to(zu, fl.shape)
    except ValueError as err:
        msg = f'consequent shape {zl.shape!r} does not broadcast to firing shape {fl.shape!r}'
        raise FuzzyError(msg) from err
    il = np.argsort(zl, axis=-1, kind='stable')
    iu = np.argsort(zu, axis=-1, kind='stable')

    def take(a: np.ndarray, i: np.ndarray) -> np.ndarray:
        return np.take_along_axis(a, i, axis=-1)

    return (take(fl, il), take(fu, il), take(zl, il), take(fl, iu), take(fu, iu), take(zu, iu))



def _prepare_iterative(f_lower: npt.ArrayLike, f_upper: npt.ArrayLike, z_lower: npt.ArrayLike,
                       z_upper: npt.ArrayLike, max_iter: int | None
                       ) -> tuple[tuple[np.ndarray, ...], np.ndarray, int]:
    """:func:`_prepare` for the iterative reductions (KM, EKM): the six arrays, the mask of
    the evaluations with a firing rule (``alive``) and the iteration cap (``Q + 2`` unless
    ``max_iter``). In dead evaluations the upper firings are set to 1, which keeps the
    arithmetic finite (the callers give :func:`_finish` the upper firings with them at 0)."""
    fl_l, fu_l, y_l, fl_r, fu_r, y_r = _prepare(f_lower, f_upper, z_lower, z_upper)
    n_iter = fl_l.shape[-1] + 2 if max_iter is None else int(max_iter)
    alive = cast(np.ndarray, (fu_l > 0.0).any(axis=-1))  # numpy types it bool | ndarray
    fu_l = np.where(alive[..., None], fu_l, 1.0)
    fu_r = np.where(alive[..., None], fu_r, 1.0)
    return (fl_l, fu_l, y_l, fl_r, fu_r, y_r), alive, n_iter

def _finish(zl: np.ndarray, zr: np.ndarray, fu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Apply the all-zero-firing convention (output 0)."""
    dead = ~(fu > 0.0).any(axis=-1)
    if dead.any():
        zl = np.where(dead, 0.0, zl)
        zr = np.where(dead, 0.0, zr)
    return np.asarray(zl, dtype=float), np.asarray(zr, dtype=float)


def _vertex(fl: np.ndarray, fu: np.ndarray, y: np.ndarray, k: np.ndarray,
            upper_low: bool) -> np.ndarray:
    """Centroid at switch point ``k`` (``(...,)`` ints) summed from scratch.

    ``upper_low``: upper firing on the ``k`` smallest consequents (``z_l``); otherwise upper
    firing on the consequents from position ``k`` on (``z_r``).
    """
    pos = np.arange(fl.shape[-1])
    low = pos < k[..., None]
    f = np.where(low, fu, fl) if upper_low else np.where(low, fl, fu)
    num = (f * y).sum(axis=-1)
    den = f.sum(axis=-1)
    with np.errstate(invalid='ignore', divide='ignore'):
        return np.where(den > 0.0, num / np.where(den > 0.0, den, 1.0), np.nan)


def brute_force_reduce(f_lower: npt.ArrayLike, f_upper: npt.ArrayLike, z_lower: npt.ArrayLike,
                       z_upper: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Oracle type reduction: evaluate every switch point from scratch (eqs 17-18, standard).

    ``O(Q^2)`` per evaluation; for tests. Parameters and return as in :func:`switch_reduce`.
    """
    fl_l, fu_l, y_l, fl_r, fu_r, y_r = _prepare(f_lower, f_upper, z_lower, z_upper)
    q = fl_l.shape[-1]
    lead = fl_l.shape[:-1]
    zl = np.full(lead, np.inf)
    zr = np.full(lead, -np.inf)
    for k in range(q + 1):
        kk = np.full(lead, k)
        vl = _vertex(fl_l, fu_l, y_l, kk, upper_low=True)
        vr = _vertex(fl_r, fu_r, y_r, kk, upper_low=False)
        zl = np.where(np.isnan(vl), zl, np.minimum(zl, vl))
        zr = np.where(np.isnan(vr), zr, np.maximum(zr, vr))
    return _finish(zl, zr, fu_l)


def switch_reduce(f_lower: npt.ArrayLike, f_upper: npt.ArrayLike, z_lower: npt.ArrayLike,
                  z_upper: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Exact non-iterative type reduction: best of all ``Q + 1`` switch points by prefix sums.

    Starting from the all-lower-firing vertex, moving the switch point by one rule adds
    ``(f_upper_q - f_lower_q)`` (times ``z_q`` in the numerator): for ``z_l`` walking up from the
    smallest consequent, for ``z_r`` walking down from the largest. All increments of the
    denominator are ``>= 0``, so there is no cancellation. Exact because the optimum of the
    linear-fractional program over the box of firings lies at a switch point.

    Parameters
    ----------
    f_lower, f_upper : array_like, shape (..., Q)
        Lower and upper firing strengths [-], ``0 <= f_lower <= f_upper`` (eqs 14-15).
    z_lower, z_upper : array_like, shape (Q,) or (..., Q)
        Consequent intervals [output units], any order.

    Returns
    -------
    z_l, z_r : ndarray, shape (...)
        Left and right end of the type-reduced set; ``0.0`` where no rule fires.

    Examples
    --------
    >>> zl, zr = switch_reduce([0.2, 0.5], [0.4, 1.0], [-1.0, 1.0], [-1.0, 1.0])
    >>> round(float(zl), 12), round(float(zr), 12)
    (0.111111111111, 0.666666666667)
    """
    fl_l, fu_l, y_l, fl_r, fu_r, y_r = _prepare(f_lower, f_upper, z_lower, z_upper)
    # z_l walks up the ascending lower ends, z_r down the upper ends (reversed arrays)
    z_l = switch_extreme(fl_l, fu_l, y_l, minimum=True)
    z_r = switch_extreme(fl_r[..., ::-1], fu_r[..., ::-1], y_r[..., ::-1], minimum=False)
    return _finish(z_l, z_r, fu_l)


def _switch_bounds(fu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Valid switch-point range ``[first + 1, last]`` of the rules with ``f_upper > 0``.

    The optimum ``z_l`` is at least the smallest consequent of a firing rule, so that rule
    always takes its upper firing (``k >= first + 1``); symmetrically for ``z_r``
    (``k <= last``). Clamping the iterates keeps a round-off centroid from switching the only
    firing rule to a zero lower firing (zero denominator).
    """
    pos = fu > 0.0
    q = fu.shape[-1]
    first = np.argmax(pos, axis=-1)
    last = q - 1 - np.argmax(pos[..., ::-1], axis=-1)
    return first + 1, last


_PLATEAU_TOL = 1e-10


def _polish(fl: np.ndarray, fu: np.ndarray, y: np.ndarray, k: np.ndarray, left: bool,
            n_iter: int) -> np.ndarray:
    """Local search over neighbouring distinct vertices after the KM fixed point.

    Over the distinct vertices (switch points that differ in at least one firing) the centroid
    is unimodal in the switch point, so a local optimum is the global one. In floating point the
    KM stopping test ``y_k <= c <= y_{k+1}`` can hold at a wrong switch point when ``c`` rounds
    onto a consequent, typically with firings more than 1e16 apart. The search walks in both
    directions across nearly equal values (relative ``1e-10``; plateaus that hide round-off)
    and accepts any strict improvement. In ordinary cases it costs two vertex evaluations and
    does not move.
    """
    q = fl.shape[-1]
    pos = np.arange(q)
    live = (fu - fl) > 0.0
    worst = np.inf if left else -np.inf

    def value(kk: np.ndarray) -> np.ndarray:
        v = _vertex(fl, fu, y, kk, upper_low=left)
        return np.where(np.isnan(v), worst, v)

    def step(kc: np.ndarray, up: bool) -> np.ndarray:
        if up:
            m = (pos >= kc[..., None]) & live
            return np.where(m.any(axis=-1), np.argmax(m, axis=-1) + 1, kc)
        m = (pos < kc[..., None]) & live
        return np.where(m.any(axis=-1), q - 1 - np.argmax(m[..., ::-1], axis=-1), kc)

    v = value(k)
    for _ in range(n_iter):
        improved = False
        for up in (True, False):
            kc = k
            walking = np.ones(k.shape, dtype=bool)
            for _ in range(q):
                kn = step(kc, up)
                walking &= kn != kc
                if not walking.any():
                    break
                vn = value(kn)
                better = walking & ((vn < v) if left else (vn > v))
                near = np.abs(vn - v) <= _PLATEAU_TOL * np.maximum(1.0, np.abs(v))
                walking &= better | near
                if better.any():
                    improved = True
                    k = np.where(better, kn, k)
                    v = np.where(better, vn, v)
                kc = kn
        if not improved:
            break
    return k


def _count_le(y: np.ndarray, v: np.ndarray, k_min: np.ndarray) -> np.ndarray:
    count: np.ndarray = np.maximum((y <= v[..., None]).sum(axis=-1), k_min)
    return count


def _count_lt(y: np.ndarray, v: np.ndarray, k_max: np.ndarray) -> np.ndarray:
    count: np.ndarray = np.minimum((y < v[..., None]).sum(axis=-1), k_max)
    return count


def km_reduce(f_lower: npt.ArrayLike, f_upper: npt.ArrayLike, z_lower: npt.ArrayLike,
              z_upper: npt.ArrayLike, max_iter: int | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """Karnik-Mendel iterative type reduction (exact), batched.

    For ``z_l``: start from the mid firings ``(f_lower + f_upper)/2``, compute the centroid
    ``c``, switch to upper firing for every consequent ``<= c`` and lower firing above it,
    recompute; stop when the switch point no longer changes (at most ``Q`` iterations in exact
    arithmetic). ``z_r`` symmetrically with upper firing for consequents ``>= c``. A final local
    check of the neighbouring vertices guards against round-off fixed points, and the value is
    summed from scratch at the converged switch point.

    Parameters
    ----------
    f_lower, f_upper, z_lower, z_upper
        As in :func:`switch_reduce`.
    max_iter : int, optional
        Iteration cap (default ``Q + 2``); reached only by round-off ties between equal values.

    Returns
    -------
    z_l, z_r : ndarray, shape (...)
        As in :func:`switch_reduce`.
    """
    (fl_l, fu_l, y_l, fl_r, fu_r, y_r), alive, n_iter = _prepare_iterative(
        f_lower, f_upper, z_lower, z_upper, max_iter)
    out = []
    for fl, fu, y, left in ((fl_l, fu_l, y_l, True), (fl_r, fu_r, y_r, False)):
        k_min, k_max = _switch_bounds(fu)

        def switch(c: np.ndarray) -> np.ndarray:  # used within this iteration only
            return (_count_le(y, c, k_min) if left  # noqa: B023
                    else _count_lt(y, c, k_max))  # noqa: B023

        f = 0.5 * (fl + fu)
        c = (f * y).sum(axis=-1) / f.sum(axis=-1)
        k = switch(c)
        for _ in range(n_iter):
            c = _vertex(fl, fu, y, k, upper_low=left)
            k_new = switch(c)
            if np.array_equal(k_new, k):
                break
            k = k_new
        k = _polish(fl, fu, y, k, left, n_iter)
        out.append(_vertex(fl, fu, y, k, upper_low=left))
    return _finish(out[0], out[1], np.where(alive[..., None], fu_l, 0.0))


def ekm_reduce(f_lower: npt.ArrayLike, f_upper: npt.ArrayLike, z_lower: npt.ArrayLike,
               z_upper: npt.ArrayLike, max_iter: int | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Enhanced Karnik-Mendel type reduction (Wu & Mendel 2009), exact, batched.

    Differences from :func:`km_reduce`: the initial switch point is ``round(Q/2.4)`` for
    ``z_l`` and ``round(Q/1.7)`` for ``z_r`` (the typical optimum), and each iteration updates the
    numerator and denominator incrementally by the rules whose firing changed. Where the initial
    vertex has a zero denominator (all lower firings 0 on its lower side) it starts from the
    all-upper vertex instead. The final value is summed from scratch at the converged switch
    point, so round-off from the incremental updates does not reach the result.

    Parameters and return as in :func:`km_reduce`.
    """
    (fl_l, fu_l, y_l, fl_r, fu_r, y_r), alive, n_iter = _prepare_iterative(
        f_lower, f_upper, z_lower, z_upper, max_iter)
    q = fl_l.shape[-1]
    pos = np.arange(q)
    lead = fl_l.shape[:-1]
    out = []
    for fl, fu, y, left in ((fl_l, fu_l, y_l, True), (fl_r, fu_r, y_r, False)):
        k0 = round(q / 2.4) if left else round(q / 1.7)
        k = np.full(lead, k0)
        upper_side = (pos < k[..., None]) if left else (pos >= k[..., None])
        f = np.where(upper_side, fu, fl)
        a = (f * y).sum(axis=-1)
        b = f.sum(axis=-1)
        bad = ~(b > 0.0)
        if bad.any():
            k = np.where(bad, q if left else 0, k)
            a = np.where(bad, (fu * y).sum(axis=-1), a)
            b = np.where(bad, fu.sum(axis=-1), b)
        dlt = fu - fl
        k_min, k_max = _switch_bounds(fu)
        for _ in range(n_iter):
            c = a / b
            k_new = _count_le(y, c, k_min) if left else _count_lt(y, c, k_max)
            if np.array_equal(k_new, k):
                break
            lo = np.minimum(k, k_new)[..., None]
            hi = np.maximum(k, k_new)[..., None]
            moved = (pos >= lo) & (pos < hi)
            # z_l: positions < k take the upper firing, so raising k adds dlt;
            # z_r: positions >= k take the upper firing, so raising k removes dlt.
            sign = np.sign(k_new - k) * (1.0 if left else -1.0)
            a = a + sign * np.where(moved, dlt * y, 0.0).sum(axis=-1)
            b = b + sign * np.where(moved, dlt, 0.0).sum(axis=-1)
            b = np.where(b > 0.0, b, np.finfo(float).tiny)
            k = k_new
        k = _polish(fl, fu, y, k, left, n_iter)
        out.append(_vertex(fl, fu, y, k, upper_low=left))
    return _finish(out[0], out[1], np.where(alive[..., None], fu_l, 0.0))


REDUCERS = {
    'km': km_reduce,
    'ekm': ekm_reduce,
    'switch': switch_reduce,
    'brute_force': brute_force_reduce,
}


def reduce(method: str, f_lower: npt.ArrayLike, f_upper: npt.ArrayLike, z_lower: npt.ArrayLike,
           z_upper: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Dispatch to a reducer by name: ``'km'``, ``'ekm'``, ``'switch'`` or ``'brute_force'``."""
    try:
        fn = REDUCERS[method]
    except KeyError:
        msg = f'unknown type reducer {method!r}; choose one of {sorted(REDUCERS)!r}'
        raise FuzzyError(msg) from None
    return fn(f_lower, f_upper, z_lower, z_upper)
