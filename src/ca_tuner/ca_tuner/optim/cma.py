"""CMA-ES (the ``cmaes`` package's :class:`cmaes.CMA`) as an ask/tell solver (method ``cmaes``).

The search runs in the *normalised* box: internal coordinates of the search space (the value,
or ``log10`` of it for ``log=True`` variables) mapped linearly to ``[0, 1]^n``, so that one step
size ``sigma0`` fits every variable. ``cmaes`` handles the bounds: a sample outside the box is
drawn again (up to 100 times), then clipped, so every asked candidate lies inside the bounds.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError
from ca_tuner.optim.common import check_float
from ca_tuner.optim.solver import BatchSolver
from ca_tuner.optim.space import SearchSpace

__all__ = ['CMAES']


class CMAES(BatchSolver):
    """CMA-ES in the normalised box, one generation per ``ask``/``tell`` pair.

    Parameters
    ----------
    space : SearchSpace
        Decision variables and bounds.
    population : int
        CMA-ES population (lambda), >= 2 (default 20, the CA's p; ``cmaes`` itself would take
        ``4 + floor(3 ln n)``, 7 for n = 3).
    iterations : int
        Generations after the first: ``population * (iterations + 1)`` evaluations.
    sigma0 : float
        Initial step size as a fraction of the box width (normalised units), in (0, 1];
        default 0.3.
    target : float, optional
        Stop as soon as the best cost is <= target.
    rng : numpy.random.Generator, int or None
        Randomness source; the seed of ``cmaes`` is drawn from it once.
    x0 : array_like, shape (n,) or (1, n), optional
        Initial mean (inside the bounds); default the centre of the normalised box. It is
        where the search starts, not a candidate of the first batch (unless ``evaluate_x0``).
    evaluate_x0 : bool
        With ``x0``: the first candidate of the first batch is the mean itself (told to
        ``cmaes`` as one of the population; a warm start evaluates its incumbent first).

    Notes
    -----
    The run also ends when ``CMA.should_stop()`` holds (the distribution has collapsed:
    function values flat to 1e-12 over the recent generations, step below 1e-12 of sigma0,
    condition number above 1e14, no effect of a step on the mean).

    Checkpoint: the told history is **replayed** (:mod:`ca_tuner.optim.solver`), not a pickle
    of the ``CMA`` object: ``cmaes`` leaves its random generator out of a pickle and gives the
    unpickled object a fresh, unseeded one, so a pickled run would not continue as the
    uninterrupted one. The replay rebuilds ``CMA`` with the same seed and asks and tells it
    the stored generations again (microseconds each).
    """

    method = 'cmaes'
    packages = ('numpy', 'cmaes')
    max_x0_rows = 1
    min_population = 2

    def __init__(self, space: SearchSpace, *, population: int = 20, iterations: int = 50,
                 sigma0: float = 0.3, target: float | None = None,
                 rng: np.random.Generator | int | None = None,
                 x0: ArrayLike | None = None, evaluate_x0: bool = False) -> None:
        self._sigma0 = check_float('sigma0', sigma0, 0.0, 1.0, lo_open=True)
        if not isinstance(evaluate_x0, bool):
            msg = f'evaluate_x0 must be a bool, got {evaluate_x0!r}'
            raise TunerError(msg)
        self._evaluate_x0 = evaluate_x0
        super().__init__(space, population=population, iterations=iterations, target=target,
                         rng=rng, x0=x0)

    def _setup(self) -> None:
        from cmaes import CMA

        n = self._space.n
        width = self._hi - self._lo
        if self._x0 is None:
            mean = np.full(n, 0.5)
        else:
            mean = np.clip((self._x0[0] - self._lo) / width, 0.0, 1.0)
        self._mean0 = mean.copy()
        seed = int(self._gen.integers(0, 2**31 - 1))
        bounds = np.column_stack([np.zeros(n), np.ones(n)])
        try:
            self._cma = CMA(mean=mean, sigma=self._sigma0, bounds=bounds, seed=seed,
                            population_size=self._p)
        except AssertionError as err:  # cmaes checks its arguments with assert
            msg = f'cmaes refused population={self._p!r}, sigma0={self._sigma0!r}: {err}'
            raise TunerError(msg) from err
        self._z: NDArray[np.float64] | None = None
        self._cma_stop = False

    def _propose(self) -> NDArray[np.float64]:
        z = np.array([self._cma.ask() for _ in range(self._p)], dtype=float)
        if self._evaluate_x0 and self._x0 is not None and not self._told:
            z[0] = self._mean0
        self._z = z
        return self._lo + z * (self._hi - self._lo)

    def _observe(self, z: NDArray[np.float64], costs: NDArray[np.float64]) -> None:
        assert self._z is not None  # the batch proposed last, in normalised units
        self._cma.tell([(self._z[i], float(costs[i])) for i in range(self._p)])
        self._z = None
        self._cma_stop = bool(self._cma.should_stop())

    def _finished(self) -> str | None:
        if self._cma_stop:
            return (f'CMA-ES stopping criterion met after {len(self._told)} generation(s) '
                    f'(step size {self.sigma:.3g} of the box)')
        return super()._finished()

    def _config(self) -> dict[str, Any]:
        config = {**super()._config(), 'sigma0': self._sigma0}
        if self._evaluate_x0:  # absent from checkpoints written before the option
            config['evaluate_x0'] = True
        return config

    @property
    def sigma(self) -> float:
        """Current step size in normalised units (fraction of the box width)."""
        return float(getattr(self._cma, '_sigma', math.nan))
