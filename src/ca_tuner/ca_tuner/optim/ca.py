"""Cultural algorithm (paper 2.2.2, steps A-I; Table 3 defaults) with an ask/tell interface.

A cultural algorithm evolves a *population space* of candidate solutions and keeps a *belief
space* of knowledge extracted from the best of them (Reynolds 1994; Chung and Reynolds 1996).
This module implements the paper's steps A-I as follows; the README repeats the same rules.

Coordinates
    The search runs in the internal coordinates of the :class:`~ca_tuner.optim.space.SearchSpace`
    (the value, or ``log10`` of it for ``log=True`` variables); candidates given to the cost
    function are always external values inside the bounds.

A. Initial population
    ``population`` (p) individuals drawn uniformly in the box; rows of ``x0`` replace the first
    individuals.
B, E. Evaluation
    The caller evaluates the batch returned by :meth:`CulturalAlgorithm.ask` and hands the costs
    to :meth:`CulturalAlgorithm.tell`. A non-finite cost (NaN, +-inf) is replaced by
    :data:`PENALTY_COST`, a huge finite value, so the run never fails on a diverged episode.
C, H. Belief space
    *Situational knowledge*: the best individual seen so far ``s`` and its cost.
    *Normative knowledge*: per variable j an interval ``[l_j, u_j]`` with the costs ``L_j``,
    ``U_j`` of the individuals that set its bounds. It starts as the box with ``L = U = +inf``.
    After each generation the *accepted* individuals, the best ``ceil(acceptance * p)`` of the
    population, update it in order of increasing cost ``f`` by the Chung-Reynolds rules::

        if x_j <= l_j or f < L_j:  l_j, L_j = x_j, f
        if x_j >= u_j or f < U_j:  u_j, U_j = x_j, f

    The interval thus widens to cover accepted individuals outside it, and moves to a better
    individual inside it (shrinks). ``size_j = u_j - l_j`` (floored at ``1e-12`` of the box
    width so that the search never freezes).
D. Variation (influence of the belief space)
    Each parent ``x`` makes one offspring ``x'``; for each variable j independently, with
    ``z = alpha * size_j * N(0, 1)``:

    * with probability ``beta``, *situational influence*: step towards the best-so-far,
      ``x'_j = x_j + sign(s_j - x_j) * |z|`` (``x_j + z`` if ``x_j == s_j``);
    * otherwise (probability ``1 - beta``), *normative influence*: step into the interval,
      ``x'_j = x_j + |z|`` if ``x_j < l_j``, ``x_j - |z|`` if ``x_j > u_j``, ``x_j + z`` inside.

    So **alpha** is the mutation step relative to the width of the normative interval (the step
    shrinks as the accepted individuals concentrate), and **beta** is the probability, per
    variable, that situational rather than normative knowledge directs the step.
    Bounds: an offspring outside the box is *reflected* at the bound it crossed and then clipped
    (``bounds_handling='reflect'``, default) or just clipped (``'clip'``); no candidate is ever
    outside the box.
F, G. Competition and selection
    Parents and offspring form a pool of 2p. Each individual meets ``competitions`` (c)
    opponents drawn uniformly with replacement from the other 2p - 1 and scores one win per
    opponent whose cost is not lower than its own. The p individuals with the most wins
    survive (ties: lower cost, then pool order). The pool's best always wins all its
    competitions, so the best-so-far is never lost (elitism).
I. Termination
    After ``iterations`` generations, when the best cost reaches ``target`` (if given), or when
    :meth:`CulturalAlgorithm.stop` is called (e.g. by an ``optimize`` callback).

Budget: ``p * (iterations + 1)`` evaluations (the initial population plus p per generation);
with the Table 3 defaults 20 * 51 = 1020.

Examples
--------
>>> import numpy as np
>>> from ca_tuner.optim.space import SearchSpace, Variable
>>> space = SearchSpace([Variable('a', -5.0, 5.0), Variable('b', -5.0, 5.0)])
>>> res = optimize(lambda x: np.sum(x**2, axis=1), space, rng=1)
>>> res.nfev, res.fun < 1e-6
(1020, True)

The ask/tell bookkeeping (pending batch, cost cleaning, stop, result) is the one of every
method, :class:`~ca_tuner.optim.asktell.AskTell`; the belief space and the checkpoint encoding
are in their own modules.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError
from ca_tuner.optim.asktell import AskTell
from ca_tuner.optim.belief import BeliefSpace
from ca_tuner.optim.checkpoint import STATE_VERSION, dec, enc, rng_from_state, rng_state
from ca_tuner.optim.common import (
    PENALTY_COST,
    FunBatch,
    check_float,
    check_int,
    run_solver,
    to_rng,
)
from ca_tuner.optim.space import SearchSpace
from ca_tuner.records import TuneResult

__all__ = ['PENALTY_COST', 'STATE_VERSION', 'CulturalAlgorithm', 'optimize']

#: Floor of the normative interval width, as a fraction of the box width (internal units).
_MIN_WIDTH_FRACTION = 1e-12


# ------------------------------------------------------------------------------ solver
class CulturalAlgorithm(AskTell):
    """Cultural algorithm solver, one generation per ``ask``/``tell`` pair.

    Parameters
    ----------
    space : SearchSpace
        Decision variables and bounds.
    population : int
        Population size p (Table 3: 20), >= 2.
    iterations : int
        Generations after the initial population (Table 3: 50), >= 0.
    alpha : float
        Step scale relative to the normative interval width, > 0 (Table 3: 0.3).
    beta : float
        Probability in [0, 1] of situational (vs normative) influence per variable (Table 3: 0.5).
    acceptance : float
        Accepted fraction in (0, 1]; ``ceil(acceptance * p)`` individuals update the belief
        space (Table 3: 0.35, i.e. 7 of 20).
    competitions : int, optional
        Opponents per individual in the selection tournament, in [1, 2p - 1]; default
        ``min(10, 2p - 1)``.
    bounds_handling : {'reflect', 'clip'}
        How an offspring outside the box is brought back.
    target : float, optional
        Stop as soon as the best cost is <= target (step I, "acceptable solution found").
    rng : numpy.random.Generator, int or None
        Randomness source, converted once with ``numpy.random.default_rng``.
    x0 : array_like, shape (n,) or (k, n), optional
        Initial guesses inside the bounds; they replace the first k <= p random individuals.

    Notes
    -----
    ``ask()`` returns the batch to evaluate (the initial population first, then one offspring
    per parent); calling it again before ``tell`` returns the same batch. ``tell(x, costs)``
    must receive exactly that batch. :meth:`state_dict` may be called at any time; a solver
    rebuilt by :meth:`from_state` continues exactly as the original would have.
    """

    def __init__(
        self,
        space: SearchSpace,
        *,
        population: int = 20,
        iterations: int = 50,
        alpha: float = 0.3,
        beta: float = 0.5,
        acceptance: float = 0.35,
        competitions: int | None = None,
        bounds_handling: Literal['reflect', 'clip'] = 'reflect',
        target: float | None = None,
        rng: np.random.Generator | int | None = None,
        x0: ArrayLike | None = None,
    ) -> None:
        self._init_asktell(space)
        self._p = check_int('population', population, 2)
        self._iterations = check_int('iterations', iterations, 0)
        self._alpha = check_float('alpha', alpha, 0.0, math.inf, lo_open=True)
        if math.isinf(self._alpha):
            msg = f'alpha must be finite, got {alpha!r}'
            raise TunerError(msg)
        self._beta = check_float('beta', beta, 0.0, 1.0)
        self._acceptance = check_float('acceptance', acceptance, 0.0, 1.0, lo_open=True)
        if competitions is None:
            competitions = min(10, 2 * self._p - 1)
        self._c = check_int('competitions', competitions, 1)
        if self._c > 2 * self._p - 1:
            msg = (f'competitions must be <= 2 * population - 1 = {2 * self._p - 1}, '
                   f'got {competitions!r}')
            raise TunerError(msg)
        if bounds_handling not in ('reflect', 'clip'):
            msg = f"bounds_handling must be 'reflect' or 'clip', got {bounds_handling!r}"
            raise TunerError(msg)
        self._bounds_handling = bounds_handling
        self._target = None if target is None else check_float(
            'target', target, -math.inf, math.inf)
        self._rng = to_rng(rng)

        n = space.n
        self._min_width = _MIN_WIDTH_FRACTION * (self._hi - self._lo)
        self._n_accept = math.ceil(self._acceptance * self._p - 1e-9)

        # Step A: initial population, uniform in the (internal) box.
        pop = self._lo + (self._hi - self._lo) * self._rng.random((self._p, n))
        if x0 is not None:
            guess = self._check_x0(x0, self._p, f'population={self._p}')
            pop[: guess.shape[0]] = space.to_internal(guess)
        self._pop: NDArray[np.float64] = pop
        self._cost: NDArray[np.float64] = np.full(self._p, math.inf)
        self._initialized = False
        self._nit = 0
        # Step C: belief space from the problem domain.
        self._belief = BeliefSpace(self._lo, self._hi)

    # ---------------------------------------------------------------------- properties
    @property
    def nit(self) -> int:
        """Generations completed (0 after the initial population)."""
        return self._nit

    @property
    def belief(self) -> dict[str, NDArray[np.float64] | float]:
        """Copy of the belief space in internal coordinates.

        Keys: ``situational_x``, ``situational_cost``, ``lower``, ``upper``, ``lower_cost``,
        ``upper_cost`` (the normative l, u, L, U).
        """
        return self._belief.snapshot()

    def _end_message(self) -> str | None:
        if self._stop_message is not None:
            return self._stop_message
        if not self._initialized:
            return None
        if self._target is not None and self._belief.s_f <= self._target:
            return f'target cost {self._target!r} reached'
        if self._nit >= self._iterations:
            return f'maximum number of iterations ({self._iterations}) reached'
        return None

    # --------------------------------------------------------- AskTell hooks (asktell.py)
    def _new_batch(self) -> NDArray[np.float64]:
        """The initial population first (steps A-B), then one offspring per parent."""
        return self._pop.copy() if not self._initialized else self._variation()

    def _take(self, z: NDArray[np.float64], clean: NDArray[np.float64]) -> None:
        """Steps E-I: selection (after the initial population) and the belief update."""
        self._nfev += z.shape[0]
        if not self._initialized:
            self._pop, self._cost = z, clean
            self._initialized = True
        else:
            self._select(np.concatenate([self._pop, z]), np.concatenate([self._cost, clean]))
            self._nit += 1
        self._update_belief()
        self._history.append(self._belief.s_f)

    def _best(self) -> tuple[NDArray[np.float64], float] | None:
        return (self._belief.s_x, self._belief.s_f) if self._initialized else None

    # -------------------------------------------------------------------- the operators
    def _variation(self) -> NDArray[np.float64]:
        """Step D: one offspring per parent, influenced by the belief space."""
        child = self._belief.influence(self._pop, self._rng, self._alpha, self._beta,
                                       self._min_width)
        if self._bounds_handling == 'reflect':
            child = np.where(child < self._lo, 2.0 * self._lo - child, child)
            child = np.where(child > self._hi, 2.0 * self._hi - child, child)
        return np.clip(child, self._lo, self._hi)

    def _select(self, pool: NDArray[np.float64], cost: NDArray[np.float64]) -> None:
        """Steps F-G: c random competitions per individual; the p with most wins survive."""
        m = pool.shape[0]
        opp = self._rng.integers(0, m - 1, size=(m, self._c))
        opp += opp >= np.arange(m)[:, None]  # skip oneself
        wins = np.count_nonzero(cost[:, None] <= cost[opp], axis=1)
        order = np.lexsort((np.arange(m), cost, -wins))[: self._p]
        self._pop, self._cost = pool[order], cost[order]

    def _update_belief(self) -> None:
        """Step H: situational and normative knowledge from the accepted individuals."""
        self._belief.update(self._pop, self._cost, self._n_accept)

    # ---------------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict[str, Any]:
        """JSON-serializable snapshot of the whole solver, including the generator state.

        Costs that are ``+inf`` (unset belief costs) are stored as ``None``.
        """
        return {
            'version': STATE_VERSION,
            'method': 'ca',
            'space': self._space.to_list(),
            'config': {
                'population': self._p, 'iterations': self._iterations,
                'alpha': self._alpha, 'beta': self._beta, 'acceptance': self._acceptance,
                'competitions': self._c, 'bounds_handling': self._bounds_handling,
                'target': self._target,
            },
            'rng': rng_state(self._rng),
            'population': self._pop.tolist(),
            'costs': [enc(c) for c in self._cost],
            'pending': None if self._pending is None else self._pending.tolist(),
            'initialized': self._initialized,
            'nit': self._nit,
            'nfev': self._nfev,
            'n_nonfinite': self._n_nonfinite,
            'history': [enc(h) for h in self._history],
            'stop_message': self._stop_message,
            'belief': self._belief.state(),
        }

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> CulturalAlgorithm:
        """Rebuild a solver from :meth:`state_dict` output (e.g. after a JSON round trip).

        Raises
        ------
        TunerError
            Unknown version or malformed checkpoint.
        """
        if not isinstance(state, Mapping) or state.get('version') != STATE_VERSION:
            version = state.get('version') if isinstance(state, Mapping) else None
            msg = f'unsupported checkpoint version {version!r}, expected {STATE_VERSION!r}'
            raise TunerError(msg)
        if state.get('method', 'ca') != 'ca':  # older CA checkpoints have no method
            msg = f'checkpoint of method {state.get("method")!r}, not \'ca\''
            raise TunerError(msg)
        try:
            space = SearchSpace.from_list(state['space'])
            cfg = dict(state['config'])
            solver = cls(space, rng=0, **cfg)
            n, p = space.n, solver._p
            solver._rng = rng_from_state(state['rng'])
            solver._pop = np.array(state['population'], dtype=float).reshape(p, n)
            solver._cost = np.array([dec(c) for c in state['costs']], dtype=float)
            pending = state['pending']
            solver._pending = None if pending is None else np.array(
                pending, dtype=float).reshape(-1, n)
            solver._initialized = bool(state['initialized'])
            solver._nit = int(state['nit'])
            solver._nfev = int(state['nfev'])
            solver._n_nonfinite = int(state['n_nonfinite'])
            solver._history = [dec(h) for h in state['history']]
            solver._stop_message = state['stop_message']
            solver._belief.load_state(state['belief'])
        except (KeyError, TypeError, ValueError) as err:
            if isinstance(err, TunerError):
                raise
            msg = f'malformed checkpoint: {err!r}'
            raise TunerError(msg) from err
        for name, arr in (('costs', solver._cost), ('lower', solver._belief.l),
                          ('upper', solver._belief.u)):
            expected = p if name == 'costs' else n
            if arr.shape != (expected,):
                msg = f'malformed checkpoint: {name} has shape {arr.shape!r}'
                raise TunerError(msg)
        return solver


# ------------------------------------------------------------------------------ drivers
def optimize(
    fun_batch: FunBatch,
    space: SearchSpace,
    *,
    callback: Callable[[TuneResult], bool | None] | None = None,
    checkpoint: Callable[[dict[str, Any]], None] | None = None,
    state: Mapping[str, Any] | None = None,
    **kw: Any,
) -> TuneResult:
    """Minimize ``fun_batch`` over ``space`` with the cultural algorithm.

    Parameters
    ----------
    fun_batch : callable
        ``fun_batch(x) -> costs`` with ``x`` of shape (k, n) in external units and costs of
        shape (k,); the whole batch (initial population, then the p offspring of a generation)
        is passed at once.
    space : SearchSpace
        Decision variables and bounds.
    callback : callable, optional
        Called with the intermediate :class:`TuneResult` after the initial population and after
        every generation; returning ``True`` stops the run (message ``'stopped by callback'``).
    checkpoint : callable, optional
        Called with :meth:`CulturalAlgorithm.state_dict` after every ``tell`` (e.g. to write
        JSON); a run restarted with ``state=`` gives exactly the uninterrupted result.
    state : mapping, optional
        Resume from a checkpoint instead of starting anew; then ``kw`` must be empty and
        ``space`` must equal the checkpoint's.
    **kw
        Keyword arguments of :class:`CulturalAlgorithm` (population, iterations, alpha, beta,
        acceptance, competitions, bounds_handling, target, rng, x0).

    Returns
    -------
    TuneResult
    """
    if state is not None:
        if kw:
            msg = f'optimize(state=...) takes no solver keywords, got {sorted(kw)!r}'
            raise TunerError(msg)
        solver = CulturalAlgorithm.from_state(state)
    else:
        solver = CulturalAlgorithm(space, **kw)
    return run_solver(solver, space, fun_batch, callback, checkpoint)
