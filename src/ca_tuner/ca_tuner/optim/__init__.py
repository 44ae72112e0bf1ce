"""The optimizer layer: search space, the cultural algorithm (solver, belief space, checkpoint
encoding), the DE / random-search baselines, CMA-ES and Bayesian optimization, all behind one
ask/tell interface (:mod:`ca_tuner.optim.methods`). No ROS, no plant.

The public names are re-exported here and imported on first use (PEP 562,
:mod:`pneu_util.lazy`), so that importing
one module of the layer does not import the others.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pneu_util.lazy import lazy_exports

if TYPE_CHECKING:
    from ca_tuner.optim.baselines import (
        DifferentialEvolution,
        RandomSearch,
        de_search,
        random_search,
    )
    from ca_tuner.optim.bo import BayesianOptimization
    from ca_tuner.optim.ca import PENALTY_COST, STATE_VERSION, CulturalAlgorithm, optimize
    from ca_tuner.optim.cma import CMAES
    from ca_tuner.optim.methods import METHODS, make_solver, solver_from_state
    from ca_tuner.optim.reevaluation import IncumbentReevaluation
    from ca_tuner.optim.space import (
        DEFAULT_IT2FLC_BOUNDS,
        SearchSpace,
        Variable,
        default_it2flc_space,
    )
    from ca_tuner.optim.trust import TrustRegion, TrustRegionSolver, warm_start_solver

_EXPORTS = {
    'BayesianOptimization': 'ca_tuner.optim.bo',
    'CMAES': 'ca_tuner.optim.cma',
    'CulturalAlgorithm': 'ca_tuner.optim.ca',
    'DifferentialEvolution': 'ca_tuner.optim.baselines',
    'IncumbentReevaluation': 'ca_tuner.optim.reevaluation',
    'METHODS': 'ca_tuner.optim.methods',
    'RandomSearch': 'ca_tuner.optim.baselines',
    'make_solver': 'ca_tuner.optim.methods',
    'solver_from_state': 'ca_tuner.optim.methods',
    'DEFAULT_IT2FLC_BOUNDS': 'ca_tuner.optim.space',
    'PENALTY_COST': 'ca_tuner.optim.ca',
    'STATE_VERSION': 'ca_tuner.optim.ca',
    'SearchSpace': 'ca_tuner.optim.space',
    'Variable': 'ca_tuner.optim.space',
    'de_search': 'ca_tuner.optim.baselines',
    'default_it2flc_space': 'ca_tuner.optim.space',
    'optimize': 'ca_tuner.optim.ca',
    'random_search': 'ca_tuner.optim.baselines',
    'TrustRegion': 'ca_tuner.optim.trust',
    'TrustRegionSolver': 'ca_tuner.optim.trust',
    'warm_start_solver': 'ca_tuner.optim.trust',
}

__all__ = ['CMAES', 'METHODS', 'BayesianOptimization', 'CulturalAlgorithm',
           'DEFAULT_IT2FLC_BOUNDS', 'DifferentialEvolution', 'IncumbentReevaluation',
           'PENALTY_COST', 'RandomSearch', 'STATE_VERSION', 'SearchSpace', 'TrustRegion',
           'TrustRegionSolver', 'Variable', 'de_search', 'default_it2flc_space', 'make_solver',
           'optimize', 'random_search', 'solver_from_state', 'warm_start_solver']

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
