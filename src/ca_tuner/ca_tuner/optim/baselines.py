"""Baselines with the cultural algorithm's result record and batched cost function: uniform
random search and ``scipy.optimize.differential_evolution`` (vectorized, equal budget).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ca_tuner.errors import TunerError
from ca_tuner.optim.common import (
    FunBatch,
    check_int,
    clean_costs,
    evaluate_batch,
    make_result,
    to_rng,
)
from ca_tuner.optim.space import SearchSpace
from ca_tuner.records import TuneResult

__all__ = ['de_search', 'random_search']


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
    not required; at least n); with ``N`` individuals, DE runs ``n_evals // N - 1``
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
    multiplier = max(1, population // space.n)
    pop_n = multiplier * space.n
    generations = n_evals // pop_n - 1
    if generations < 1:
        msg = (f'n_evals={n_evals!r} too small for a DE population of {pop_n} '
               f'(needs >= {2 * pop_n})')
        raise TunerError(msg)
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
