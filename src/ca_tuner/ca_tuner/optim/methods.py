"""The optimization methods by name, behind one ask/tell interface and one driver loop.

=========  ==========================================================================
``ca``     :class:`~ca_tuner.optim.ca.CulturalAlgorithm` (the default)
``de``     :class:`~ca_tuner.optim.baselines.DifferentialEvolution` (scipy)
``random`` :class:`~ca_tuner.optim.baselines.RandomSearch`
``cmaes``  :class:`~ca_tuner.optim.cma.CMAES` (the ``cmaes`` package)
``bo``     :class:`~ca_tuner.optim.bo.BayesianOptimization` (optuna's TPE)
=========  ==========================================================================

Every method takes ``space``, ``population`` (candidates per batch), ``iterations`` (batches
after the first; budget ``population * (iterations + 1)``), ``target``, ``rng`` and ``x0``;
the CA also takes ``alpha``, ``beta``, ``acceptance``, ``competitions``, ``bounds_handling``,
CMA-ES ``sigma0``, BO ``n_startup``. Every solver's ``state_dict()`` names its ``method``
(a checkpoint without it is a CA one), and :func:`solver_from_state` rebuilds the right one.
A warm start (:func:`optimize` with ``incumbent``) wraps the method's solver in a trust region
(:mod:`ca_tuner.optim.trust`); its checkpoint has a ``trust_region`` key.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from numpy.typing import ArrayLike

from ca_tuner.errors import TunerError
from ca_tuner.optim.common import FunBatch, Solver, run_solver
from ca_tuner.optim.space import SearchSpace
from ca_tuner.records import TuneResult

__all__ = ['CA_ONLY', 'METHODS', 'check_method', 'make_solver', 'optimize', 'solver_class',
           'solver_from_state']

#: the method names, the default first
METHODS = ('ca', 'de', 'random', 'cmaes', 'bo')

#: keywords only the CA takes
CA_ONLY = ('alpha', 'beta', 'acceptance', 'competitions', 'bounds_handling')


def check_method(method: Any) -> str:
    """``method`` if it is one of :data:`METHODS`, else :class:`TunerError` naming it."""
    if not isinstance(method, str) or method not in METHODS:
        msg = f'method {method!r} is not one of {list(METHODS)!r}'
        raise TunerError(msg)
    return method


def solver_class(method: str) -> Any:
    """The solver class of ``method`` (imported on first use)."""
    method = check_method(method)
    if method == 'ca':
        from ca_tuner.optim.ca import CulturalAlgorithm
        return CulturalAlgorithm
    if method in ('de', 'random'):
        from ca_tuner.optim.baselines import DifferentialEvolution, RandomSearch
        return DifferentialEvolution if method == 'de' else RandomSearch
    if method == 'cmaes':
        from ca_tuner.optim.cma import CMAES
        return CMAES
    from ca_tuner.optim.bo import BayesianOptimization
    return BayesianOptimization


def make_solver(method: str, space: SearchSpace, **kw: Any) -> Solver:
    """A new solver of ``method`` over ``space`` with the keywords ``kw`` (module docstring).

    Raises
    ------
    TunerError
        Unknown method, or a keyword the method does not take (named).
    """
    cls = solver_class(method)
    if method != 'ca':
        extra = sorted(k for k in kw if k in CA_ONLY)
        if extra:
            msg = f'method {method!r} does not take the CA keyword(s) {extra!r}'
            raise TunerError(msg)
    try:
        solver: Solver = cls(space, **kw)
    except TypeError as err:
        msg = f'method {method!r}: {err}'
        raise TunerError(msg) from err
    return solver


def solver_from_state(state: Mapping[str, Any]) -> Solver:
    """The solver a ``state_dict()`` describes (``method``, default ``'ca'``), resumed."""
    if not isinstance(state, Mapping):
        msg = f'a checkpoint must be a mapping, got {type(state).__name__}'
        raise TunerError(msg)
    if 'trust_region' in state:  # a warm-started run (ca_tuner.optim.trust)
        from ca_tuner.optim.trust import TrustRegionSolver
        return TrustRegionSolver.from_state(state)
    solver: Solver = solver_class(state.get('method', 'ca')).from_state(state)
    return solver


def optimize(
    fun_batch: FunBatch,
    space: SearchSpace,
    *,
    method: str | None = None,
    callback: Callable[[TuneResult], bool | None] | None = None,
    checkpoint: Callable[[dict[str, Any]], None] | None = None,
    state: Mapping[str, Any] | None = None,
    incumbent: ArrayLike | None = None,
    trust_radius: float | None = None,
    trust_widen: float | None = None,
    reevaluate: int = 0,
    **kw: Any,
) -> TuneResult:
    """Minimize ``fun_batch`` over ``space`` with ``method`` (default ``'ca'``).

    The loop of :func:`ca_tuner.optim.ca.optimize` for every method: ask, evaluate, tell,
    ``checkpoint(state_dict)`` after every tell, ``callback(result)`` after every batch
    (True stops the run, message ``'stopped by callback'``).

    Parameters
    ----------
    fun_batch : callable
        ``fun_batch(x) -> costs``, x (k, n) in external units, costs (k,).
    space : SearchSpace
        Decision variables and bounds.
    method : str, optional
        One of :data:`METHODS`; with ``state`` it must be the checkpoint's method (default:
        the checkpoint's; without ``state``: ``'ca'``).
    callback, checkpoint : callable, optional
        As above.
    state : mapping, optional
        Resume from a checkpoint; then ``kw`` must be empty and ``space`` the checkpoint's.
    incumbent : array_like, shape (n,), optional
        Warm start (:func:`ca_tuner.optim.trust.warm_start_solver`): the method is seeded with
        it, it is the first candidate evaluated, and every candidate stays in its trust
        region; None (default): a cold start.
    trust_radius, trust_widen : float, optional
        The region's relative radius and widening factor (default
        :data:`~ca_tuner.optim.trust.DEFAULT_RADIUS`, 0.3, and
        :data:`~ca_tuner.optim.trust.DEFAULT_WIDEN`, 1.5); only with ``incumbent``.
    reevaluate : int
        For a noisy cost: re-evaluations of the incumbent appended to every batch after the
        first (:class:`~ca_tuner.optim.reevaluation.IncumbentReevaluation`, ``min_evals`` 2);
        the result is then the incumbent of lowest mean cost, ``nfev`` counts the
        re-evaluations, and the archive is part of the checkpoint (a resumed run takes its
        setting from there, ignoring this one). 0 (the default): off, the method's lowest
        single cost.
    **kw
        Keywords of the method's solver (see :func:`make_solver`).
    """
    if incumbent is None and (trust_radius is not None or trust_widen is not None):
        msg = 'trust_radius and trust_widen need an incumbent (a warm start)'
        raise TunerError(msg)
    if state is not None:
        if kw or incumbent is not None:
            extra = sorted(kw) + (['incumbent'] if incumbent is not None else [])
            msg = f'optimize(state=...) takes no solver keywords, got {extra!r}'
            raise TunerError(msg)
        stored = state.get('method', 'ca') if isinstance(state, Mapping) else None
        if method is not None and check_method(method) != stored:
            msg = (f'the checkpoint was written by method {stored!r}, not {method!r}: resume '
                   f'it with method {stored!r} or start anew')
            raise TunerError(msg)
        solver = solver_from_state({k: v for k, v in state.items() if k != 'reevaluation'})
    elif incumbent is not None:
        from ca_tuner.optim.trust import DEFAULT_RADIUS, DEFAULT_WIDEN, warm_start_solver

        solver = warm_start_solver(
            'ca' if method is None else method, space, incumbent,
            radius=DEFAULT_RADIUS if trust_radius is None else trust_radius,
            widen=DEFAULT_WIDEN if trust_widen is None else trust_widen, **kw)
    else:
        solver = make_solver('ca' if method is None else method, space, **kw)
    from ca_tuner.optim.reevaluation import IncumbentReevaluation

    # a resumed run re-evaluates as its checkpoint says, whatever ``reevaluate``
    stored = state.get('reevaluation') if state is not None else None
    if stored is None and (state is not None or not reevaluate):
        return run_solver(solver, space, fun_batch, callback, checkpoint)
    wrapper = IncumbentReevaluation(fun_batch, repeats=reevaluate)
    if stored is not None:
        wrapper.load_state(stored)

    def with_archive(solver_state: dict[str, Any]) -> None:
        if checkpoint is not None:
            checkpoint({**solver_state, 'reevaluation': wrapper.state_dict()})

    return wrapper.result(run_solver(solver, space, wrapper, callback, with_archive))
