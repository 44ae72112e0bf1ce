"""What the cultural algorithm and the baselines share: the batched cost contract (a
``fun_batch`` maps candidates (k, n) to costs (k,); non-finite costs become :data:`PENALTY_COST`),
argument checks, the randomness source and the :class:`~ca_tuner.records.TuneResult` they build.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError
from ca_tuner.optim.space import SearchSpace
from ca_tuner.records import TuneResult

__all__ = ['PENALTY_COST', 'FunBatch', 'Solver', 'check_float', 'check_int', 'clean_costs',
           'evaluate_batch', 'make_result', 'run_solver', 'to_rng']

#: Cost that replaces a non-finite cost (NaN, +-inf) returned by the cost function.
PENALTY_COST = 1e300

FunBatch = Callable[[NDArray[np.float64]], ArrayLike]


class Solver(Protocol):
    """The ask/tell interface every method has (:mod:`ca_tuner.optim.methods`).

    ``ask()`` returns the batch (k, n) to evaluate, in external units and inside the bounds
    (the same batch until ``tell``); ``tell(x, costs)`` takes exactly that batch and its (k,)
    costs; ``state_dict()`` is a strict-JSON checkpoint that the method's ``from_state``
    continues bit for bit; ``result()`` is the best so far as a :class:`TuneResult`.
    """

    @property
    def space(self) -> SearchSpace:
        """The search space."""
        ...

    @property
    def nit(self) -> int:
        """Batches told after the first one."""
        ...

    @property
    def nfev(self) -> int:
        """Evaluations told so far."""
        ...

    @property
    def done(self) -> bool:
        """Whether the run has ended."""
        ...

    def ask(self) -> NDArray[np.float64]:
        """The batch to evaluate, (k, n), external units."""
        ...

    def tell(self, x: ArrayLike, costs: ArrayLike) -> None:
        """The costs of the asked batch."""
        ...

    def stop(self, message: str = 'stopped by request') -> None:
        """End the run."""
        ...

    def result(self) -> TuneResult:
        """The best so far."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Strict-JSON checkpoint."""
        ...


def make_result(space: SearchSpace, x: NDArray[np.float64], fun: float, nit: int, nfev: int,
                message: str, history: list[float] | tuple[float, ...]) -> TuneResult:
    """The result record; costs at :data:`PENALTY_COST` report as ``inf``."""
    x = np.array(x, dtype=float)
    x.setflags(write=False)
    finite_fun = float(fun) if fun < PENALTY_COST else math.inf
    return TuneResult(
        x=x, fun=finite_fun, nit=int(nit), nfev=int(nfev),
        success=bool(math.isfinite(finite_fun)) and message != 'running',
        message=message,
        history=tuple(float(h) if h < PENALTY_COST else math.inf for h in history),
        x_dict=space.to_dict(x),
    )


def to_rng(rng: np.random.Generator | int | None) -> np.random.Generator:
    """``rng`` as a Generator (converted once, then passed down)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or (isinstance(rng, (int, np.integer)) and not isinstance(rng, bool)):
        return np.random.default_rng(rng)
    msg = f'rng must be a numpy Generator, an int seed or None, got {rng!r}'
    raise TunerError(msg)


def check_int(name: str, value: Any, minimum: int) -> int:
    """``value`` as an int >= ``minimum`` (bools refused), else :class:`TunerError`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        msg = f'{name} must be an integer >= {minimum}, got {value!r}'
        raise TunerError(msg)
    return int(value)


def check_float(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False) -> float:
    """``value`` as a float in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""
    try:
        val = float(value)
    except (TypeError, ValueError) as err:
        msg = f'{name} must be a number, got {value!r}'
        raise TunerError(msg) from err
    if isinstance(value, bool) or not math.isfinite(val) or val > hi or val < lo or (
            lo_open and val == lo):
        bracket = '(' if lo_open else '['
        msg = f'{name} must be in {bracket}{lo}, {hi}], got {value!r}'
        raise TunerError(msg)
    return val


def clean_costs(costs: ArrayLike, k: int) -> tuple[NDArray[np.float64], int]:
    """Costs as float array (k,), non-finite replaced by PENALTY_COST; also the count."""
    try:
        arr = np.array(costs, dtype=float)
    except (TypeError, ValueError) as err:
        msg = f'costs must be numbers, got {costs!r}'
        raise TunerError(msg) from err
    if arr.shape != (k,):
        msg = f'expected {k} costs of shape ({k},), got shape {arr.shape!r}'
        raise TunerError(msg)
    bad = ~np.isfinite(arr)
    arr[bad] = PENALTY_COST
    np.minimum(arr, PENALTY_COST, out=arr)
    return arr, int(np.count_nonzero(bad))


def evaluate_batch(fun_batch: FunBatch, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``fun_batch(x)`` on a copy of ``x``, checked to be (k,) costs."""
    costs = fun_batch(x.copy())
    arr = np.asarray(costs, dtype=float)
    if arr.shape != (x.shape[0],):
        msg = (f'fun_batch must return {x.shape[0]} costs of shape ({x.shape[0]},) for a '
               f'batch of shape {x.shape!r}, got shape {arr.shape!r}')
        raise TunerError(msg)
    return arr


def run_solver(solver: Solver, space: SearchSpace, fun_batch: FunBatch,
               callback: Callable[[TuneResult], bool | None] | None = None,
               checkpoint: Callable[[dict[str, Any]], None] | None = None) -> TuneResult:
    """The run loop of every method: ask, evaluate, tell, ``checkpoint(state_dict)`` after
    every tell, ``callback(result)`` after every batch (True stops the run, message
    ``'stopped by callback'``); the final result.

    Raises
    ------
    TunerError
        ``solver`` (e.g. one resumed from a checkpoint) searches another space than ``space``.
    """
    if solver.space != space:
        msg = f'checkpoint space {solver.space!r} differs from {space!r}'
        raise TunerError(msg)
    while not solver.done:
        x = solver.ask()
        solver.tell(x, evaluate_batch(fun_batch, x))
        if checkpoint is not None:
            checkpoint(solver.state_dict())
        if callback is not None and not solver.done and callback(solver.result()) is True:
            solver.stop('stopped by callback')
    return solver.result()
