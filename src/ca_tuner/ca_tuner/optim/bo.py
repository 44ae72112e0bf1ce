"""Bayesian optimization with optuna's TPE sampler as an ask/tell solver (method ``bo``).

Tree-structured Parzen estimator (``optuna.samplers.TPESampler``, multivariate, with the
constant liar for batches): a sequential model-based optimiser that models the densities of
good and bad candidates instead of the cost itself, so noisy costs are averaged rather than
interpolated. Why TPE rather than a Gaussian process: ``src/ca_tuner/README.md`` (section
Methods). The search runs in the internal box of the search space (uniform in the value, or
in ``log10`` of it for ``log=True`` variables), so every asked candidate lies inside the bounds.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.optim.common import check_int
from ca_tuner.optim.solver import BatchSolver
from ca_tuner.optim.space import SearchSpace

__all__ = ['BayesianOptimization']


class BayesianOptimization(BatchSolver):
    """TPE (optuna) in the internal box, one batch of trials per ``ask``/``tell`` pair.

    Parameters
    ----------
    space : SearchSpace
        Decision variables and bounds (optuna parameters named as the variables).
    population : int
        Trials per batch (asked together; the constant liar keeps them apart), >= 1.
    iterations : int
        Batches after the first: ``population * (iterations + 1)`` evaluations.
    n_startup : int, optional
        Trials sampled uniformly at random before TPE models the costs, >= 1; default
        ``population`` (the first batch, like the CA's initial population).
    target : float, optional
        Stop as soon as the best cost is <= target.
    rng : numpy.random.Generator, int or None
        Randomness source; the sampler's seed is drawn from it once.
    x0 : array_like, shape (n,) or (k, n), optional
        Initial guesses (k <= population, inside the bounds): the first trials of the first
        batch (``study.enqueue_trial``).

    Notes
    -----
    An in-memory study (no database). optuna's logger is set to warnings only (it would log
    every trial), which holds for the whole process.

    Checkpoint: the told history is **replayed** (:mod:`ca_tuner.optim.solver`): a new study
    with the same sampler seed is asked and told the stored batches again; TPE is
    deterministic given its seed and the told values, so the replayed study is the original
    one. Pickling the study is not used: it would tie a checkpoint to optuna's private
    classes, while the replay keeps it plain JSON and checks every replayed batch against the
    stored one. The replay repeats the sampler's work (5-12 s for 1020 trials here).
    """

    method = 'bo'
    packages = ('numpy', 'optuna')

    def __init__(self, space: SearchSpace, *, population: int = 20, iterations: int = 50,
                 n_startup: int | None = None, target: float | None = None,
                 rng: np.random.Generator | int | None = None,
                 x0: ArrayLike | None = None) -> None:
        self._n_startup = None if n_startup is None else check_int('n_startup', n_startup, 1)
        super().__init__(space, population=population, iterations=iterations, target=target,
                         rng=rng, x0=x0)

    def _setup(self) -> None:
        import optuna
        from optuna.distributions import BaseDistribution, FloatDistribution

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        seed = int(self._gen.integers(0, 2**31 - 1))
        n_startup = self._p if self._n_startup is None else self._n_startup
        sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=n_startup,
                                             multivariate=True, constant_liar=True)
        self._study = optuna.create_study(direction='minimize', sampler=sampler)
        self._names = self._space.names
        self._dists: dict[str, BaseDistribution] = {
            name: FloatDistribution(float(lo), float(hi))
            for name, lo, hi in zip(self._names, self._lo, self._hi, strict=True)}
        if self._x0 is not None:
            for row in self._x0:
                self._study.enqueue_trial({name: float(v) for name, v
                                           in zip(self._names, row, strict=True)})
        self._trials: list[Any] = []

    def _propose(self) -> NDArray[np.float64]:
        self._trials = [self._study.ask(self._dists) for _ in range(self._p)]
        return np.array([[float(t.params[name]) for name in self._names] for t in self._trials],
                        dtype=float)

    def _observe(self, z: NDArray[np.float64], costs: NDArray[np.float64]) -> None:
        for trial, cost in zip(self._trials, costs, strict=True):
            self._study.tell(trial, float(cost))
        self._trials = []

    def _config(self) -> dict[str, Any]:
        return {**super()._config(), 'n_startup': self._n_startup}
