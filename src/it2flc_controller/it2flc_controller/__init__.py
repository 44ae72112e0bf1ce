"""Interval type-2 fuzzy logic library (Gaussian IT2 sets, Karnik-Mendel type reduction, TSK) and
the PD-like IT2-FLC controller node.

Layers (each imports only those above it; none but :mod:`.node` imports ``rclpy``):

* :mod:`.errors`: :class:`FuzzyError`, the one error class;
* :mod:`.fuzzy`: the IT2 fuzzy system (sets, Table 2 rules, type reduction, fast path);
* :mod:`.control`: controller config, the scalar and the batched controller, the numba engine;
* :mod:`.supervisor`: the node's policy (setpoint schedule, state checks, safe reasons);
* :mod:`.interface`: the node's parameters, diagnostics values and log lines;
* :mod:`.node`: the ROS 2 shell, :mod:`.entry`: console entry point.

The main names are re-exported here and imported on first use (:mod:`pneu_util.lazy`): the
console entry point imports this ``__init__`` first, before its signal handlers are in place.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pneu_util.lazy import lazy_exports

if TYPE_CHECKING:
    from .control.batch import ENGINES, BatchController, BatchOutput
    from .control.config import (
        ANTIWINDUP_STRATEGIES,
        CHOICES,
        COMPENSATION_FIELDS,
        CONTROLLER_TYPES,
        DEFAULT_GAINS,
        DERIVATIVE_SOURCES,
        PARAM_RANGES,
        ControllerConfig,
        ParamRange,
        fls_from_config,
    )
    from .control.controller import Controller, StepOutput
    from .control.surface import control_surface
    from .errors import FuzzyError
    from .fuzzy.reduce import REDUCERS, brute_force_reduce, ekm_reduce, km_reduce, switch_reduce
    from .fuzzy.rules import IT2FLS, RULE_LEVEL, firing_intervals
    from .fuzzy.sets import GaussianUncertainMean, GaussianUncertainStd, IT2Set

__all__ = ['ANTIWINDUP_STRATEGIES', 'CHOICES', 'COMPENSATION_FIELDS', 'CONTROLLER_TYPES',
           'DEFAULT_GAINS', 'DERIVATIVE_SOURCES', 'ENGINES', 'IT2FLS', 'PARAM_RANGES', 'REDUCERS',
           'RULE_LEVEL', 'BatchController', 'BatchOutput', 'Controller', 'ControllerConfig',
           'FuzzyError', 'GaussianUncertainMean', 'GaussianUncertainStd', 'IT2Set', 'ParamRange',
           'StepOutput', 'brute_force_reduce', 'control_surface', 'ekm_reduce',
           'firing_intervals', 'fls_from_config', 'km_reduce', 'switch_reduce']

__getattr__, __dir__ = lazy_exports(__name__, {
    'ANTIWINDUP_STRATEGIES': '.control.config',
    'BatchController': '.control.batch',
    'BatchOutput': '.control.batch',
    'CHOICES': '.control.config',
    'COMPENSATION_FIELDS': '.control.config',
    'CONTROLLER_TYPES': '.control.config',
    'Controller': '.control.controller',
    'ControllerConfig': '.control.config',
    'DEFAULT_GAINS': '.control.config',
    'DERIVATIVE_SOURCES': '.control.config',
    'ENGINES': '.control.batch',
    'FuzzyError': '.errors',
    'GaussianUncertainMean': '.fuzzy.sets',
    'GaussianUncertainStd': '.fuzzy.sets',
    'IT2FLS': '.fuzzy.rules',
    'IT2Set': '.fuzzy.sets',
    'PARAM_RANGES': '.control.config',
    'ParamRange': '.control.config',
    'REDUCERS': '.fuzzy.reduce',
    'RULE_LEVEL': '.fuzzy.rules',
    'StepOutput': '.control.controller',
    'brute_force_reduce': '.fuzzy.reduce',
    'control_surface': '.control.surface',
    'ekm_reduce': '.fuzzy.reduce',
    'firing_intervals': '.fuzzy.rules',
    'fls_from_config': '.control.config',
    'km_reduce': '.fuzzy.reduce',
    'switch_reduce': '.fuzzy.reduce',
})
