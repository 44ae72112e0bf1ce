"""Policy of the controller node, free of ROS: setpoint schedule, state checks, safe stops.

:class:`LoopSupervisor` owns the scalar :class:`~.control.controller.Controller` and decides,
for every received state, whether to step it or to command 0 V (the closed valve) and why
(:class:`SafeReason`, the values of ``pneu_msgs/ControllerState.SAFE_*``). The node
(:mod:`.node`) only turns messages and parameters into these calls and the results back into
messages and log lines. Times are integer nanoseconds (``*_ns``), positions [m], pressures
[Pa absolute].

Rules (README "Node"):

* a setpoint applies from the first state stamped at or after its own stamp (a profile can be
  sent ahead and act on exact instants); a stamp of zero, in the past, or more than
  ``max_setpoint_lead_s`` ahead of the latest state applies at once. A NaN/inf setpoint or
  one beyond ``max_abs_position_m`` is refused and counted; the last valid one is kept;
* a state with NaN/inf, a position beyond ``max_abs_position_m`` or a pressure outside
  ``[0, max_pressure_pa]`` gives :attr:`SafeReason.NONFINITE_STATE`; no setpoint yet gives
  ``NO_SETPOINT`` (``NONFINITE_SETPOINT`` if only refused ones came); a state stamped more
  than ``stale_timeout_s`` from now (past or future) gives ``STALE_STATE``;
* a state flagged as a plant reset resets the filters (note ``PLANT_RESET``); a valid state
  stamped before the previous one resets them too (note ``CLOCK_JUMP``); a non-finite
  computed command resets them and gives ``NONFINITE_OUTPUT``;
* the core is fed the time since its last reset, so the same sequence of stamps gives
  bit-identical commands whatever the absolute time;
* when no state came for ``stale_timeout_s``, the watchdog resets the filters once and asks
  for a ``STALE_STATE`` stop every period until states return;
* with ``gains_locked`` (fixed at start) every change that names a field of
  :data:`LOCKED_PARAMS` (gains, fuzzy sets, levels, limits, the type: everything the tuner
  may set) is refused as a whole, with a reason that starts ``'gains locked'``; the node-only
  limits (:data:`NODE_PARAMS`) stay changeable.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable, Mapping
from dataclasses import fields
from enum import IntEnum
from typing import Any, NamedTuple

from .control.config import CHOICES, ControllerConfig
from .control.controller import Controller, StepOutput
from .errors import FuzzyError

__all__ = ['LOCKED_PARAMS', 'NODE_PARAMS', 'SAFE_REASON_TEXT', 'LoopSupervisor', 'NodeParam',
           'SafeReason', 'StateOutcome', 'locked_reason']


class SafeReason(IntEnum):
    """``ControllerState.safe_reason``: why a command was forced to 0 V, or a note."""

    NONE = 0
    NO_SETPOINT = 1
    STALE_STATE = 2
    NONFINITE_STATE = 3
    NONFINITE_SETPOINT = 4
    NONFINITE_OUTPUT = 5
    CLOCK_JUMP = 6  # note: filters reset, command computed
    PLANT_RESET = 7  # note: filters reset, command computed
    SHUTDOWN = 8


#: Log text of each stop reason.
SAFE_REASON_TEXT: Mapping[SafeReason, str] = {
    SafeReason.NO_SETPOINT: 'no setpoint received yet',
    SafeReason.STALE_STATE: 'state older (or newer) than the stale timeout',
    SafeReason.NONFINITE_STATE: 'state with NaN/inf or absurd values',
    SafeReason.NONFINITE_OUTPUT: 'controller computed a non-finite command',
    SafeReason.NONFINITE_SETPOINT: 'only refused setpoints received so far',
    SafeReason.SHUTDOWN: 'the node is shutting down',
}


class NodeParam(NamedTuple):
    """A node-only parameter: default, inclusive range and description (with unit)."""

    default: float
    min: float
    max: float
    description: str


#: Node-only parameters (beside every :class:`~.control.config.ControllerConfig` field).
NODE_PARAMS: Mapping[str, NodeParam] = {
    'stale_timeout_s': NodeParam(0.05, 1e-4, 10.0,
                                 'a state older than this (or none for this long) gives 0 V [s]'),
    'max_abs_position_m': NodeParam(1.0, 1e-3, 100.0,
                                    'states beyond this position are absurd [m]'),
    'max_pressure_pa': NodeParam(2.0e6, 1e4, 1e8,
                                 'states above this pressure are absurd [Pa abs]'),
    'max_setpoint_lead_s': NodeParam(10.0, 0.0, 3600.0,
                                     'a setpoint stamped up to this far ahead of the latest '
                                     'state waits for its time (scheduled); further ahead it '
                                     'applies at once [s]'),
}


#: Parameters refused while the gains are locked: every
#: :class:`~.control.config.ControllerConfig` field (``controller_type``, the gains, the fuzzy
#: sets and levels, the filters and the command limits), i.e. everything the tuner may set.
LOCKED_PARAMS: frozenset[str] = frozenset(f.name for f in fields(ControllerConfig))


def locked_reason(names: Iterable[str]) -> str | None:
    """Why a change of the parameters ``names`` is refused while the gains are locked, or None
    if it names none of :data:`LOCKED_PARAMS` (node limits, ``use_sim_time``, ...).

    >>> locked_reason(['stale_timeout_s']) is None
    True
    >>> locked_reason(['kp', 'stale_timeout_s'])
    "gains locked: ['kp'] cannot change while gains_locked is true (read-only, set at start)"
    """
    hit = sorted(set(names) & LOCKED_PARAMS)
    if not hit:
        return None
    return (f'gains locked: {hit} cannot change while gains_locked is true (read-only, set '
            'at start)')


class StateOutcome(NamedTuple):
    """What to do with one state (:meth:`LoopSupervisor.on_state`).

    ``reason`` is ``NONE`` for a normal step (then ``output`` holds it) or the stop reason
    (0 V; ``output`` is None). ``note`` is ``PLANT_RESET``, ``CLOCK_JUMP`` or ``NONE``: the
    filters were reset on this state (also when it then stops). ``previous_stamp_ns`` is the
    last valid state's stamp before this one (for the clock-jump log line).
    """

    reason: SafeReason
    note: SafeReason
    output: StepOutput | None
    previous_stamp_ns: int | None


class LoopSupervisor:
    """The node's decisions around one :class:`~.control.controller.Controller`.

    Parameters
    ----------
    config : ControllerConfig
        The controller's configuration.
    limits : mapping, optional
        Values of :data:`NODE_PARAMS` (defaults for the missing ones) [SI units].
    now_ns : int
        The node clock at start [ns] (the watchdog counts from it).
    gains_locked : bool
        Refuse every change of a :data:`LOCKED_PARAMS` field (:meth:`set_parameters`); fixed
        for the supervisor's life.
    """

    def __init__(self, config: ControllerConfig, limits: Mapping[str, float] | None = None,
                 now_ns: int = 0, *, gains_locked: bool = False) -> None:
        self._gains_locked = bool(gains_locked)
        self._config = config
        self._limits = {name: p.default for name, p in NODE_PARAMS.items()}
        self._limits.update({k: float(v) for k, v in (limits or {}).items()})
        self._core = Controller(config)
        self.setpoint: float | None = None
        self._pending: list[tuple[int, int, float]] = []  # scheduled (stamp, order, position)
        self._n_received = 0
        self._last_stamp_ns: int | None = None
        self._t_ref_ns: int | None = None
        self._last_state_ns = now_ns
        self._stalled = False
        self.fault_count = 0
        self.refused_setpoints = 0

    @property
    def config(self) -> ControllerConfig:
        """The active controller configuration."""
        return self._config

    @property
    def gains_locked(self) -> bool:
        """Whether changes of :data:`LOCKED_PARAMS` are refused (fixed at construction)."""
        return self._gains_locked

    @property
    def limits(self) -> Mapping[str, float]:
        """The active :data:`NODE_PARAMS` values."""
        return dict(self._limits)

    # ------------------------------------------------------------------ parameters
    def set_parameters(self, changes: Mapping[str, Any]) -> str | None:
        """Validate ``changes`` (config fields and node parameters) as a whole and apply them;
        other names are ignored. Returns None on success, else the reason, and then changes
        nothing. With :attr:`gains_locked`, a change naming any :data:`LOCKED_PARAMS` field is
        refused (:func:`locked_reason`), even one that would keep its value."""
        if self._gains_locked:
            reason = locked_reason(changes)
            if reason is not None:
                return reason
        changes = dict(changes)
        node_changes = {k: changes.pop(k) for k in list(changes) if k in NODE_PARAMS}
        for name, value in changes.items():
            if name in CHOICES and value not in CHOICES[name]:
                return f'{name} = {value!r} must be one of {CHOICES[name]}'
        known = set(ControllerConfig().to_params())
        config_changes = {k: v for k, v in changes.items() if k in known}
        try:
            config = self._config.replace(**config_changes) if config_changes else self._config
        except (FuzzyError, TypeError, ValueError) as err:
            return str(err)
        for name, value in node_changes.items():
            lo, hi = NODE_PARAMS[name].min, NODE_PARAMS[name].max
            if not (isinstance(value, float) and math.isfinite(value) and lo <= value <= hi):
                return f'{name} = {value!r} is outside [{lo}, {hi}]'
        if config is not self._config:
            self._core.set_config(config)
            self._config = config
        self._limits.update({k: float(v) for k, v in node_changes.items()})
        return None

    # ------------------------------------------------------------------ inputs
    def on_setpoint(self, position_m: float, stamp_ns: int) -> bool:
        """Take a setpoint (schedule rules in the module docstring); False if refused."""
        if not math.isfinite(position_m) or abs(position_m) > self._limits['max_abs_position_m']:
            self.refused_setpoints += 1
            return False
        last = self._last_stamp_ns
        lead_ns = round(self._limits['max_setpoint_lead_s'] * 1e9)
        self._n_received += 1
        if last is None or stamp_ns <= last or stamp_ns - last > lead_ns:
            self.setpoint = float(position_m)  # scheduled later ones still follow
        else:
            bisect.insort(self._pending, (stamp_ns, self._n_received, float(position_m)))
        return True

    def _state_problem(self, t_ns: int, now_ns: int, position: float, velocity: float,
                       p1: float, p2: float) -> SafeReason:
        lim = self._limits
        if (not all(math.isfinite(v) for v in (position, velocity, p1, p2))
                or abs(position) > lim['max_abs_position_m']
                or not (0.0 <= p1 <= lim['max_pressure_pa'])
                or not (0.0 <= p2 <= lim['max_pressure_pa'])):
            return SafeReason.NONFINITE_STATE
        if self.setpoint is None:
            return (SafeReason.NONFINITE_SETPOINT if self.refused_setpoints
                    else SafeReason.NO_SETPOINT)
        # too old, or stamped from the future by more than the same margin (a wrong clock):
        # either way the state cannot be placed in time
        if abs((now_ns - t_ns) * 1e-9) > lim['stale_timeout_s']:
            return SafeReason.STALE_STATE
        return SafeReason.NONE

    def on_state(self, t_ns: int, now_ns: int, position: float, velocity: float, p1: float,
                 p2: float, plant_reset: bool = False) -> StateOutcome:
        """One received state (stamp ``t_ns``, node clock ``now_ns``): step or stop.

        A stop (``reason != NONE``) is counted in :attr:`fault_count`.
        """
        self._last_state_ns = now_ns
        self._stalled = False
        while self._pending and self._pending[0][0] <= t_ns:
            self.setpoint = self._pending.pop(0)[2]
        reason = self._state_problem(t_ns, now_ns, position, velocity, p1, p2)
        previous = self._last_stamp_ns
        note = SafeReason.NONE
        if plant_reset:
            self._reset_core()
            note = SafeReason.PLANT_RESET
        elif reason == SafeReason.NONE and previous is not None and t_ns < previous:
            self._reset_core()
            note = SafeReason.CLOCK_JUMP
        if reason != SafeReason.NONE:
            return self._stop(reason, note, previous)
        self._last_stamp_ns = t_ns
        assert self.setpoint is not None
        if self._t_ref_ns is None:
            self._t_ref_ns = t_ns
        # time since the last reset: the same sequence of stamps gives bit-identical steps,
        # whatever the absolute time (seconds since 1970 would round each dt differently)
        out = self._core.step((t_ns - self._t_ref_ns) * 1e-9, self.setpoint, position, p1, p2)
        if not math.isfinite(out.command):
            self._reset_core()
            return self._stop(SafeReason.NONFINITE_OUTPUT, note, previous)
        return StateOutcome(SafeReason.NONE, note, out, previous)

    def _stop(self, reason: SafeReason, note: SafeReason, previous: int | None) -> StateOutcome:
        self.fault_count += 1
        return StateOutcome(reason, note, None, previous)

    def on_watchdog(self, now_ns: int) -> bool:
        """Watchdog tick: True (a ``STALE_STATE`` stop, counted) if no state came for
        ``stale_timeout_s``; the filters are reset once per stall."""
        if (now_ns - self._last_state_ns) * 1e-9 <= self._limits['stale_timeout_s']:
            return False
        if not self._stalled:
            self._reset_core()
            self._stalled = True
        self.fault_count += 1
        return True

    def stop(self) -> None:
        """Count a stop the caller decided (shutdown)."""
        self.fault_count += 1

    def _reset_core(self) -> None:
        """Forget the controller's filter and integrator states (and its time origin)."""
        self._core.reset()
        self._t_ref_ns = None


