"""``controller``: the PD-like IT2-FLC (or T1-FLC, or PID) as a ROS 2 node.

Subscribes ``state`` (pneu_msgs/ActuatorState, sensor QoS) and ``setpoint``
(pneu_msgs/PositionSetpoint, reliable); publishes ``valve_command`` once per received state,
stamped with that state's stamp, and ``controller_state`` (diagnostics). Every field of
:class:`~it2flc_controller.control.config.ControllerConfig` is a ROS parameter of the same name;
changes (also ``set_parameters_atomically``) are validated by the core and applied between two
control steps, or refused with the core's reason and nothing changes. ``gains_locked`` (bool,
default false, read-only: fixed at start) refuses every change of a config field with a reason
that starts ``'gains locked'`` (:data:`~it2flc_controller.supervisor.LOCKED_PARAMS`); the node
logs once at start that the gains are locked.

Safety: a non-finite or absurd state, a state older than ``stale_timeout_s``, no setpoint yet,
or a non-finite computed command give 0 V (the closed valve) with a throttled warning and a
reason code in ``controller_state.safe_reason``; when states stop coming, a watchdog timer
commands 0 V every ``stale_timeout_s``. The setpoint's feed-forward velocity is not used.

The decisions are :class:`~it2flc_controller.supervisor.LoopSupervisor`'s (no ROS there); this
shell translates messages and parameters into its calls and its results into messages and logs.
"""

from __future__ import annotations

import math
import time
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data

from pneu_msgs.msg import ActuatorState, ControllerState, PositionSetpoint, ValveCommand
from pneu_util.lifecycle import quiet_after_shutdown, run_nodes
from pneu_util.stamps import stamp_ns

from .control.config import CHOICES, PARAM_RANGES, ControllerConfig
from .errors import FuzzyError
from .supervisor import (
    LOCKED_PARAMS,
    NODE_PARAMS,
    SAFE_REASON_TEXT,
    LoopSupervisor,
    SafeReason,
    SharedTopics,
)

__all__ = ['ControllerNode', 'main']


