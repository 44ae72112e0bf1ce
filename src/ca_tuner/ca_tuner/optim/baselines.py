"""Baselines with the cultural algorithm's result record and batched cost function: uniform
random search and ``scipy.optimize.differential_evolution`` (vectorized, equal budget), as
functions (:func:`random_search`, :func:`de_search`) and as ask/tell solvers with checkpoints
(:class:`RandomSearch`, :class:`DifferentialEvolution`, the ``random`` and ``de`` methods of
:mod:`ca_tuner.optim.methods`), which give the functions' results bit for bit.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ca_tuner.errors import TunerError
from ca_tuner.optim.checkpoint import rng_from_state
from ca_tuner.optim.common import (
    FunBatch,
    check_int,
    clean_costs,
    evaluate_batch,
    make_result,
    to_rng,
)
from ca_tuner.optim.solver import BatchSolver
from ca_tuner.optim.space import SearchSpace
from ca_tuner.records import TuneResult

__all__ = ['DifferentialEvolution', 'RandomSearch', 'de_population_size', 'de_search',
           'random_search']


def random_search(
    fun_batch: FunBatch,
    space: SearchSpace,
    n_evals: int,
    rng: np.random.Generator | int | None = None,
    *,
    batch_size: int = 20,
) -> TuneResult:
    """Baseline: uniform random sampling of the (internal) box with a budget of evaluations.

    Parameters
    ----------
    fun_batch, space
        As for :func:`~ca_tuner.optim.ca.optimize`.
    n_evals : int
        Number of evaluations (exactly).
    rng : numpy.random.Generator, int or None
        Randomness source.
    batch_size : int
        Rows per ``fun_batch`` call; ``history`` has one entry per batch.
    """
    n_evals = check_int('n_evals', n_evals, 1)
    batch_size = check_int('batch_size', batch_size, 1)
    gen = to_rng(rng)
    lo, hi = space.internal_bounds[:, 0], space.internal_bounds[:, 1]
    best_x, best_f = np.full(space.n, math.nan), math.inf
    history: list[float] = []
    done = 0
    n_bad = 0
    while done < n_evals:
        k = min(batch_size, n_evals - done)
        x = space.from_internal(lo + (hi - lo) * gen.random((k, space.n)))
        costs, bad = clean_costs(evaluate_batch(fun_batch, x), k)
        n_bad += bad
        i = int(np.argmin(costs))
        if costs[i] < best_f or done == 0:
            best_x, best_f = x[i], float(costs[i])
        done += k
        history.append(best_f)
    message = f'evaluation budget ({n_evals}) used'
    if n_bad:
        message += f'; {n_bad} non-finite cost(s) replaced by PENALTY_COST'
    return make_result(space, best_x, best_f, len(history) - 1, done, message, history)


def de_search(
    fun_batch: FunBatch,
    space: SearchSpace,
    n_evals: int,
    rng: np.random.Generator | int | None = None,
    *,
    population: int = 20,
    **de_kw: Any,
) -> TuneResult:
    """Baseline: ``scipy.optimize.differential_evolution``, vectorized, with a budget.

    The DE population is ``population`` rounded down to a multiple of n (at least 5 n is
    not required; at least n, and at least 5 as scipy takes no fewer); with ``N`` individuals,
    DE runs ``n_evals // N - 1``
    generations, so it uses ``N * (n_evals // N)`` <= n_evals evaluations (no polishing,
    convergence tolerance 0 so it never stops early). ``history`` holds the best cost after
    the initial population and after each generation.

    Parameters
    ----------
    fun_batch, space
        As for :func:`~ca_tuner.optim.ca.optimize`.
    n_evals : int
        Evaluation budget (>= 2 N).
    rng : numpy.random.Generator, int or None
        Passed to scipy as ``rng``.
    population : int
        Target DE population size (in individuals, not scipy's multiplier).
    **de_kw
        Further :func:`scipy.optimize.differential_evolution` keywords (strategy, mutation,
        recombination, init, ...).
    """
    from scipy.optimize import differential_evolution

    n_evals = check_int('n_evals', n_evals, 1)
    population = check_int('population', population, 1)
    multiplier, generations = _de_sizes(space, n_evals, population)
    gen = to_rng(rng)
    counter: dict[str, Any] = {'nfev': 0, 'n_bad': 0, 'best_f': math.inf, 'best_x': None}
    history: list[float] = []

    def wrapped(z: NDArray[np.float64]) -> NDArray[np.float64]:
        x = space.from_internal(np.atleast_2d(z.T))
        costs, bad = clean_costs(evaluate_batch(fun_batch, x), x.shape[0])
        counter['nfev'] += x.shape[0]
        counter['n_bad'] += bad
        i = int(np.argmin(costs))
        if costs[i] < counter['best_f'] or counter['best_x'] is None:
            counter['best_f'], counter['best_x'] = float(costs[i]), x[i].copy()
        history.append(counter['best_f'])
        return costs

    options: dict[str, Any] = {'tol': 0.0, 'atol': 0.0, 'polish': False}
    options.update(de_kw)
    differential_evolution(
        wrapped, bounds=[tuple(b) for b in space.internal_bounds], maxiter=generations,
        popsize=multiplier, vectorized=True, updating='deferred', rng=gen, **options)
    message = f'evaluation budget ({n_evals}) used: {counter["nfev"]} evaluations'
    if counter['n_bad']:
        message += f'; {counter["n_bad"]} non-finite cost(s) replaced by PENALTY_COST'
    return make_result(space, counter['best_x'], counter['best_f'], len(history) - 1,
                        counter['nfev'], message, history)


def de_population_size(space: SearchSpace, population: int) -> int:
    """The DE population ``N = max(5, max(1, population // n) n)`` for a target
    ``population`` (what :func:`de_search` and :class:`DifferentialEvolution` run)."""
    return max(5, max(1, population // space.n) * space.n)


def _de_sizes(space: SearchSpace, n_evals: int, population: int) -> tuple[int, int]:
    """Scipy's popsize multiplier and the DE generations for a budget (see de_search); scipy
    takes at least 5 individuals."""
    multiplier = max(1, population // space.n)
    pop_n = de_population_size(space, population)
    generations = n_evals // pop_n - 1
    if generations < 1:
        msg = (f'n_evals={n_evals!r} too small for a DE population of {pop_n} '
               f'(needs >= {2 * pop_n})')
        raise TunerError(msg)
    return multiplier, generations


# ------------------------------------------------------------------------ ask/tell solvers
class RandomSearch(BatchSolver):
    """Uniform random sampling of the internal box, ask/tell (method ``random``).

    ``iterations + 1`` batches of ``population`` points (the rows of ``x0`` replace the first
    points of the first batch). With the same seed and no x0 the result equals
    ``random_search(fun, space, population * (iterations + 1), rng, batch_size=population)``.
    Checkpoint: replayed (:mod:`ca_tuner.optim.solver`); a replay only redraws the points.
    """

    method = 'random'

    def _propose(self) -> NDArray[np.float64]:
        z = self._lo + (self._hi - self._lo) * self._gen.random((self._p, self._space.n))
        if not self._told and self._x0 is not None:
            z[: self._x0.shape[0]] = self._x0
        return z

    def _finished(self) -> str | None:
        if len(self._told) >= self._iterations + 1:
            return f'evaluation budget ({self._p * (self._iterations + 1)}) used'
        return None


class _Asked(Exception):
    """Raised out of scipy's DE when it asks for the costs of a batch not told yet."""

    def __init__(self, z: NDArray[np.float64]) -> None:
        super().__init__('batch asked')
        self.z = z


class DifferentialEvolution(BatchSolver):
    """``scipy.optimize.differential_evolution`` as an ask/tell solver (method ``de``).

    The settings of :func:`de_search` with the budget ``population * (iterations + 1)``: a DE
    population of ``N = max(5, max(1, population // n) * n)`` individuals, ``budget // N - 1``
    generations (``max_batches`` = ``budget // N`` batches of N), vectorized, deferred
    updating, no polishing, tolerance 0 (it stops early only once its population has fully
    converged); x0 of one row is the first individual, x0 of N rows the whole initial
    population (scipy's ``init``, e.g. a warm start: :mod:`ca_tuner.optim.trust`). With the
    same seed and no x0 the result equals
    ``de_search(fun, space, budget, rng, population=population)``.

    scipy's DE calls the cost function itself, so every ``ask`` runs it anew from the initial
    generator state with a function that returns the told costs and raises at the first batch
    not yet told, which is the batch asked (a deterministic replay of the told history; scipy's
    overhead per ask grows with the generations, a few milliseconds for 50). The checkpoint is
    the same replay (:mod:`ca_tuner.optim.solver`).
    """

    method = 'de'
    packages = ('numpy', 'scipy')
    max_x0_rows = 1

    def _x0_limit(self) -> int:
        """One row (the first individual) or the whole population N."""
        return de_population_size(self._space, self._p)

    def _setup(self) -> None:
        budget = self._p * (self._iterations + 1)
        self._multiplier, self._generations = _de_sizes(self._space, budget, self._p)
        n_pop = de_population_size(self._space, self._p)
        if self._x0 is not None and self._x0.shape[0] not in (1, n_pop):
            msg = (f'x0 has {self._x0.shape[0]} rows; method \'de\' takes 1 (the first '
                   f'individual) or {n_pop} (the initial population)')
            raise TunerError(msg)
        self._next: NDArray[np.float64] | None = None
        self._scipy_done = False
        self._scipy_message = ''

    @property
    def max_batches(self) -> int:
        """Batches of the full budget: ``generations + 1`` (fewer if DE converges)."""
        return self._generations + 1

    def _run_scipy(self) -> None:
        """Replay the told batches through scipy; the next batch, or scipy's end."""
        from scipy.optimize import differential_evolution

        told = self._told
        calls = [0]

        def func(zt: NDArray[np.float64]) -> NDArray[np.float64]:
            z = np.clip(np.atleast_2d(zt.T), self._lo, self._hi)
            j = calls[0]
            if j < len(told):
                if z.shape != told[j][0].shape or not np.array_equal(z, told[j][0]):
                    msg = f'DE replay diverged at batch {j} (scipy version?)'
                    raise TunerError(msg)
                calls[0] += 1
                return told[j][1].copy()
            raise _Asked(np.atleast_2d(zt.T).copy())

        x0 = None if self._x0 is None or self._x0.shape[0] > 1 else self._x0[0]
        init: Any = 'latinhypercube' if self._x0 is None or x0 is not None else self._x0
        try:
            res = differential_evolution(
                func, bounds=[tuple(b) for b in self._space.internal_bounds],
                maxiter=self._generations, popsize=self._multiplier, vectorized=True,
                updating='deferred', rng=rng_from_state(self._rng_state0), tol=0.0, atol=0.0,
                polish=False, x0=x0, init=init)
        except _Asked as asked:
            self._next = asked.z
            return
        self._next = None
        self._scipy_done = True
        self._scipy_message = str(res.message)

    def _propose(self) -> NDArray[np.float64]:
        if self._next is None and not self._scipy_done:
            self._run_scipy()
        if self._next is None:  # pragma: no cover - done is checked before
            msg = 'DE has ended'
            raise TunerError(msg)
        z, self._next = self._next, None
        return z

    def _observe(self, z: NDArray[np.float64], costs: NDArray[np.float64]) -> None:
        self._told.append((z, costs))  # scipy replays this batch too
        try:
            self._run_scipy()
        finally:
            self._told.pop()

    def _finished(self) -> str | None:
        if self._scipy_done:
            budget = self._p * (self._iterations + 1)
            return f'evaluation budget ({budget}) used: {self._nfev} evaluations'
        return None

    def _config(self) -> dict[str, Any]:
        return {'population': self._p, 'iterations': self._iterations, 'target': self._target}
