"""``plant_sim``: the simulated pneumatic axis as a ROS 2 node (a thin shell over the core).

Publishes ``state`` (pneu_msgs/ActuatorState), takes ``valve_command`` (pneu_msgs/ValveCommand)
and serves ``~/reset`` (pneu_msgs/Reset). The decisions live in :mod:`pneu_plant_sim.driver`
(no ROS): the parameters (:class:`~.driver.SimConfig`), and what each callback does
(:class:`~.driver.SimLoop`: the axis and its watchdog, the lockstep clock, the latency
statistics, the log lines, the message fields); this node turns messages, parameters and timers
into its calls. Clock modes, the watchdog rule and the status flags: package README, "Node and
driver contract".
"""

from __future__ import annotations

import time
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock as ClockMsg

from pneu_msgs.msg import ActuatorState, ValveCommand
from pneu_msgs.srv import Reset
from pneu_util.lifecycle import quiet_after_shutdown, run_nodes
from pneu_util.params import descriptor
from pneu_util.stamps import stamp_msg, stamp_ns

from .driver import LOCKSTEP_TICK_S, SimConfig, SimLoop, parameter_table, reports
from .errors import PlantError

_NAMES = [name for name, *_ in parameter_table()]


class PlantSimNode(Node):
    """ROS shell of :class:`~pneu_plant_sim.driver.SimLoop`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('plant_sim', **kwargs)
        for name, default, rng, text in parameter_table():
            self.declare_parameter(name, default, descriptor(text, rng, default))
        cfg = SimConfig.from_values(self._values())
        self._loop = SimLoop(cfg, time.monotonic, lambda: self.get_clock().now().nanoseconds)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._state_pub = self.create_publisher(ActuatorState, 'state', 10)
        self._cmd_sub = self.create_subscription(ValveCommand, 'valve_command',
                                                 self._on_command, qos_profile_sensor_data)
        if cfg.reset_service:  # a real driver has none (the tuner then runs reset-free)
            self.create_service(Reset, '~/reset', self._on_reset)
        self._msg = ActuatorState()
        self._msg.header.frame_id = str(cfg.frame_id)
        self._clock_msg = ClockMsg()
        if cfg.lockstep:
            self._clock_pub = self.create_publisher(ClockMsg, '/clock', QoSProfile(depth=10))
            self.create_timer(LOCKSTEP_TICK_S, self._on_lockstep_timer,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
            self._publish()
        else:
            self.create_timer(cfg.dt_s, self._on_realtime_timer)
        self.get_logger().info(reports.startup_line(cfg))

    def _values(self, changes: list[Parameter] | None = None) -> dict[str, Any]:
        values = {p.name: p.value for p in self.get_parameters(_NAMES)}
        return {**values, **{p.name: p.value for p in changes or []}}

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        reason = self._loop.reconfigure(self._values(params))
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    @quiet_after_shutdown
    def _on_command(self, msg: ValveCommand) -> None:
        answer = self._loop.command(msg.voltage, stamp_ns(msg.header.stamp))
        if answer.refused is not None:
            self.get_logger().warn(answer.refused, throttle_duration_sec=1.0)
        if answer.closed:
            self.get_logger().info(reports.LOCKSTEP_CLOSED)
        if answer.step:
            time.sleep(self._loop.pace())
            self._advance()

    def _advance(self, *, uncommanded: bool = False) -> None:
        notes = self._loop.step(self._cmd_sub.get_publisher_count(), uncommanded=uncommanded)
        if notes.watchdog is not None:
            self.get_logger().warn(notes.watchdog, throttle_duration_sec=1.0)
        if notes.conflict:
            topic = self._cmd_sub.topic_name
            names = [f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                     for i in self.get_publishers_info_by_topic(topic)]
            self.get_logger().error(self._loop.report_conflict(topic, names))
        elif notes.resumed:
            self.get_logger().info(reports.RESUMED)
        self._publish()

    def _publish(self) -> None:
        out, m = self._loop.sample(), self._msg
        m.header.stamp = stamp = stamp_msg(out.stamp_ns)
        if out.clock:
            self._clock_msg.clock = stamp
            self._clock_pub.publish(self._clock_msg)
        for name, value in out.fields.items():
            setattr(m, name, value)
        self._state_pub.publish(m)
        self._loop.published(out.stamp_ns)

    @quiet_after_shutdown
    def _on_realtime_timer(self) -> None:
        self._advance()
        report = self._loop.realtime_tick()
        if report is not None:
            self.get_logger().info(report)

    @quiet_after_shutdown
    def _on_lockstep_timer(self) -> None:
        """Lockstep: time out a silent commander; while the loop is open, free-run."""
        run = self._loop.lockstep_tick(self._cmd_sub.get_publisher_count() > 0)
        if run.timeout is not None:
            self.get_logger().error(run.timeout, throttle_duration_sec=1.0)
        if run.opened is not None:
            self.get_logger().warn(run.opened)
        for _ in range(run.steps):
            self._advance(uncommanded=True)

    def on_shutdown(self) -> None:
        """On the way out: leave the valve closed (0 V) and advance no more (the driver
        contract: a real driver commands its valve to 0 V here)."""
        self._loop.axis.watchdog.close()
        self.get_logger().info('shutting down: valve closed (0 V)')

    def _on_reset(self, request: Reset.Request, response: Reset.Response) -> Reset.Response:
        first_ns, response.message = self._loop.reset()
        if self._loop.lockstep is not None:
            self._publish()  # the reset state, one period later: see SimAxis.reset
        response.success = True
        response.first_stamp = stamp_msg(first_ns)
        self.get_logger().info(response.message)
        return response


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run pneu_plant_sim plant_sim``: exit code 0 on Ctrl-C/SIGTERM,
    2 on a bad parameter (see :mod:`pneu_util.lifecycle`)."""
    return run_nodes('plant_sim', lambda: [PlantSimNode()], (PlantError,), args)


if __name__ == '__main__':
    raise SystemExit(main())


__all__ = ['PlantSimNode', 'main']