def _descriptor(name: str, default: Any) -> ParameterDescriptor:
    """Descriptor of a config field (choices or :data:`PARAM_RANGES`) or a node parameter."""
    if name in NODE_PARAMS:
        p = NODE_PARAMS[name]
        return ParameterDescriptor(description=p.description, floating_point_range=[
            FloatingPointRange(from_value=p.min, to_value=p.max, step=0.0)])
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
    """ROS shell of :class:`~it2flc_controller.supervisor.LoopSupervisor`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('controller', **kwargs)
        locked = bool(self.declare_parameter('gains_locked', False, ParameterDescriptor(
            description='refuse every change of a gain, fuzzy set or other controller config '
                        'parameter (fixed at start)', read_only=True)).value)
        # the gains' defaults depend on the controller type (DEFAULT_GAINS): read it first
        ctype = self.declare_parameter('controller_type', ControllerConfig.controller_type,
                                       _descriptor('controller_type', '')).value
        defaults = ControllerConfig(controller_type=ctype).to_params()
        del defaults['controller_type']
        for name, value in [*defaults.items(),
                            *((n, p.default) for n, p in NODE_PARAMS.items())]:
            self.declare_parameter(name, value, _descriptor(name, value))
        config_names = ['controller_type', *defaults]
        values = [p.value for p in self.get_parameters([*config_names, *NODE_PARAMS])]
        config = ControllerConfig.from_params(dict(zip(config_names, values)))
        limits = dict(zip(NODE_PARAMS, values[len(config_names):]))
        self._cmd_pub = self.create_publisher(ValveCommand, 'valve_command', 10)
        self._diag_pub = self.create_publisher(ControllerState, 'controller_state', 10)
        self.create_subscription(ActuatorState, 'state', self._on_state, qos_profile_sensor_data)
        self.create_subscription(PositionSetpoint, 'setpoint', self._on_setpoint,
                                 QoSProfile(depth=10))
        self._warned: dict[int, float] = {}
        self._cmd = ValveCommand()
        self._diag = ControllerState()
        self._loop = LoopSupervisor(config, limits, self.get_clock().now().nanoseconds,
                                    gains_locked=locked)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_timer(limits['stale_timeout_s'], self._on_stale_timer)
        self._sp_topic = self.resolve_topic_name('setpoint')
        self._shared = SharedTopics(self.get_fully_qualified_name())
        self.create_timer(1.0, self._on_graph_timer, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'controller: {config.controller_type}, kp={config.kp} '
                               f'kd={config.kd} ka={config.ka} k_pf={config.k_pf}')
        if locked:
            self.get_logger().info(f'gains locked (gains_locked is true): every change of '
                                   f'{len(LOCKED_PARAMS)} controller parameters (gains, fuzzy '
                                   f'sets, levels, limits) is refused until restart')

    @property
    def fault_count(self) -> int:
        """Steps forced to 0 V since start."""
        return self._loop.fault_count

    @property
    def refused_setpoints(self) -> int:
        """Setpoints refused since start."""
        return self._loop.refused_setpoints

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        reason = self._loop.set_parameters({p.name: p.value for p in params})
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    @quiet_after_shutdown
    def _on_setpoint(self, msg: PositionSetpoint) -> None:
        had_one = self._loop.setpoint is not None
        if not self._loop.on_setpoint(msg.position, stamp_ns(msg.header.stamp)):
            keep = 'keeping the last' if had_one else 'still none: 0 V'
            self.get_logger().warn(f'refused setpoint {msg.position!r} m (non-finite or beyond '
                                   f"{self._loop.limits['max_abs_position_m']} m); {keep} "
                                   f'({self.refused_setpoints} refused so far)',
                                   throttle_duration_sec=1.0)

    @quiet_after_shutdown
    def _on_state(self, msg: ActuatorState) -> None:
        t_ns = stamp_ns(msg.header.stamp)
        res = self._loop.on_state(t_ns, self.get_clock().now().nanoseconds, msg.position,
                                  msg.velocity, msg.pressure_1, msg.pressure_2,
                                  bool(msg.status & ActuatorState.STATUS_RESET))
        if res.note == SafeReason.PLANT_RESET:
            self.get_logger().info('state flagged STATUS_RESET (plant reset): filters reset')
        elif res.note == SafeReason.CLOCK_JUMP:
            assert res.previous_stamp_ns is not None  # a clock jump is relative to a stamp
            self.get_logger().warn(
                f'state stamp went backwards ({res.previous_stamp_ns * 1e-9:.6f} s -> '
                f'{t_ns * 1e-9:.6f} s: plant restarted or clock reset): filters reset',
                throttle_duration_sec=1.0)
        out = res.output
        if out is None:
            self._publish_safe(msg.header, res.reason, msg.position)
            return
        self._cmd.header = msg.header
        self._cmd.voltage = out.command
        self._cmd_pub.publish(self._cmd)
        d = self._diag
        d.header = msg.header
        d.setpoint, d.position, d.error, d.error_rate = (
            self._loop.setpoint, msg.position, out.error, out.error_rate)
        d.z_lower, d.z_upper, d.pressure_feedback = out.z_lower, out.z_upper, out.pressure_term
        d.command_unsaturated, d.command, d.saturated = out.cmd_unsat, out.command, out.saturated
        d.safe_reason, d.fault_count = int(res.note), self.fault_count
        d.refused_setpoints = self.refused_setpoints
        self._diag_pub.publish(d)

    def _publish_safe(self, header: Any, reason: SafeReason, position: float = math.nan) -> None:
        """Command 0 V (closed valve) and say why (the stop is already counted)."""
        now = time.monotonic()
        if now - self._warned.get(reason, -math.inf) >= 1.0:  # throttled per reason
            self._warned[reason] = now
            self.get_logger().warn(f'commanding 0 V: {SAFE_REASON_TEXT[reason]} '
                                   f'({self.fault_count} safe commands so far)')
        self._cmd.header = header
        self._cmd.voltage = 0.0
        self._cmd_pub.publish(self._cmd)
        d = self._diag
        d.header = header
        nan = math.nan
        d.setpoint = self._loop.setpoint if self._loop.setpoint is not None else nan
        d.position = position if math.isfinite(position) else nan
        d.error = d.error_rate = d.z_lower = d.z_upper = d.pressure_feedback = nan
        d.command_unsaturated = d.command = 0.0
        d.saturated = False
        d.safe_reason, d.fault_count = int(reason), self.fault_count
        d.refused_setpoints = self.refused_setpoints
        self._diag_pub.publish(d)

    @quiet_after_shutdown
    def _on_stale_timer(self) -> None:
        now = self.get_clock().now()
        if self._loop.on_watchdog(now.nanoseconds):
            self._publish_safe(type(self._cmd.header)(stamp=now.to_msg()),
                               SafeReason.STALE_STATE)

    @quiet_after_shutdown
    def _on_graph_timer(self) -> None:
        """Once a second: who else publishes on the command and setpoint topics."""
        def nodes(topic: str) -> list[str]:
            return [f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                    for i in self.get_publishers_info_by_topic(topic)]
        for note in self._shared.update(nodes(self._cmd_pub.topic_name), nodes(self._sp_topic)):
            self.get_logger().warn(note)
        self._diag.command_publishers = self._shared.command_publishers
        self._diag.setpoint_publishers = self._shared.setpoint_publishers

    def on_shutdown(self) -> None:
        """On the way out: a last 0 V command (the closed valve), with the reason."""
        self._loop.stop()
        self._publish_safe(type(self._cmd.header)(stamp=self.get_clock().now().to_msg()),
                           SafeReason.SHUTDOWN)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run it2flc_controller controller``: exit code 0 on
    Ctrl-C/SIGTERM, 2 on a bad parameter (see :mod:`pneu_util.lifecycle`)."""
    return run_nodes('controller', lambda: [ControllerNode()], (FuzzyError,), args)


if __name__ == '__main__':
    raise SystemExit(main())