class SharedTopics:
    """Who else publishes on a controller's command and setpoint topics (ROS-free).

    The node hands in, about once a second, the nodes publishing on its ``valve_command`` topic
    (itself included) and on its ``setpoint`` topic; :meth:`update` returns the warnings to log,
    one per change of the situation (a second commander appears, a second setpoint source
    appears, and when either is gone again), so that a steady conflict is said once, not every
    second.

    Examples
    --------
    >>> t = SharedTopics('/axis1/controller')
    >>> t.update(['/axis1/controller'], ['/tuner'])
    []
    >>> print(t.update(['/axis1/controller', '/axis1/controller_b'], ['/tuner'])[0][:61])
    another node publishes valve_command: ['/axis1/controller_b']
    >>> t.command_publishers, t.setpoint_publishers
    (2, 1)
    """

    def __init__(self, own_name: str) -> None:
        self.own_name = own_name
        #: nodes publishing on the command topic, this controller included
        self.command_publishers = 1
        #: nodes publishing on the setpoint topic
        self.setpoint_publishers = 0
        self._others: tuple[str, ...] = ()
        self._sources: tuple[str, ...] = ()

    def update(self, command_nodes: list[str], setpoint_nodes: list[str]) -> list[str]:
        """The node names (``namespace/name``) on both topics now; the warnings to log."""
        others = tuple(sorted(n for n in set(command_nodes) if n != self.own_name))
        sources = tuple(sorted(set(setpoint_nodes)))
        self.command_publishers = len(others) + 1
        self.setpoint_publishers = len(sources)
        notes = []
        if others != self._others:
            notes.append(f'another node publishes valve_command: {list(others)}; the valve '
                         'driver refuses every command while it does' if others else
                         'this controller is the only commander on valve_command again')
        if (len(sources) > 1) != (len(self._sources) > 1) or (len(sources) > 1
                                                             and sources != self._sources):
            notes.append(f'{len(sources)} nodes publish setpoint: {list(sources)}; the last '
                         'message wins' if len(sources) > 1 else
                         'one setpoint source again')
        self._others, self._sources = others, sources
        return notes

