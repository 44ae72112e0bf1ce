"""Cultural algorithm (paper 2.2.2, steps A-I; Table 3 defaults) with an ask/tell interface.

A cultural algorithm evolves a *population space* of candidate solutions and keeps a *belief
space* of knowledge extracted from the best of them (Reynolds 1994; Chung and Reynolds 1996).
This module implements the paper's steps A-I as follows; the README repeats the same rules.

Coordinates
    The search runs in the internal coordinates of the :class:`~ca_tuner.space.SearchSpace`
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
>>> from ca_tuner.space import SearchSpace, Variable
>>> space = SearchSpace([Variable('a', -5.0, 5.0), Variable('b', -5.0, 5.0)])
>>> res = optimize(lambda x: np.sum(x**2, axis=1), space, rng=1)
>>> res.nfev, res.fun < 1e-6
(1020, True)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError
from ca_tuner.space import SearchSpace

__all__ = [
    'PENALTY_COST',
    'STATE_VERSION',
    'CulturalAlgorithm',
    'TuneResult',
    'de_search',
    'optimize',
    'random_search',
]

#: Cost that replaces a non-finite cost (NaN, +-inf) returned by the cost function.
PENALTY_COST = 1e300

#: Version tag of :meth:`CulturalAlgorithm.state_dict` checkpoints.
STATE_VERSION = 1

#: Floor of the normative interval width, as a fraction of the box width (internal units).
_MIN_WIDTH_FRACTION = 1e-12

FunBatch = Callable[[NDArray[np.float64]], ArrayLike]


@dataclass(frozen=True, eq=False)
class TuneResult:
    """Outcome of a tuning run (like scipy's ``OptimizeResult``).

    Attributes
    ----------
    x : ndarray, shape (n,)
        Best candidate found, external units (read-only).
    fun : float
        Its cost; ``inf`` if every evaluation was non-finite.
    nit : int
        Generations (iterations) completed after the initial population.
    nfev : int
        Cost evaluations used (rows evaluated).
    success : bool
        The run ended normally with a finite best cost.
    message : str
        Why the run ended (or ``'running'`` for an intermediate result).
    history : tuple of float
        Best cost so far after the initial population (index 0) and after each generation.
    x_dict : dict
        ``x`` by variable name.
    """

    x: NDArray[np.float64]
    fun: float
    nit: int
    nfev: int
    success: bool
    message: str
    history: tuple[float, ...] = field(default_factory=tuple)
    x_dict: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serializable dict (``inf`` costs as ``None``)."""
        return {
            'x': [float(v) for v in self.x], 'fun': _enc(self.fun), 'nit': self.nit,
            'nfev': self.nfev, 'success': self.success, 'message': self.message,
            'history': [_enc(v) for v in self.history], 'x_dict': dict(self.x_dict),
        }


def _make_result(space: SearchSpace, x: NDArray[np.float64], fun: float, nit: int, nfev: int,
                 message: str, history: list[float] | tuple[float, ...]) -> TuneResult:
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


# ------------------------------------------------------------------------------ helpers
def _enc(value: float) -> float | None:
    """Float for JSON: non-finite as None (only ever +inf here)."""
    value = float(value)
    return value if math.isfinite(value) else None


def _dec(value: float | None) -> float:
    return math.inf if value is None else float(value)


def _to_rng(rng: np.random.Generator | int | None) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or (isinstance(rng, (int, np.integer)) and not isinstance(rng, bool)):
        return np.random.default_rng(rng)
    msg = f'rng must be a numpy Generator, an int seed or None, got {rng!r}'
    raise TunerError(msg)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return {'__ndarray__': obj.tolist(), 'dtype': str(obj.dtype)}
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def _unjsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        if '__ndarray__' in obj:
            return np.asarray(obj['__ndarray__'], dtype=obj['dtype'])
        return {k: _unjsonable(v) for k, v in obj.items()}
    return obj


def _rng_state(rng: np.random.Generator) -> dict[str, Any]:
    return _jsonable(rng.bit_generator.state)  # type: ignore[no-any-return]


def _rng_from_state(state: Mapping[str, Any]) -> np.random.Generator:
    state = _unjsonable(dict(state))
    name = state.get('bit_generator')
    bitgen_cls = getattr(np.random, str(name), None)
    if bitgen_cls is None or not isinstance(bitgen_cls, type) or not issubclass(
            bitgen_cls, np.random.BitGenerator):
        msg = f'unknown bit generator {name!r} in checkpoint'
        raise TunerError(msg)
    bitgen = bitgen_cls()
    bitgen.state = state
    return np.random.Generator(bitgen)


def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        msg = f'{name} must be an integer >= {minimum}, got {value!r}'
        raise TunerError(msg)
    return int(value)


def _check_float(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False) -> float:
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


def _clean_costs(costs: ArrayLike, k: int) -> tuple[NDArray[np.float64], int]:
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


def _evaluate(fun_batch: FunBatch, x: NDArray[np.float64]) -> NDArray[np.float64]:
    costs = fun_batch(x.copy())
    arr = np.asarray(costs, dtype=float)
    if arr.shape != (x.shape[0],):
        msg = (f'fun_batch must return {x.shape[0]} costs of shape ({x.shape[0]},) for a '
               f'batch of shape {x.shape!r}, got shape {arr.shape!r}')
        raise TunerError(msg)
    return arr


# ------------------------------------------------------------------------------ solver
class CulturalAlgorithm:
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
        if not isinstance(space, SearchSpace):
            msg = f'space must be a SearchSpace, got {space!r}'
            raise TunerError(msg)
        self._space = space
        self._p = _check_int('population', population, 2)
        self._iterations = _check_int('iterations', iterations, 0)
        self._alpha = _check_float('alpha', alpha, 0.0, math.inf, lo_open=True)
        if math.isinf(self._alpha):
            msg = f'alpha must be finite, got {alpha!r}'
            raise TunerError(msg)
        self._beta = _check_float('beta', beta, 0.0, 1.0)
        self._acceptance = _check_float('acceptance', acceptance, 0.0, 1.0, lo_open=True)
        if competitions is None:
            competitions = min(10, 2 * self._p - 1)
        self._c = _check_int('competitions', competitions, 1)
        if self._c > 2 * self._p - 1:
            msg = (f'competitions must be <= 2 * population - 1 = {2 * self._p - 1}, '
                   f'got {competitions!r}')
            raise TunerError(msg)
        if bounds_handling not in ('reflect', 'clip'):
            msg = f"bounds_handling must be 'reflect' or 'clip', got {bounds_handling!r}"
            raise TunerError(msg)
        self._bounds_handling = bounds_handling
        self._target = None if target is None else _check_float(
            'target', target, -math.inf, math.inf)
        self._rng = _to_rng(rng)

        n = space.n
        ib = space.internal_bounds
        self._lo = ib[:, 0].copy()
        self._hi = ib[:, 1].copy()
        self._min_width = _MIN_WIDTH_FRACTION * (self._hi - self._lo)
        self._n_accept = math.ceil(self._acceptance * self._p - 1e-9)

        # Step A: initial population, uniform in the (internal) box.
        pop = self._lo + (self._hi - self._lo) * self._rng.random((self._p, n))
        if x0 is not None:
            guess = np.atleast_2d(space.check(x0))
            if guess.shape[0] > self._p:
                msg = f'x0 has {guess.shape[0]} rows, more than population={self._p}'
                raise TunerError(msg)
            if not space.contains(guess):
                msg = f'x0 must lie inside the bounds {space.bounds.tolist()!r}, got {x0!r}'
                raise TunerError(msg)
            pop[: guess.shape[0]] = space.to_internal(guess)
        self._pop: NDArray[np.float64] = pop
        self._cost: NDArray[np.float64] = np.full(self._p, math.inf)
        self._pending: NDArray[np.float64] | None = None
        self._initialized = False
        self._nit = 0
        self._nfev = 0
        self._n_nonfinite = 0
        self._history: list[float] = []
        self._stop_message: str | None = None
        # Step C: belief space from the problem domain.
        self._s_x = np.full(n, math.nan)
        self._s_f = math.inf
        self._l = self._lo.copy()
        self._u = self._hi.copy()
        self._L = np.full(n, math.inf)
        self._U = np.full(n, math.inf)

    # ---------------------------------------------------------------------- properties
    @property
    def space(self) -> SearchSpace:
        """The search space."""
        return self._space

    @property
    def nit(self) -> int:
        """Generations completed (0 after the initial population)."""
        return self._nit

    @property
    def nfev(self) -> int:
        """Evaluations told so far."""
        return self._nfev

    @property
    def done(self) -> bool:
        """Whether the run has ended (budget, target or :meth:`stop`)."""
        return self._end_message() is not None

    @property
    def belief(self) -> dict[str, NDArray[np.float64] | float]:
        """Copy of the belief space in internal coordinates.

        Keys: ``situational_x``, ``situational_cost``, ``lower``, ``upper``, ``lower_cost``,
        ``upper_cost`` (the normative l, u, L, U).
        """
        return {'situational_x': self._s_x.copy(), 'situational_cost': self._s_f,
                'lower': self._l.copy(), 'upper': self._u.copy(),
                'lower_cost': self._L.copy(), 'upper_cost': self._U.copy()}

    def _end_message(self) -> str | None:
        if self._stop_message is not None:
            return self._stop_message
        if not self._initialized:
            return None
        if self._target is not None and self._s_f <= self._target:
            return f'target cost {self._target!r} reached'
        if self._nit >= self._iterations:
            return f'maximum number of iterations ({self._iterations}) reached'
        return None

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
            self._pending = self._pop.copy() if not self._initialized else self._variation()
        return self._space.from_internal(self._pending)

    def tell(self, x: ArrayLike, costs: ArrayLike) -> None:
        """Take the costs of the batch returned by the last :meth:`ask`.

        Parameters
        ----------
        x : array_like, shape (k, n)
            Exactly the batch returned by :meth:`ask`.
        costs : array_like, shape (k,)
            Costs (lower is better); non-finite values count as :data:`PENALTY_COST`.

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
        clean, n_bad = _clean_costs(costs, arr.shape[0])
        self._n_nonfinite += n_bad
        self._nfev += arr.shape[0]
        cand = self._pending
        self._pending = None
        if not self._initialized:
            self._pop, self._cost = cand, clean
            self._initialized = True
        else:
            self._select(np.concatenate([self._pop, cand]), np.concatenate([self._cost, clean]))
            self._nit += 1
        self._update_belief()
        self._history.append(self._s_f)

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
        if not self._initialized:
            msg = 'result() before the initial population was evaluated'
            raise TunerError(msg)
        message = self._end_message() or 'running'
        if self._n_nonfinite and message != 'running':
            message += f'; {self._n_nonfinite} non-finite cost(s) replaced by PENALTY_COST'
        return _make_result(self._space, self._space.from_internal(self._s_x), self._s_f,
                            self._nit, self._nfev, message, self._history)

    # -------------------------------------------------------------------- the operators
    def _variation(self) -> NDArray[np.float64]:
        """Step D: one offspring per parent, influenced by the belief space."""
        p, n = self._pop.shape
        size = np.maximum(self._u - self._l, self._min_width)
        z = self._alpha * size * self._rng.standard_normal((p, n))
        situational = self._rng.random((p, n)) < self._beta
        x = self._pop
        direction = np.where(
            situational,
            np.sign(self._s_x - x),
            np.where(x < self._l, 1.0, np.where(x > self._u, -1.0, 0.0)),
        )
        child = x + np.where(direction == 0.0, z, direction * np.abs(z))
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
        order = np.argsort(self._cost, kind='stable')[: self._n_accept]
        best = order[0]
        if self._cost[best] < self._s_f or not np.all(np.isfinite(self._s_x)):
            self._s_x = self._pop[best].copy()
            self._s_f = float(self._cost[best])
        for i in order:
            x, f = self._pop[i], self._cost[i]
            low = (x <= self._l) | (f < self._L)
            self._l = np.where(low, x, self._l)
            self._L = np.where(low, f, self._L)
            up = (x >= self._u) | (f < self._U)
            self._u = np.where(up, x, self._u)
            self._U = np.where(up, f, self._U)

    # ---------------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict[str, Any]:
        """JSON-serializable snapshot of the whole solver, including the generator state.

        Costs that are ``+inf`` (unset belief costs) are stored as ``None``.
        """
        return {
            'version': STATE_VERSION,
            'space': self._space.to_list(),
            'config': {
                'population': self._p, 'iterations': self._iterations,
                'alpha': self._alpha, 'beta': self._beta, 'acceptance': self._acceptance,
                'competitions': self._c, 'bounds_handling': self._bounds_handling,
                'target': self._target,
            },
            'rng': _rng_state(self._rng),
            'population': self._pop.tolist(),
            'costs': [_enc(c) for c in self._cost],
            'pending': None if self._pending is None else self._pending.tolist(),
            'initialized': self._initialized,
            'nit': self._nit,
            'nfev': self._nfev,
            'n_nonfinite': self._n_nonfinite,
            'history': [_enc(h) for h in self._history],
            'stop_message': self._stop_message,
            'belief': {
                'situational_x': [None if math.isnan(v) else float(v) for v in self._s_x],
                'situational_cost': _enc(self._s_f),
                'lower': self._l.tolist(), 'upper': self._u.tolist(),
                'lower_cost': [_enc(v) for v in self._L],
                'upper_cost': [_enc(v) for v in self._U],
            },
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
        try:
            space = SearchSpace.from_list(state['space'])
            cfg = dict(state['config'])
            solver = cls(space, rng=0, **cfg)
            n, p = space.n, solver._p
            solver._rng = _rng_from_state(state['rng'])
            solver._pop = np.array(state['population'], dtype=float).reshape(p, n)
            solver._cost = np.array([_dec(c) for c in state['costs']], dtype=float)
            pending = state['pending']
            solver._pending = None if pending is None else np.array(
                pending, dtype=float).reshape(-1, n)
            solver._initialized = bool(state['initialized'])
            solver._nit = int(state['nit'])
            solver._nfev = int(state['nfev'])
            solver._n_nonfinite = int(state['n_nonfinite'])
            solver._history = [_dec(h) for h in state['history']]
            solver._stop_message = state['stop_message']
            belief = state['belief']
            solver._s_x = np.array([math.nan if v is None else v
                                    for v in belief['situational_x']], dtype=float)
            solver._s_f = _dec(belief['situational_cost'])
            solver._l = np.array(belief['lower'], dtype=float)
            solver._u = np.array(belief['upper'], dtype=float)
            solver._L = np.array([_dec(v) for v in belief['lower_cost']], dtype=float)
            solver._U = np.array([_dec(v) for v in belief['upper_cost']], dtype=float)
        except (KeyError, TypeError, ValueError) as err:
            if isinstance(err, TunerError):
                raise
            msg = f'malformed checkpoint: {err!r}'
            raise TunerError(msg) from err
        for name, arr in (('costs', solver._cost), ('lower', solver._l), ('upper', solver._u)):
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
        if solver.space != space:
            msg = f'checkpoint space {solver.space!r} differs from {space!r}'
            raise TunerError(msg)
    else:
        solver = CulturalAlgorithm(space, **kw)
    while not solver.done:
        x = solver.ask()
        solver.tell(x, _evaluate(fun_batch, x))
        if checkpoint is not None:
            checkpoint(solver.state_dict())
        if callback is not None and not solver.done and callback(solver.result()) is True:
            solver.stop('stopped by callback')
    return solver.result()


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
        As for :func:`optimize`.
    n_evals : int
        Number of evaluations (exactly).
    rng : numpy.random.Generator, int or None
        Randomness source.
    batch_size : int
        Rows per ``fun_batch`` call; ``history`` has one entry per batch.
    """
    n_evals = _check_int('n_evals', n_evals, 1)
    batch_size = _check_int('batch_size', batch_size, 1)
    gen = _to_rng(rng)
    lo, hi = space.internal_bounds[:, 0], space.internal_bounds[:, 1]
    best_x, best_f = np.full(space.n, math.nan), math.inf
    history: list[float] = []
    done = 0
    n_bad = 0
    while done < n_evals:
        k = min(batch_size, n_evals - done)
        x = space.from_internal(lo + (hi - lo) * gen.random((k, space.n)))
        costs, bad = _clean_costs(_evaluate(fun_batch, x), k)
        n_bad += bad
        i = int(np.argmin(costs))
        if costs[i] < best_f or done == 0:
            best_x, best_f = x[i], float(costs[i])
        done += k
        history.append(best_f)
    message = f'evaluation budget ({n_evals}) used'
    if n_bad:
        message += f'; {n_bad} non-finite cost(s) replaced by PENALTY_COST'
    return _make_result(space, best_x, best_f, len(history) - 1, done, message, history)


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
        As for :func:`optimize`.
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

    n_evals = _check_int('n_evals', n_evals, 1)
    population = _check_int('population', population, 1)
    multiplier = max(1, population // space.n)
    pop_n = multiplier * space.n
    generations = n_evals // pop_n - 1
    if generations < 1:
        msg = (f'n_evals={n_evals!r} too small for a DE population of {pop_n} '
               f'(needs >= {2 * pop_n})')
        raise TunerError(msg)
    gen = _to_rng(rng)
    counter = {'nfev': 0, 'n_bad': 0, 'best_f': math.inf, 'best_x': None}
    history: list[float] = []

    def wrapped(z: NDArray[np.float64]) -> NDArray[np.float64]:
        x = space.from_internal(np.atleast_2d(z.T))
        costs, bad = _clean_costs(_evaluate(fun_batch, x), x.shape[0])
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
    return _make_result(space, counter['best_x'], counter['best_f'], len(history) - 1,
                        counter['nfev'], message, history)
