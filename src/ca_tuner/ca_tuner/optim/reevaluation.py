"""Re-evaluation of the incumbent for a noisy cost, as a wrapper of any method's ``fun_batch``.

With a noisy cost (a rig's episodes, or ``make_cost(..., noise=EpisodeNoise())``) every method
here reports as its best the candidate of the lowest *single* observed cost: the luckiest draw,
whose true cost is higher (the winner's curse; doc/tuning.md, section 'Noisy episodes'). The
methods cannot be told better without changing them, but the choice of the final gains can:
:class:`IncumbentReevaluation` sits between the method and the cost, appends to every batch
``repeats`` re-evaluations of the candidate(s) of lowest *mean* observed cost, keeps the mean
and count of every candidate's observations, and reports as its incumbent the candidate of
lowest mean among those observed at least ``min_evals`` times. The method itself sees only the
costs of the rows it asked, as before; the episodes spent on re-evaluations are counted in
:attr:`IncumbentReevaluation.nfev`.

Candidates are matched exactly (the bytes of the float row), so a method that asks the same
point again adds an observation to it. A non-finite cost counts as +inf (a candidate that
failed once is never the incumbent).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError
from ca_tuner.optim.common import FunBatch, check_int

__all__ = ['IncumbentReevaluation']


class IncumbentReevaluation:
    """``fun_batch`` wrapper re-evaluating the incumbent with every batch (module docstring).

    Parameters
    ----------
    fun_batch : callable
        The (noisy) cost, ``fun_batch(x (m, n)) -> (m,)``.
    repeats : int
        Re-evaluations appended to every batch after the first (>= 0; default 1): the
        candidates of lowest mean observed cost, one row each.
    min_evals : int
        Observations a candidate needs to be reported as the incumbent (>= 1; default 2).

    Attributes
    ----------
    nfev : int
        Evaluations (episodes) so far, re-evaluations included.
    n_reevaluations : int
        Of these, the re-evaluations.
    trace : list of int
        After every evaluation, the index of the reported incumbent in :attr:`candidates`
        (-1 before any candidate has ``min_evals`` observations).
    candidates : list of ndarray (n,)
        Every distinct candidate, in the order first evaluated.
    """

    def __init__(self, fun_batch: FunBatch, *, repeats: int = 1, min_evals: int = 2) -> None:
        if not callable(fun_batch):
            msg = f'fun_batch must be callable, got {fun_batch!r}'
            raise TunerError(msg)
        self._fun = fun_batch
        self.repeats = check_int('repeats', repeats, 0)
        self.min_evals = check_int('min_evals', min_evals, 1)
        self._index: dict[bytes, int] = {}
        self.candidates: list[NDArray[np.float64]] = []
        self._sum: list[float] = []
        self._count: list[int] = []
        self._inc = -1
        self.trace: list[int] = []
        self.nfev = 0
        self.n_reevaluations = 0

    # ------------------------------------------------------------------------- the cost
    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        """Costs (k,) of the asked rows ``x`` (k, n); the re-evaluations run in the same call.

        Raises
        ------
        TunerError
            ``x`` is not 2-D, or the cost returns another shape than one per row.
        """
        rows = np.array(x, dtype=float, ndmin=2)
        if rows.ndim != 2:
            msg = f'x must have shape (k, n), got {np.shape(x)!r}'
            raise TunerError(msg)
        k = rows.shape[0]
        extra = self._lowest_means(self.repeats)
        if extra:
            rows = np.vstack([rows, np.array([self.candidates[j] for j in extra])])
        costs = np.asarray(self._fun(rows), dtype=float)
        if costs.shape != (rows.shape[0],):
            msg = (f'fun_batch returned costs of shape {costs.shape!r} for {rows.shape[0]} '
                   f'rows ({k} asked + {len(extra)} re-evaluations)')
            raise TunerError(msg)
        for row, c in zip(rows, costs):
            self._add(row, float(c))
        self.nfev += rows.shape[0]
        self.n_reevaluations += len(extra)
        out: NDArray[np.float64] = costs[:k].copy()
        return out

    # ---------------------------------------------------------------------- the archive
    def mean(self, j: int) -> float:
        """Mean observed cost of candidate ``j`` (+inf if any observation was non-finite)."""
        return self._sum[j] / self._count[j]

    def count(self, j: int) -> int:
        """Observations of candidate ``j``."""
        return self._count[j]

    def incumbent(self) -> tuple[NDArray[np.float64], float, int]:
        """The reported incumbent: ``(x (n,), mean observed cost, observations)``.

        The candidate of lowest mean among those with at least ``min_evals`` observations;
        while there is none, the one of lowest mean overall.

        Raises
        ------
        TunerError
            Nothing has been evaluated yet.
        """
        if not self.candidates:
            msg = 'incumbent() before the first evaluation'
            raise TunerError(msg)
        j = self._inc
        if j < 0:
            lowest = self._lowest_means(1)
            j = lowest[0] if lowest else 0
        return self.candidates[j].copy(), self.mean(j), self._count[j]

    def _lowest_means(self, m: int) -> list[int]:
        """The ``m`` candidates of lowest finite mean (fewer if there are fewer)."""
        if m == 0 or not self.candidates:
            return []
        means = np.array(self._sum) / np.array(self._count)
        order = [int(j) for j in np.argsort(means, kind='stable') if math.isfinite(means[j])]
        return order[:m]

    def _add(self, row: NDArray[np.float64], cost: float) -> None:
        key = np.ascontiguousarray(row).tobytes()
        j = self._index.get(key)
        if j is None:
            j = len(self.candidates)
            self._index[key] = j
            self.candidates.append(row.copy())
            self._sum.append(0.0)
            self._count.append(0)
        self._sum[j] += cost if math.isfinite(cost) else math.inf
        self._count[j] += 1
        if self._inc < 0 or j == self._inc:
            self._inc = self._best_eligible()
        elif self._count[j] >= self.min_evals and self.mean(j) < self.mean(self._inc):
            self._inc = j
        self.trace.append(self._inc)

    def _best_eligible(self) -> int:
        best, best_mean = -1, math.inf
        for j, (s, n) in enumerate(zip(self._sum, self._count)):
            if n >= self.min_evals and s / n < best_mean:
                best, best_mean = j, s / n
        return best
