"""The scoring layer: step and tracking metrics, setpoint profiles, the closed-loop simulator
(controller + plant core, batched and scalar), the small-signal loop margins, the decision
variables (config fields and set shapes) and the cost functions built on them, in process or
on a Dask distributed cluster. No ROS.

The public names are re-exported here and imported on first use (PEP 562,
:mod:`pneu_util.lazy`), so that importing
one module of the layer does not import the others.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pneu_util.lazy import lazy_exports

if TYPE_CHECKING:
    from ca_tuner.scoring.closed_loop import (
        ClosedLoopResult,
        pair_members,
        simulate_closed_loop,
        simulate_scalar,
    )
    from ca_tuner.scoring.cost import (
        DEFAULT_FAILURE_COST,
        MODES,
        BatchCost,
        CostEvaluation,
        CostWeights,
        aggregate,
        make_cost,
        resolve_variable,
        trajectory_cost,
    )
    from ca_tuner.scoring.distributed import DaskCluster, DaskEvaluator
    from ca_tuner.scoring.margins import (
        MarginLimits,
        linearize_controller,
        loop_margins,
        loop_tf,
        margin_plants,
        margins_at_plants,
        margins_of_tf,
    )
    from ca_tuner.scoring.metrics import step_metrics, tracking_metrics
    from ca_tuner.scoring.noise import EpisodeNoise, rig_sensor
    from ca_tuner.scoring.presets import (
        is_controller_params_file,
        preset_for,
    )
    from ca_tuner.scoring.profile import Profile
    from ca_tuner.scoring.variables import (
        SHAPE_VARIABLES,
        VARIABLE_SETS,
        VariableMap,
        expand_variables,
        resolve,
    )

_EXPORTS = {
    'BatchCost': 'ca_tuner.scoring.cost',
    'ClosedLoopResult': 'ca_tuner.scoring.closed_loop',
    'CostEvaluation': 'ca_tuner.scoring.cost',
    'CostWeights': 'ca_tuner.scoring.cost',
    'DEFAULT_FAILURE_COST': 'ca_tuner.scoring.cost',
    'DaskCluster': 'ca_tuner.scoring.distributed',
    'DaskEvaluator': 'ca_tuner.scoring.distributed',
    'EpisodeNoise': 'ca_tuner.scoring.noise',
    'MODES': 'ca_tuner.scoring.cost',
    'MarginLimits': 'ca_tuner.scoring.margins',
    'Profile': 'ca_tuner.scoring.profile',
    'aggregate': 'ca_tuner.scoring.cost',
    'is_controller_params_file': 'ca_tuner.scoring.presets',
    'linearize_controller': 'ca_tuner.scoring.margins',
    'loop_margins': 'ca_tuner.scoring.margins',
    'loop_tf': 'ca_tuner.scoring.margins',
    'make_cost': 'ca_tuner.scoring.cost',
    'margin_plants': 'ca_tuner.scoring.margins',
    'margins_at_plants': 'ca_tuner.scoring.margins',
    'margins_of_tf': 'ca_tuner.scoring.margins',
    'pair_members': 'ca_tuner.scoring.closed_loop',
    'preset_for': 'ca_tuner.scoring.presets',
    'SHAPE_VARIABLES': 'ca_tuner.scoring.variables',
    'VARIABLE_SETS': 'ca_tuner.scoring.variables',
    'VariableMap': 'ca_tuner.scoring.variables',
    'expand_variables': 'ca_tuner.scoring.variables',
    'resolve': 'ca_tuner.scoring.variables',
    'resolve_variable': 'ca_tuner.scoring.cost',
    'rig_sensor': 'ca_tuner.scoring.noise',
    'simulate_closed_loop': 'ca_tuner.scoring.closed_loop',
    'simulate_scalar': 'ca_tuner.scoring.closed_loop',
    'step_metrics': 'ca_tuner.scoring.metrics',
    'tracking_metrics': 'ca_tuner.scoring.metrics',
    'trajectory_cost': 'ca_tuner.scoring.cost',
}

__all__ = ['BatchCost', 'ClosedLoopResult', 'CostEvaluation', 'CostWeights',
           'DEFAULT_FAILURE_COST', 'DaskCluster', 'DaskEvaluator', 'EpisodeNoise', 'MODES',
           'MarginLimits', 'Profile', 'SHAPE_VARIABLES', 'VARIABLE_SETS', 'VariableMap',
           'aggregate', 'expand_variables', 'is_controller_params_file', 'linearize_controller',
           'loop_margins', 'loop_tf', 'make_cost', 'margin_plants', 'margins_at_plants',
           'margins_of_tf', 'pair_members', 'preset_for', 'resolve', 'resolve_variable',
           'rig_sensor',
           'simulate_closed_loop', 'simulate_scalar', 'step_metrics', 'tracking_metrics',
           'trajectory_cost']

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
