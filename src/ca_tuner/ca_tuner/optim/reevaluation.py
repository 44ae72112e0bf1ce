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

:meth:`IncumbentReevaluation.state_dict` and :meth:`~IncumbentReevaluation.load_state` carry the
archive through a checkpoint (JSON-ready), so that a resumed run re-evaluates and reports as the
uninterrupted one; :meth:`~IncumbentReevaluation.result` turns the method's result (its lowest
single draw) into the reported one (the incumbent and its mean). :func:`ca_tuner.optim.methods.
optimize` (``reevaluate=``), ``tune_offline --reevaluate`` and the ``tuner`` node's
``reevaluate`` use it (doc/tuning.md, section 'Noisy episodes').
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError
from ca_tuner.optim.common import FunBatch, check_int
from ca_tuner.records import TuneResult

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

    # ------------------------------------------------------------------ the checkpoint
    def state_dict(self) -> dict[str, Any]:
        """The archive and the settings, JSON-ready (non-finite sums as None)."""
        return {
            'repeats': self.repeats, 'min_evals': self.min_evals,
            'candidates': [[float(v) for v in c] for c in self.candidates],
            'sum': [v if math.isfinite(v) else None for v in self._sum],
            'count': list(self._count), 'incumbent': self._inc, 'trace': list(self.trace),
            'nfev': self.nfev, 'n_reevaluations': self.n_reevaluations,
        }

    def load_state(self, state: Mapping[str, Any]) -> None:
        """Continue from :meth:`state_dict` (its ``repeats`` and ``min_evals`` included).

        Raises
        ------
        TunerError
            ``state`` is not such a dict (missing keys, lists of different lengths).
        """
        try:
            candidates = [np.array(c, dtype=float) for c in state['candidates']]
            sums = [math.inf if v is None else float(v) for v in state['sum']]
            counts = [int(n) for n in state['count']]
            self.repeats = check_int('repeats', state['repeats'], 0)
            self.min_evals = check_int('min_evals', state['min_evals'], 1)
            inc, trace = int(state['incumbent']), [int(j) for j in state['trace']]
            nfev, n_re = int(state['nfev']), int(state['n_reevaluations'])
        except (KeyError, TypeError, ValueError) as err:
            msg = f'not a re-evaluation state: {err!r}'
            raise TunerError(msg) from err
        if not len(candidates) == len(sums) == len(counts) or not -1 <= inc < len(candidates):
            msg = (f'inconsistent re-evaluation state: {len(candidates)} candidates, '
                   f'{len(sums)} sums, {len(counts)} counts, incumbent {inc}')
            raise TunerError(msg)
        self.candidates, self._sum, self._count = candidates, sums, counts
        self._index = {np.ascontiguousarray(c).tobytes(): j for j, c in enumerate(candidates)}
        self._inc, self.trace, self.nfev, self.n_reevaluations = inc, trace, nfev, n_re

    def result(self, method_result: TuneResult) -> TuneResult:
        """``method_result`` (the method's lowest single draw) with the incumbent instead:
        ``x`` and ``x_dict`` the incumbent, ``fun`` its mean observed cost, ``nfev`` every
        evaluation (re-evaluations included), the message saying so; ``nit`` and ``history``
        (the method's own best so far) are kept."""
        x, mean, n = self.incumbent()
        names = list(method_result.x_dict)
        x_dict = (dict(zip(names, (float(v) for v in x), strict=True))
                  if len(names) == len(x) else {})
        return dataclasses.replace(
            method_result, x=x, fun=float(mean), nfev=self.nfev, x_dict=x_dict,
            success=method_result.success and math.isfinite(mean),
            message=(f'{method_result.message}; reported: the incumbent of lowest mean cost '
                     f'over {n} observations ({self.n_reevaluations} re-evaluations)'))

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
