"""The ask/tell bookkeeping every method shares: :class:`AskTell`.

The cultural algorithm (:class:`~ca_tuner.optim.ca.CulturalAlgorithm`) and the other methods
(:class:`~ca_tuner.optim.solver.BatchSolver`) differ in how they propose a batch and what they
learn from its costs; what a caller sees is the same and lives here once:

* ``ask()`` returns the pending batch (external units), proposing one only if none is pending,
  and refuses once the run has ended;
* ``tell(x, costs)`` takes exactly the asked batch, replaces non-finite costs by
  :data:`~ca_tuner.optim.common.PENALTY_COST` (counted) and hands the batch on;
* ``stop(message)`` ends the run; ``result()`` is the best so far as a
  :class:`~ca_tuner.records.TuneResult`.

A subclass calls :meth:`AskTell._init_asktell` in its constructor and gives four hooks:
``_end_message`` (why the run has ended, or None), ``_new_batch`` (the next batch, internal
coordinates), ``_take(z, clean)`` (the told batch and its cleaned costs; it counts ``_nfev``
and appends to ``_history``) and ``_best`` (internal point and cost of the best so far, or None
before anything was told); and the ``nit`` property.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError
from ca_tuner.optim.common import clean_costs, make_result
from ca_tuner.optim.space import SearchSpace
from ca_tuner.records import TuneResult

__all__ = ['AskTell']


class AskTell:
    """Base of the ask/tell solvers (module docstring)."""

    _space: SearchSpace
    _lo: NDArray[np.float64]
    _hi: NDArray[np.float64]
    _pending: NDArray[np.float64] | None
    _nfev: int
    _n_nonfinite: int
    _history: list[float]
    _stop_message: str | None

    def _init_asktell(self, space: SearchSpace) -> None:
        """Check ``space`` and set up the shared state (no batch pending, nothing told)."""
        if not isinstance(space, SearchSpace):
            msg = f'space must be a SearchSpace, got {space!r}'
            raise TunerError(msg)
        self._space = space
        ib = space.internal_bounds
        self._lo = ib[:, 0].copy()
        self._hi = ib[:, 1].copy()
        self._pending = None
        self._nfev = 0
        self._n_nonfinite = 0
        self._history = []
        self._stop_message = None

    def _check_x0(self, x0: ArrayLike, limit: int, what: str) -> NDArray[np.float64]:
        """``x0`` as (k, n) external values: at most ``limit`` rows, inside the bounds.

        ``what`` ends the too-many-rows message (e.g. ``'population=20'``).
        """
        guess = np.atleast_2d(self._space.check(x0))
        if guess.shape[0] > limit:
            msg = f'x0 has {guess.shape[0]} rows, more than {what}'
            raise TunerError(msg)
        if not self._space.contains(guess):
            msg = f'x0 must lie inside the bounds {self._space.bounds.tolist()!r}, got {x0!r}'
            raise TunerError(msg)
        return guess

    # ------------------------------------------------------------------------ hooks
    def _end_message(self) -> str | None:
        raise NotImplementedError

    def _new_batch(self) -> NDArray[np.float64]:
        raise NotImplementedError

    def _take(self, z: NDArray[np.float64], clean: NDArray[np.float64]) -> None:
        raise NotImplementedError

    def _best(self) -> tuple[NDArray[np.float64], float] | None:
        raise NotImplementedError

    @property
    def nit(self) -> int:
        """Batches told after the first one."""
        raise NotImplementedError

    # ---------------------------------------------------------------------- properties
    @property
    def space(self) -> SearchSpace:
        """The search space."""
        return self._space

    @property
    def nfev(self) -> int:
        """Evaluations told so far."""
        return self._nfev

    @property
    def done(self) -> bool:
        """Whether the run has ended (budget, target, the method's own end, or :meth:`stop`)."""
        return self._end_message() is not None

    # ------------------------------------------------------------------------ ask/tell
    def ask(self) -> NDArray[np.float64]:
        """Return the batch of candidates to evaluate, shape (k, n), external units.

        Raises
        ------
        TunerError
            The run has ended.
        """
        message = self._end_message()
        if message is not None:
            msg = f'ask() after the run ended: {message!r}'
            raise TunerError(msg)
        if self._pending is None:
            self._pending = self._new_batch()
        return self._space.from_internal(self._pending)

    def tell(self, x: ArrayLike, costs: ArrayLike) -> None:
        """Take the costs of the batch returned by the last :meth:`ask`.

        Parameters
        ----------
        x : array_like, shape (k, n)
            Exactly the batch returned by :meth:`ask`.
        costs : array_like, shape (k,)
            Costs (lower is better); non-finite values count as ``PENALTY_COST``.

        Raises
        ------
        TunerError
            No pending ask, a different batch, or wrong cost shape.
        """
        if self._pending is None:
            msg = 'tell() without a pending ask(); call ask() first'
            raise TunerError(msg)
        asked = self._space.from_internal(self._pending)
        arr = np.asarray(x, dtype=float)
        if arr.shape != asked.shape or not np.array_equal(arr, asked):
            msg = f'tell() got a batch of shape {arr.shape!r} that is not the one asked'
            raise TunerError(msg)
        clean, n_bad = clean_costs(costs, arr.shape[0])
        z = self._pending
        self._pending = None
        self._n_nonfinite += n_bad
        self._take(z, clean)

    def stop(self, message: str = 'stopped by request') -> None:
        """End the run; later :meth:`ask` calls raise, :meth:`result` reports ``message``."""
        self._stop_message = str(message)
        self._pending = None

    def result(self) -> TuneResult:
        """The best-so-far result (``message='running'`` while the run continues).

        Raises
        ------
        TunerError
            Nothing has been evaluated yet.
        """
        best = self._best()
        if best is None:
            msg = 'result() before the first batch was evaluated'
            raise TunerError(msg)
        z, f = best
        message = self._end_message() or 'running'
        if self._n_nonfinite and message != 'running':
            message += f'; {self._n_nonfinite} non-finite cost(s) replaced by PENALTY_COST'
        return make_result(self._space, self._space.from_internal(z), f, self.nit,
                           self._nfev, message, self._history)

