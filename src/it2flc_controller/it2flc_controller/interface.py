"""The controller node's interface, free of ROS: its parameters, diagnostics and log lines.

:mod:`.node` declares one ROS parameter per :class:`ParamSpec` of :func:`declared_params`
(every :class:`~.control.config.ControllerConfig` field under its own name, then the node
limits :data:`~.supervisor.NODE_PARAMS`), after the read-only :data:`GAINS_LOCKED` and
:data:`CONTROLLER_TYPE`; :func:`split_values` turns their values into the config and the limits
of a :class:`~.supervisor.LoopSupervisor`. The values of the ``pneu_msgs/ControllerState``
fields of a step or a 0 V stop are :func:`step_diagnostics` and :func:`stop_diagnostics`; the
texts the node logs are here too, with the per-reason throttle of the 0 V warning
(:class:`StopWarnings`). Times are integer nanoseconds (``*_ns``) or seconds (``*_s``),
positions [m].
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

from .control.config import CHOICES, PARAM_RANGES, ControllerConfig
from .control.controller import StepOutput
from .errors import FuzzyError
from .supervisor import LOCKED_PARAMS, NODE_PARAMS, SAFE_REASON_TEXT, SafeReason, StateOutcome

__all__ = ['CONTROLLER_TYPE', 'GAINS_LOCKED', 'PLANT_RESET_LINE', 'ParamSpec', 'StopWarnings',
           'clock_jump_line', 'declared_params', 'param_spec', 'refused_setpoint_line',
           'split_values', 'startup_lines', 'step_diagnostics', 'stop_diagnostics']


class ParamSpec(NamedTuple):
    """One ROS parameter of the node: its default, descriptor text, range and mutability.

    ``float_range`` is the inclusive ``(min, max)`` of a floating-point parameter (its
    descriptor's ``floating_point_range``), None for one without.
    """

    default: Any
    description: str
    float_range: tuple[float, float] | None = None
    read_only: bool = False


def param_spec(name: str, default: Any) -> ParamSpec:
    """The spec of the parameter ``name`` declared with ``default``: a node limit
    (:data:`NODE_PARAMS`, with its range), a field with choices, or a config field (the range
    of :data:`PARAM_RANGES` for a float default, its unit in the description).

    >>> param_spec('kp', 2.0).float_range
    (0.0, 10000.0)
    >>> param_spec('derivative_on', 'error').description
    "one of ('measurement', 'error')"
    """
    if name in NODE_PARAMS:
        p = NODE_PARAMS[name]
        return ParamSpec(default, p.description, (p.min, p.max))
    if name in CHOICES:
        return ParamSpec(default, f'one of {CHOICES[name]}')
    rng = PARAM_RANGES.get(name)
    if rng is None:
        return ParamSpec(default, name)
    bounds = (float(rng.min), float(rng.max)) if isinstance(default, float) else None
    return ParamSpec(default, f'{rng.description} [{rng.unit}]', bounds)


#: ``gains_locked``: declared first, fixed at start (:data:`~.supervisor.LOCKED_PARAMS`)
GAINS_LOCKED = ParamSpec(False, 'refuse every change of a gain, fuzzy set or other controller '
                                'config parameter (fixed at start)', read_only=True)
#: ``controller_type``: declared second, the gains' defaults depend on it
CONTROLLER_TYPE = param_spec('controller_type', ControllerConfig.controller_type)


def declared_params(controller_type: str) -> dict[str, ParamSpec]:
    """The parameters declared after ``controller_type``, in order: every other config field
    with its default for ``controller_type`` (the gains', :data:`~.control.config.DEFAULT_GAINS`),
    then the node limits.

    Raises
    ------
    FuzzyError
        ``controller_type`` is not one of the controller types (the message names it).
    """
    defaults = ControllerConfig(controller_type=controller_type).to_params()
    del defaults['controller_type']
    pairs = [*defaults.items(), *((n, p.default) for n, p in NODE_PARAMS.items())]
    return {name: param_spec(name, value) for name, value in pairs}


def split_values(values: Mapping[str, Any]) -> tuple[ControllerConfig, dict[str, Any]]:
    """``(config, limits)`` of the declared parameters' ``values``: the config fields (with
    ``controller_type``) and the :data:`NODE_PARAMS` values [SI units]; other names (such as
    ``gains_locked``) are left out.

    Raises
    ------
    FuzzyError
        The config fields do not form a valid config (the message names the bad value).
    """
    config = ControllerConfig.from_params(
        {k: v for k, v in values.items() if k in LOCKED_PARAMS})
    return config, {k: values[k] for k in NODE_PARAMS if k in values}


def startup_lines(config: ControllerConfig, gains_locked: bool) -> list[str]:
    """The lines the node logs once at start (its type and gains, with ``ki`` and its
    anti-windup when it has an integral term, any type; that they are locked)."""
    integral = (f' ki={config.ki} ({config.antiwindup_strategy}, kt={config.kt})'
                if config.ka * config.ki != 0.0 else '')
    lines = [f'controller: {config.controller_type}, kp={config.kp} kd={config.kd} '
             f'ka={config.ka} k_pf={config.k_pf}{integral}']
    if gains_locked:
        lines.append(f'gains locked (gains_locked is true): every change of '
                     f'{len(LOCKED_PARAMS)} controller parameters (gains, fuzzy sets, levels, '
                     f'limits) is refused until restart')
    return lines


def refused_setpoint_line(position_m: float, max_abs_m: float, had_setpoint: bool,
                          refused: int) -> str:
    """Warning of a refused setpoint ``position_m`` [m] (beyond ``max_abs_m`` [m] or not
    finite), ``refused`` of them so far; ``had_setpoint``: a valid one is kept."""
    keep = 'keeping the last' if had_setpoint else 'still none: 0 V'
    return (f'refused setpoint {position_m!r} m (non-finite or beyond {max_abs_m} m); {keep} '
            f'({refused} refused so far)')


#: info line of a state flagged ``STATUS_RESET``
PLANT_RESET_LINE = 'state flagged STATUS_RESET (plant reset): filters reset'


def clock_jump_line(outcome: StateOutcome, t_ns: int) -> str:
    """Warning of a state stamped ``t_ns`` [ns] before the previous one (``outcome.note`` is
    ``CLOCK_JUMP``, and ``outcome.previous_stamp_ns`` the previous stamp)."""
    previous = outcome.previous_stamp_ns
    if previous is None:  # a clock jump is relative to a stamp
        msg = f'a clock jump needs the previous stamp, got {outcome!r}'
        raise FuzzyError(msg)
    return (f'state stamp went backwards ({previous * 1e-9:.6f} s -> {t_ns * 1e-9:.6f} s: '
            'plant restarted or clock reset): filters reset')


class StopWarnings:
    """The warnings of the 0 V commands: at most one per reason every ``period_s`` [s]."""

    def __init__(self, period_s: float = 1.0) -> None:
        self.period_s = period_s
        self._last: dict[SafeReason, float] = {}

    def line(self, reason: SafeReason, now_s: float, fault_count: int) -> str | None:
        """The warning of a 0 V command for ``reason`` at ``now_s`` [s, steady clock], after
        ``fault_count`` safe commands; None within ``period_s`` of the last one for it."""
        if now_s - self._last.get(reason, -math.inf) < self.period_s:
            return None
        self._last[reason] = now_s
        return f'commanding 0 V: {SAFE_REASON_TEXT[reason]} ({fault_count} safe commands so far)'


def step_diagnostics(setpoint_m: float, position_m: float, out: StepOutput, note: SafeReason,
                     fault_count: int, refused: int) -> dict[str, Any]:
    """``ControllerState`` field values of a control step (``note``: filters reset on it)."""
    return {'setpoint': setpoint_m, 'position': position_m, 'error': out.error,
            'error_rate': out.error_rate, 'z_lower': out.z_lower, 'z_upper': out.z_upper,
            'pressure_feedback': out.pressure_term, 'command_unsaturated': out.cmd_unsat,
            'command': out.command, 'saturated': out.saturated, 'safe_reason': int(note),
            'fault_count': fault_count, 'refused_setpoints': refused}


def stop_diagnostics(setpoint_m: float | None, position_m: float, reason: SafeReason,
                     fault_count: int, refused: int) -> dict[str, Any]:
    """``ControllerState`` field values of a 0 V stop for ``reason``: NaN for what was not
    computed, for no setpoint yet and for a non-finite position; no command, not saturated."""
    nan = math.nan
    return {'setpoint': setpoint_m if setpoint_m is not None else nan,
            'position': position_m if math.isfinite(position_m) else nan,
            'error': nan, 'error_rate': nan, 'z_lower': nan, 'z_upper': nan,
            'pressure_feedback': nan, 'command_unsaturated': 0.0, 'command': 0.0,
            'saturated': False, 'safe_reason': int(reason), 'fault_count': fault_count,
            'refused_setpoints': refused}
