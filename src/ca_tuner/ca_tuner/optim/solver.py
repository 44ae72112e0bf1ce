"""The ask/tell machinery shared by the methods beside the cultural algorithm (random search,
differential evolution, CMA-ES, Bayesian optimization): argument checks, the asked batch, the
best so far, the result record and a checkpoint that is **replayed**.

A method is a subclass of :class:`BatchSolver` with four hooks: ``_setup`` builds the method's
state from the generator (once, at construction), ``_propose`` returns the next batch in
internal coordinates, ``_observe`` takes its costs, ``_finished`` says why the method itself
has ended (budget, convergence) or None.

Checkpoint (:meth:`BatchSolver.state_dict`, strict JSON): ``version``, ``method``, ``space``,
``config`` (constructor keywords except rng and x0), ``rng`` (the generator's state *before*
anything was drawn from it), ``x0`` (external values or null), ``told`` (every told batch:
internal coordinates and the costs after :func:`~ca_tuner.optim.common.clean_costs`),
``pending`` (asked, not told, or null), ``stop_message``, ``packages`` (versions of the
packages the method runs on), and for reading only ``nit``, ``nfev``, ``n_nonfinite``,
``history``. :meth:`BatchSolver.from_state` builds the solver anew from ``config``, ``rng`` and
``x0`` and tells it the stored batches again in order: a method is deterministic given its
seed and the costs it is told, so the replayed solver is in exactly the state of the original.
Every re-proposed batch must equal the stored one bit for bit; if it does not (e.g. another
version of a package), :class:`~ca_tuner.errors.TunerError` says so instead of continuing on a
different path. The replay costs the method's own work of the run so far again (no
evaluations).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from importlib import metadata
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError
from ca_tuner.optim.asktell import AskTell
from ca_tuner.optim.checkpoint import STATE_VERSION, rng_from_state, rng_state
from ca_tuner.optim.common import check_float, check_int, to_rng
from ca_tuner.optim.space import SearchSpace

__all__ = ['BatchSolver', 'package_versions']

S = TypeVar('S', bound='BatchSolver')


def package_versions(*names: str) -> dict[str, str | None]:
    """Installed versions of the distributions ``names`` (None if not installed)."""
    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


class BatchSolver(AskTell):
    """Base of the ask/tell solvers beside the CA: one batch per ``ask``/``tell`` pair.

    Parameters
    ----------
    space : SearchSpace
        Decision variables and bounds; the methods search its internal box (the value, or
        ``log10`` of it for ``log=True`` variables).
    population : int
        Candidates per batch (the CA's p), >= 1 (a method may need more).
    iterations : int
        Batches after the first one, >= 0: the budget is ``population * (iterations + 1)``
        evaluations, as for the CA (a method may round it, see its class).
    target : float, optional
        Stop as soon as the best cost is <= target.
    rng : numpy.random.Generator, int or None
        Randomness source, converted once; the seeds of a method's package are drawn from it.
    x0 : array_like, shape (n,) or (k, n), optional
        Initial guesses inside the bounds; what a method does with them is in its class.

    Notes
    -----
    Same contract as :class:`~ca_tuner.optim.ca.CulturalAlgorithm`: ``ask()`` again before
    ``tell`` returns the same batch, ``tell`` takes exactly that batch, non-finite costs count
    as :data:`~ca_tuner.optim.common.PENALTY_COST`, ``result().nit`` is the number of told
    batches minus one and ``history`` the best cost after each batch.
    """

    #: name of the method (``state_dict()['method']``)
    method: ClassVar[str] = ''
    #: distributions whose versions are recorded in the checkpoint
    packages: ClassVar[tuple[str, ...]] = ('numpy',)
    #: largest number of rows of x0 the method takes (None: the population)
    max_x0_rows: ClassVar[int | None] = None
    #: smallest population the method takes
    min_population: ClassVar[int] = 1

    def __init__(self, space: SearchSpace, *, population: int = 20, iterations: int = 50,
                 target: float | None = None, rng: np.random.Generator | int | None = None,
                 x0: ArrayLike | None = None) -> None:
        self._init_asktell(space)
        self._p = check_int('population', population, self.min_population)
        self._iterations = check_int('iterations', iterations, 0)
        self._target = None if target is None else check_float(
            'target', target, -math.inf, math.inf)
        gen = to_rng(rng)
        self._rng_state0 = rng_state(gen)
        self._gen = gen
        self._x0_ext: NDArray[np.float64] | None = None
        self._x0: NDArray[np.float64] | None = None
        if x0 is not None:
            limit = self._x0_limit()
            guess = self._check_x0(x0, limit, f'the {limit} that method {self.method!r} takes '
                                              f'(population={self._p})')
            self._x0_ext = guess
            self._x0 = np.clip(space.to_internal(guess), self._lo, self._hi)
        self._told: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []
        self._best_z: NDArray[np.float64] = np.full(space.n, math.nan)
        self._best_f = math.inf
        self._setup()

    # -------------------------------------------------------------------- method hooks
    def _x0_limit(self) -> int:
        """Largest number of rows of x0 (:attr:`max_x0_rows`, None: the population)."""
        return self._p if self.max_x0_rows is None else self.max_x0_rows

    def _setup(self) -> None:
        """Build the method's state from ``self._gen`` (called once, by the constructor)."""

    def _propose(self) -> NDArray[np.float64]:
        """The next batch, internal coordinates, shape (k, n)."""
        raise NotImplementedError

    def _observe(self, z: NDArray[np.float64], costs: NDArray[np.float64]) -> None:
        """Take the (clean) costs of the batch ``z`` that :meth:`_propose` returned."""

    def _finished(self) -> str | None:
        """Why the method has ended (only asked once something was told), or None."""
        if len(self._told) >= self._iterations + 1:
            return f'maximum number of iterations ({self._iterations}) reached'
        return None

    def _config(self) -> dict[str, Any]:
        """Constructor keywords except rng and x0 (JSON-safe)."""
        return {'population': self._p, 'iterations': self._iterations, 'target': self._target}

    # ---------------------------------------------------------------------- properties
    @property
    def nit(self) -> int:
        """Batches told after the first one (0 after the first batch)."""
        return max(0, len(self._told) - 1)

    @property
    def max_batches(self) -> int:
        """Batches of the full budget (``iterations + 1`` unless the method rounds it)."""
        return self._iterations + 1

    # --------------------------------------------------------- AskTell hooks (asktell.py)
    def _end_message(self) -> str | None:
        if self._stop_message is not None:
            return self._stop_message
        if not self._told:
            return None
        if self._target is not None and self._best_f <= self._target:
            return f'target cost {self._target!r} reached'
        return self._finished()

    def _new_batch(self) -> NDArray[np.float64]:
        z = np.asarray(self._propose(), dtype=float)
        if z.ndim != 2 or z.shape[1] != self._space.n or z.shape[0] < 1:
            msg = f'method {self.method!r} proposed a batch of shape {z.shape!r}'
            raise TunerError(msg)
        clipped: NDArray[np.float64] = np.clip(z, self._lo, self._hi)
        return clipped

    def _take(self, z: NDArray[np.float64], clean: NDArray[np.float64]) -> None:
        self._observe(z, clean)
        self._told.append((z, clean))
        self._nfev += z.shape[0]
        i = int(np.argmin(clean))
        if clean[i] < self._best_f or len(self._told) == 1:
            self._best_z, self._best_f = z[i].copy(), float(clean[i])
        self._history.append(self._best_f)

    def _best(self) -> tuple[NDArray[np.float64], float] | None:
        return (self._best_z, self._best_f) if self._told else None

    # ---------------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict[str, Any]:
        """JSON-serializable snapshot: settings, initial generator state, the told batches."""
        return {
            'version': STATE_VERSION,
            'method': self.method,
            'space': self._space.to_list(),
            'config': self._config(),
            'rng': self._rng_state0,
            'x0': None if self._x0_ext is None else self._x0_ext.tolist(),
            'told': [{'x': z.tolist(), 'costs': c.tolist()} for z, c in self._told],
            'pending': None if self._pending is None else self._pending.tolist(),
            'stop_message': self._stop_message,
            'packages': package_versions(*self.packages),
            'nit': self.nit,
            'nfev': self._nfev,
            'n_nonfinite': self._n_nonfinite,
            'history': list(self._history),
        }

    @classmethod
    def from_state(cls: type[S], state: Mapping[str, Any]) -> S:
        """Rebuild a solver from :meth:`state_dict` output by replaying its told batches.

        Raises
        ------
        TunerError
            Unknown version, another method, a malformed checkpoint, or a batch that does
            not replay (the method's package behaves differently from the one that wrote it).
        """
        if not isinstance(state, Mapping) or state.get('version') != STATE_VERSION:
            version = state.get('version') if isinstance(state, Mapping) else None
            msg = f'unsupported checkpoint version {version!r}, expected {STATE_VERSION!r}'
            raise TunerError(msg)
        if state.get('method') != cls.method:
            msg = f'checkpoint of method {state.get("method")!r}, not {cls.method!r}'
            raise TunerError(msg)
        try:
            space = SearchSpace.from_list(state['space'])
            solver = cls(space, rng=rng_from_state(state['rng']), x0=state['x0'],
                         **dict(state['config']))
            told = [(np.array(b['x'], dtype=float).reshape(-1, space.n),
                     np.array(b['costs'], dtype=float)) for b in state['told']]
            pending = state['pending']
            pending_z = None if pending is None else np.array(
                pending, dtype=float).reshape(-1, space.n)
            n_nonfinite = int(state['n_nonfinite'])
            stop_message = state['stop_message']
        except (KeyError, TypeError, ValueError) as err:
            if isinstance(err, TunerError):
                raise
            msg = f'malformed checkpoint: {err!r}'
            raise TunerError(msg) from err
        for g, (z, costs) in enumerate(told):
            solver._replay_check(g, z)
            if costs.shape != (z.shape[0],):
                msg = f'malformed checkpoint: batch {g} has {costs.shape!r} costs'
                raise TunerError(msg)
            solver._take(z, costs)
        if pending_z is not None:
            solver._replay_check(len(told), pending_z)
            solver._pending = pending_z
        solver._n_nonfinite = n_nonfinite
        solver._stop_message = stop_message
        return solver

    def _replay_check(self, g: int, stored: NDArray[np.float64]) -> None:
        if self._end_message() is not None:
            msg = (f'checkpoint does not replay: method {self.method!r} ended before batch {g} '
                   f'({self._end_message()!r})')
            raise TunerError(msg)
        z = self._new_batch()
        if z.shape != stored.shape or not np.array_equal(z, stored):
            versions = package_versions(*self.packages)
            msg = (f'checkpoint does not replay: batch {g} of method {self.method!r} differs '
                   f'from the stored one (written by other package versions? now {versions!r})')
            raise TunerError(msg)
