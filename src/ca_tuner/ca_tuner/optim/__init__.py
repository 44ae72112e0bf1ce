"""The optimizer layer: search space, the cultural algorithm (solver, belief space, checkpoint
encoding) and the DE / random-search baselines. No ROS, no plant.

The public names are re-exported here and imported on first use (PEP 562,
:mod:`pneu_util.lazy`), so that importing
one module of the layer does not import the others.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pneu_util.lazy import lazy_exports

if TYPE_CHECKING:
    from ca_tuner.optim.space import (DEFAULT_IT2FLC_BOUNDS, SearchSpace, Variable,
                                      default_it2flc_space)
    from ca_tuner.optim.ca import PENALTY_COST, STATE_VERSION, CulturalAlgorithm, optimize
    from ca_tuner.optim.baselines import de_search, random_search

_EXPORTS = {
    'CulturalAlgorithm': 'ca_tuner.optim.ca',
    'DEFAULT_IT2FLC_BOUNDS': 'ca_tuner.optim.space',
    'PENALTY_COST': 'ca_tuner.optim.ca',
    'STATE_VERSION': 'ca_tuner.optim.ca',
    'SearchSpace': 'ca_tuner.optim.space',
    'Variable': 'ca_tuner.optim.space',
    'de_search': 'ca_tuner.optim.baselines',
    'default_it2flc_space': 'ca_tuner.optim.space',
    'optimize': 'ca_tuner.optim.ca',
    'random_search': 'ca_tuner.optim.baselines',
}

__all__ = ['CulturalAlgorithm', 'DEFAULT_IT2FLC_BOUNDS', 'PENALTY_COST', 'STATE_VERSION',
           'SearchSpace', 'Variable', 'de_search', 'default_it2flc_space', 'optimize',
           'random_search']

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
