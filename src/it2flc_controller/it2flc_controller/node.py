"""``controller``: the PD-like IT2-FLC (or T1-FLC, or PID; each with an optional integral) as
a ROS 2 node.

Subscribes ``state`` (pneu_msgs/ActuatorState, sensor QoS) and ``setpoint``
(pneu_msgs/PositionSetpoint, reliable; its feed-forward velocity is not used); publishes
``valve_command`` once per received state, stamped with that state's stamp, and
``controller_state`` (diagnostics). Every field of the ``ControllerConfig`` is a ROS parameter
of the same name; a change (also ``set_parameters_atomically``) is validated as a whole and
applied between two control steps, or refused with the reason. ``gains_locked`` (read-only)
refuses every change of a config field. A bad state, a stale one, no setpoint or a non-finite
command give 0 V (the closed valve) with a throttled warning and ``controller_state.safe_reason``;
a watchdog commands 0 V while states stop coming.

The decisions are :class:`~it2flc_controller.supervisor.LoopSupervisor`'s, the parameters'
specs, the diagnostics' values and the log lines :mod:`~it2flc_controller.interface`'s (no ROS
there); this shell turns messages and parameters into their calls, their results into messages.
About 180 lines, not 150: six callbacks and the two published messages, each a few lines.
"""

from __future__ import annotations

import math
import time
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data

from pneu_msgs.msg import ActuatorState, ControllerState, PositionSetpoint, ValveCommand
from pneu_util.lifecycle import quiet_after_shutdown, run_nodes
from pneu_util.params import descriptor
from pneu_util.stamps import stamp_ns

from . import interface
from .errors import FuzzyError
from .interface import ParamSpec
from .supervisor import LoopSupervisor, SafeReason, SharedTopics

__all__ = ['ControllerNode', 'main']


class ControllerNode(Node):
    """ROS shell of :class:`~it2flc_controller.supervisor.LoopSupervisor`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('controller', **kwargs)
        locked = bool(self._declare('gains_locked', interface.GAINS_LOCKED))
        ctype = self._declare('controller_type', interface.CONTROLLER_TYPE)
        specs = interface.declared_params(ctype)  # the gains' defaults depend on the type
        for name, spec in specs.items():
            self._declare(name, spec)
        names = ['controller_type', *specs]
        config, limits = interface.split_values({n: p.value for n, p in zip(
            names, self.get_parameters(names))})
        self._cmd_pub = self.create_publisher(ValveCommand, 'valve_command', 10)
        self._diag_pub = self.create_publisher(ControllerState, 'controller_state', 10)
        self.create_subscription(ActuatorState, 'state', self._on_state, qos_profile_sensor_data)
        self.create_subscription(PositionSetpoint, 'setpoint', self._on_setpoint,
                                 QoSProfile(depth=10))
        self._warnings = interface.StopWarnings()
        self._cmd = ValveCommand()
        self._diag = ControllerState()
        self._loop = LoopSupervisor(config, limits, self.get_clock().now().nanoseconds,
                                    gains_locked=locked)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_timer(limits['stale_timeout_s'], self._on_stale_timer)
        self._sp_topic = self.resolve_topic_name('setpoint')
        self._shared = SharedTopics(self.get_fully_qualified_name())
        self.create_timer(1.0, self._on_graph_timer, clock=Clock(clock_type=ClockType.STEADY_TIME))
        for line in interface.startup_lines(config, locked):
            self.get_logger().info(line)

    def _declare(self, name: str, spec: ParamSpec) -> Any:
        """Declare the parameter ``name`` of ``spec`` (its descriptor); its value."""
        desc = descriptor(spec.description, spec.float_range, read_only=spec.read_only)
        return self.declare_parameter(name, spec.default, desc).value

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
            self.get_logger().warn(interface.refused_setpoint_line(
                msg.position, self._loop.limits['max_abs_position_m'], had_one,
                self.refused_setpoints), throttle_duration_sec=1.0)

    @quiet_after_shutdown
    def _on_state(self, msg: ActuatorState) -> None:
        t_ns = stamp_ns(msg.header.stamp)
        res = self._loop.on_state(t_ns, self.get_clock().now().nanoseconds, msg.position,
                                  msg.velocity, msg.pressure_1, msg.pressure_2,
                                  bool(msg.status & ActuatorState.STATUS_RESET))
        if res.note == SafeReason.PLANT_RESET:
            self.get_logger().info(interface.PLANT_RESET_LINE)
        elif res.note == SafeReason.CLOCK_JUMP:
            self.get_logger().warn(interface.clock_jump_line(res, t_ns),
                                   throttle_duration_sec=1.0)
        if res.output is None:
            self._publish_safe(msg.header, res.reason, msg.position)
            return
        assert self._loop.setpoint is not None  # a step has a setpoint
        self._publish(msg.header, res.output.command, interface.step_diagnostics(
            self._loop.setpoint, msg.position, res.output, res.note, self.fault_count,
            self.refused_setpoints))

    def _publish_safe(self, header: Any, reason: SafeReason, position: float = math.nan) -> None:
        """Command 0 V (closed valve) and say why (the stop is already counted)."""
        line = self._warnings.line(reason, time.monotonic(), self.fault_count)
        if line is not None:
            self.get_logger().warn(line)
        self._publish(header, 0.0, interface.stop_diagnostics(
            self._loop.setpoint, position, reason, self.fault_count, self.refused_setpoints))

    def _publish(self, header: Any, voltage: float, diag: dict[str, Any]) -> None:
        """The valve command ``voltage`` [V] and the diagnostics of field values ``diag``."""
        self._cmd.header = header
        self._cmd.voltage = voltage
        self._cmd_pub.publish(self._cmd)
        d = self._diag
        d.header = header
        for name, value in diag.items():
            setattr(d, name, value)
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
    Ctrl-C/SIGTERM, 2 on a bad parameter, a wrong type (``-p kp:=abc``) or a value outside its
    descriptor's range included (see :mod:`pneu_util.lifecycle`)."""
    return run_nodes('controller', lambda: [ControllerNode()], (FuzzyError,), args)


if __name__ == '__main__':
    raise SystemExit(main())
