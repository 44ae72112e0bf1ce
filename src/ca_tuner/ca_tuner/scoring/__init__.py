"""The scoring layer: step and tracking metrics, setpoint profiles, the closed-loop simulator
(controller + plant core, batched and scalar) and the cost functions built on them. No ROS.

The public names are re-exported here and imported on first use (PEP 562,
:mod:`pneu_util.lazy`), so that importing
one module of the layer does not import the others.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pneu_util.lazy import lazy_exports

if TYPE_CHECKING:
    from ca_tuner.scoring.metrics import step_metrics, tracking_metrics
    from ca_tuner.scoring.profile import Profile
    from ca_tuner.scoring.closed_loop import (ClosedLoopResult, pair_members,
                                              simulate_closed_loop, simulate_scalar)
    from ca_tuner.scoring.cost import (DEFAULT_FAILURE_COST, MODES, BatchCost, CostEvaluation,
                                       CostWeights, aggregate, make_cost, resolve_variable,
                                       trajectory_cost)

_EXPORTS = {
    'BatchCost': 'ca_tuner.scoring.cost',
    'ClosedLoopResult': 'ca_tuner.scoring.closed_loop',
    'CostEvaluation': 'ca_tuner.scoring.cost',
    'CostWeights': 'ca_tuner.scoring.cost',
    'DEFAULT_FAILURE_COST': 'ca_tuner.scoring.cost',
    'MODES': 'ca_tuner.scoring.cost',
    'Profile': 'ca_tuner.scoring.profile',
    'aggregate': 'ca_tuner.scoring.cost',
    'make_cost': 'ca_tuner.scoring.cost',
    'pair_members': 'ca_tuner.scoring.closed_loop',
    'resolve_variable': 'ca_tuner.scoring.cost',
    'simulate_closed_loop': 'ca_tuner.scoring.closed_loop',
    'simulate_scalar': 'ca_tuner.scoring.closed_loop',
    'step_metrics': 'ca_tuner.scoring.metrics',
    'tracking_metrics': 'ca_tuner.scoring.metrics',
    'trajectory_cost': 'ca_tuner.scoring.cost',
}

__all__ = ['BatchCost', 'ClosedLoopResult', 'CostEvaluation', 'CostWeights',
           'DEFAULT_FAILURE_COST', 'MODES', 'Profile', 'aggregate', 'make_cost', 'pair_members',
           'resolve_variable', 'simulate_closed_loop', 'simulate_scalar', 'step_metrics',
           'tracking_metrics', 'trajectory_cost']

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
