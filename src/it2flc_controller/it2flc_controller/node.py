"""``controller``: the PD-like IT2-FLC (or T1-FLC, or PID) as a ROS 2 node.

Subscribes ``state`` (pneu_msgs/ActuatorState, sensor QoS) and ``setpoint``
(pneu_msgs/PositionSetpoint, reliable); publishes ``valve_command`` once per received state,
stamped with that state's stamp, and ``controller_state`` (diagnostics). Every field of
:class:`~it2flc_controller.controller.ControllerConfig` is a ROS parameter of the same name;
changes (also ``set_parameters_atomically``) are validated by the core and applied between two
control steps, or refused with the core's reason and nothing changes.

Safety: a non-finite or absurd state, a state older than ``stale_timeout_s``, no setpoint yet,
or a non-finite computed command give 0 V (the closed valve) with a throttled warning and a
reason code in ``controller_state.safe_reason``; when states stop coming, a watchdog timer
commands 0 V every ``stale_timeout_s``. The setpoint's feed-forward velocity is not used.
"""

from __future__ import annotations

import bisect
import math
import time
from typing import Any

from pneu_msgs.msg import ActuatorState, ControllerState, PositionSetpoint, ValveCommand
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from pneu_util.lifecycle import quiet_after_shutdown, run_nodes
from pneu_util.stamps import stamp_ns
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data

from .controller import PARAM_RANGES, Controller, ControllerConfig
from .errors import FuzzyError

#: node-only parameters: name -> (default, (min, max), description)
NODE_PARAMS: dict[str, tuple[float, tuple[float, float], str]] = {
    'stale_timeout_s': (0.05, (1e-4, 10.0),
                        'a state older than this (or none for this long) gives 0 V [s]'),
    'max_abs_position_m': (1.0, (1e-3, 100.0), 'states beyond this position are absurd [m]'),
    'max_pressure_pa': (2.0e6, (1e4, 1e8), 'states above this pressure are absurd [Pa abs]'),
    'max_setpoint_lead_s': (10.0, (0.0, 3600.0),
                            'a setpoint stamped up to this far ahead of the latest state waits '
                            'for its time (scheduled); further ahead it applies at once [s]'),
}
CHOICES = {'controller_type': ('it2', 't1', 'pid'),
           'derivative_on': ('measurement', 'error'),
           'antiwindup_strategy': ('back_calculation', 'none')}
S = ControllerState


def _descriptor(name: str, default: Any) -> ParameterDescriptor:
    if name in CHOICES:
        return ParameterDescriptor(description=f'one of {CHOICES[name]}')
    rng = PARAM_RANGES.get(name)
    if rng is None:
        return ParameterDescriptor(description=name)
    desc = ParameterDescriptor(description=f'{rng.description} [{rng.unit}]')
    if isinstance(default, float):
        desc.floating_point_range = [FloatingPointRange(from_value=float(rng.min),
                                                        to_value=float(rng.max), step=0.0)]
    return desc


class ControllerNode(Node):
    """ROS shell of :class:`~it2flc_controller.controller.Controller`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('controller', **kwargs)
        # the gains' defaults depend on the controller type (DEFAULT_GAINS): read it first
        ctype = self.declare_parameter('controller_type', ControllerConfig.controller_type,
                                       _descriptor('controller_type', '')).value
        defaults = ControllerConfig(controller_type=ctype).to_params()
        for name, value in defaults.items():
            if name != 'controller_type':
                self.declare_parameter(name, value, _descriptor(name, value))
        for name, (value, rng, text) in NODE_PARAMS.items():
            desc = ParameterDescriptor(description=text, floating_point_range=[
                FloatingPointRange(from_value=rng[0], to_value=rng[1], step=0.0)])
            self.declare_parameter(name, value, desc)
        self._config = ControllerConfig.from_params(
            {n: self.get_parameter(n).value for n in defaults})
        self._node_cfg = {n: float(self.get_parameter(n).value) for n in NODE_PARAMS}
        self._core = Controller(self._config)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._cmd_pub = self.create_publisher(ValveCommand, 'valve_command', 10)
        self._diag_pub = self.create_publisher(ControllerState, 'controller_state', 10)
        self.create_subscription(ActuatorState, 'state', self._on_state, qos_profile_sensor_data)
        self.create_subscription(PositionSetpoint, 'setpoint', self._on_setpoint,
                                 QoSProfile(depth=10))
        self._setpoint: float | None = None
        self._pending: list[tuple[int, int, float]] = []  # scheduled (stamp, order, position)
        self._n_received = 0
        self._last_stamp_ns: int | None = None
        self._t_ref_ns: int | None = None
        self._last_state_ns = self.get_clock().now().nanoseconds
        self._stalled = False
        self.fault_count = 0
        self.refused_setpoints = 0
        self._warned: dict[int, float] = {}
        self._cmd = ValveCommand()
        self._diag = ControllerState()
        self.create_timer(self._node_cfg['stale_timeout_s'], self._on_stale_timer)
        self.get_logger().info(f'controller: {self._config.controller_type}, '
                               f'kp={self._config.kp} kd={self._config.kd} ka={self._config.ka} '
                               f'k_pf={self._config.k_pf}')

    # ------------------------------------------------------------------ parameters
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in params}
        node_changes = {k: changes.pop(k) for k in list(changes) if k in NODE_PARAMS}
        for name, value in changes.items():
            if name in CHOICES and value not in CHOICES[name]:
                return SetParametersResult(successful=False,
                                           reason=f'{name} = {value!r} must be one of '
                                                  f'{CHOICES[name]}')
        known = set(ControllerConfig().to_params())
        config_changes = {k: v for k, v in changes.items() if k in known}
        try:
            config = self._config.replace(**config_changes) if config_changes else self._config
        except (FuzzyError, TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        for name, value in node_changes.items():
            lo, hi = NODE_PARAMS[name][1]
            if not (isinstance(value, float) and math.isfinite(value) and lo <= value <= hi):
                return SetParametersResult(successful=False,
                                           reason=f'{name} = {value!r} is outside [{lo}, {hi}]')
        if config is not self._config:
            self._core.set_config(config)
            self._config = config
        self._node_cfg.update({k: float(v) for k, v in node_changes.items()})
        return SetParametersResult(successful=True)

    def _reset_core(self) -> None:
        """Forget the controller's filter and integrator states (and its time origin)."""
        self._core.reset()
        self._t_ref_ns = None

    # ------------------------------------------------------------------ inputs
    @quiet_after_shutdown
    def _on_setpoint(self, msg: PositionSetpoint) -> None:
        """Validate a setpoint; it applies from the first state stamped at or after its own
        stamp (so a profile can be sent ahead of time and still act on exact instants), or at
        once if its stamp is zero, in the past, or more than ``max_setpoint_lead_s`` ahead."""
        if not math.isfinite(msg.position) or abs(msg.position) > self._node_cfg[
                'max_abs_position_m']:
            self.refused_setpoints += 1
            keep = 'keeping the last' if self._setpoint is not None else 'still none: 0 V'
            self.get_logger().warn(f'refused setpoint {msg.position!r} m (non-finite or beyond '
                                   f"{self._node_cfg['max_abs_position_m']} m); {keep} "
                                   f'({self.refused_setpoints} refused so far)',
                                   throttle_duration_sec=1.0)
            return
        stamp = stamp_ns(msg.header.stamp)
        last = self._last_stamp_ns
        lead = round(self._node_cfg['max_setpoint_lead_s'] * 1e9)
        self._n_received += 1
        if last is None or stamp <= last or stamp - last > lead:
            self._setpoint = float(msg.position)  # scheduled later ones still follow
            return
        bisect.insort(self._pending, (stamp, self._n_received, float(msg.position)))

    def _apply_due_setpoints(self, t_ns: int) -> None:
        while self._pending and self._pending[0][0] <= t_ns:
            self._setpoint = self._pending.pop(0)[2]

    def _state_problem(self, msg: ActuatorState, t_ns: int) -> int:
        values = (msg.position, msg.velocity, msg.pressure_1, msg.pressure_2)
        cfg = self._node_cfg
        if (not all(math.isfinite(v) for v in values)
                or abs(msg.position) > cfg['max_abs_position_m']
                or not (0.0 <= msg.pressure_1 <= cfg['max_pressure_pa'])
                or not (0.0 <= msg.pressure_2 <= cfg['max_pressure_pa'])):
            return S.SAFE_NONFINITE_STATE
        if self._setpoint is None:
            return S.SAFE_NONFINITE_SETPOINT if self.refused_setpoints else S.SAFE_NO_SETPOINT
        age = (self.get_clock().now().nanoseconds - t_ns) * 1e-9
        # too old, or stamped from the future by more than the same margin (a wrong clock):
        # either way the state cannot be placed in time
        if abs(age) > cfg['stale_timeout_s']:
            return S.SAFE_STALE_STATE
        return S.SAFE_NONE

    @quiet_after_shutdown
    def _on_state(self, msg: ActuatorState) -> None:
        t_ns = stamp_ns(msg.header.stamp)
        self._last_state_ns = self.get_clock().now().nanoseconds
        self._stalled = False
        self._apply_due_setpoints(t_ns)
        reason = self._state_problem(msg, t_ns)
        note = S.SAFE_NONE
        if msg.status & ActuatorState.STATUS_RESET:
            self._reset_core()
            note = S.SAFE_PLANT_RESET
            self.get_logger().info('state flagged STATUS_RESET (plant reset): filters reset')
        elif reason == S.SAFE_NONE and self._last_stamp_ns is not None \
                and t_ns < self._last_stamp_ns:
            self._reset_core()
            note = S.SAFE_CLOCK_JUMP
            self.get_logger().warn(
                f'state stamp went backwards ({self._last_stamp_ns * 1e-9:.6f} s -> '
                f'{t_ns * 1e-9:.6f} s: plant restarted or clock reset): filters reset',
                throttle_duration_sec=1.0)
        if reason != S.SAFE_NONE:
            self._publish_safe(msg.header, reason, msg.position)
            return
        self._last_stamp_ns = t_ns
        assert self._setpoint is not None
        if self._t_ref_ns is None:
            self._t_ref_ns = t_ns
        # time since the last reset: the same sequence of stamps gives bit-identical steps,
        # whatever the absolute time (seconds since 1970 would round each dt differently)
        out = self._core.step((t_ns - self._t_ref_ns) * 1e-9, self._setpoint, msg.position,
                              msg.pressure_1, msg.pressure_2)
        if not math.isfinite(out.command):
            self._reset_core()
            self._publish_safe(msg.header, S.SAFE_NONFINITE_OUTPUT, msg.position)
            return
        self._cmd.header = msg.header
        self._cmd.voltage = out.command
        self._cmd_pub.publish(self._cmd)
        d = self._diag
        d.header = msg.header
        d.setpoint, d.position, d.error, d.error_rate = (
            self._setpoint, msg.position, out.error, out.error_rate)
        d.z_lower, d.z_upper, d.pressure_feedback = out.z_lower, out.z_upper, out.pressure_term
        d.command_unsaturated, d.command, d.saturated = out.cmd_unsat, out.command, out.saturated
        d.safe_reason, d.fault_count = note, self.fault_count
        d.refused_setpoints = self.refused_setpoints
        self._diag_pub.publish(d)

    # ------------------------------------------------------------------ safe state
    _WHY = {S.SAFE_NO_SETPOINT: 'no setpoint received yet',
            S.SAFE_STALE_STATE: 'state older (or newer) than the stale timeout',
            S.SAFE_NONFINITE_STATE: 'state with NaN/inf or absurd values',
            S.SAFE_NONFINITE_OUTPUT: 'controller computed a non-finite command',
            S.SAFE_NONFINITE_SETPOINT: 'only refused setpoints received so far',
            S.SAFE_SHUTDOWN: 'the node is shutting down'}

    def _publish_safe(self, header: Any, reason: int, position: float = math.nan) -> None:
        """Command 0 V (closed valve) and say why."""
        self.fault_count += 1
        now = time.monotonic()
        if now - self._warned.get(reason, -math.inf) >= 1.0:  # throttled per reason
            self._warned[reason] = now
            self.get_logger().warn(f'commanding 0 V: {self._WHY[reason]} '
                                   f'({self.fault_count} safe commands so far)')
        self._cmd.header = header
        self._cmd.voltage = 0.0
        self._cmd_pub.publish(self._cmd)
        d = self._diag
        d.header = header
        nan = math.nan
        d.setpoint = self._setpoint if self._setpoint is not None else nan
        d.position = position if math.isfinite(position) else nan
        d.error = d.error_rate = d.z_lower = d.z_upper = d.pressure_feedback = nan
        d.command_unsaturated = d.command = 0.0
        d.saturated = False
        d.safe_reason, d.fault_count = reason, self.fault_count
        d.refused_setpoints = self.refused_setpoints
        self._diag_pub.publish(d)

    @quiet_after_shutdown
    def _on_stale_timer(self) -> None:
        now = self.get_clock().now()
        if (now.nanoseconds - self._last_state_ns) * 1e-9 > self._node_cfg['stale_timeout_s']:
            if not self._stalled:
                self._reset_core()
                self._stalled = True
            self._publish_safe(type(self._cmd.header)(stamp=now.to_msg()),
                               S.SAFE_STALE_STATE)

    def on_shutdown(self) -> None:
        """On the way out: a last 0 V command (the closed valve), with the reason."""
        self._publish_safe(type(self._cmd.header)(stamp=self.get_clock().now().to_msg()),
                           S.SAFE_SHUTDOWN)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run it2flc_controller controller``: exit code 0 on
    Ctrl-C/SIGTERM, 2 on a bad parameter (see :mod:`pneu_util.lifecycle`)."""
    return run_nodes('controller', lambda: [ControllerNode()], (FuzzyError,), args)


if __name__ == '__main__':
    raise SystemExit(main())
