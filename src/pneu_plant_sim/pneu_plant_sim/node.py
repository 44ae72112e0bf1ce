"""``plant_sim``: the simulated pneumatic axis as a ROS 2 node (a thin shell over the core).

Publishes ``state`` (pneu_msgs/ActuatorState), takes ``valve_command`` (pneu_msgs/ValveCommand)
and serves ``~/reset`` (pneu_msgs/Reset). The decisions live in :mod:`pneu_plant_sim.driver`
(no ROS): the parameters (:class:`~.driver.SimConfig`), the axis and its watchdog
(:class:`~.driver.SimAxis`), the lockstep clock (:class:`~.driver.Lockstep`), the latency
statistics (:class:`~.driver.LatencyStats`) and the log lines (:mod:`~.driver.reports`); this
node turns messages, parameters and timers into their calls. Clock modes, the watchdog rule and
the status flags: package README, "Node and driver contract".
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

from .driver import (
    LOCKSTEP_TICK_S,
    LatencyStats,
    Lockstep,
    SimAxis,
    SimConfig,
    parameter_table,
    reports,
)
from .errors import PlantError
from .model import P1, P2, XV, V, X

_NAMES = [name for name, *_ in parameter_table()]
#: ``Sample`` flag -> its ``ActuatorState.status`` bit
_STATUS_BITS = (('watchdog', ActuatorState.STATUS_WATCHDOG),
                ('refused', ActuatorState.STATUS_COMMAND_REFUSED),
                ('end_stop', ActuatorState.STATUS_END_STOP),
                ('reset', ActuatorState.STATUS_RESET),
                ('uncommanded', ActuatorState.STATUS_UNCOMMANDED),
                ('commanders', ActuatorState.STATUS_COMMANDERS))


class PlantSimNode(Node):
    """ROS shell of :class:`~pneu_plant_sim.driver.SimAxis`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('plant_sim', **kwargs)
        for name, default, rng, text in parameter_table():
            self.declare_parameter(name, default, descriptor(text, rng, default))
        cfg = SimConfig.from_values(self._values())
        self._axis = SimAxis(cfg)
        self._lockstep = Lockstep(cfg.dt_s, cfg.lockstep_timeout_s, cfg.lockstep_max_rtf,
                                  time.monotonic()) if cfg.lockstep else None
        self._latency = LatencyStats(self.get_clock().now().nanoseconds)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._state_pub = self.create_publisher(ActuatorState, 'state', 10)
        self._cmd_sub = self.create_subscription(ValveCommand, 'valve_command',
                                                 self._on_command, qos_profile_sensor_data)
        if cfg.reset_service:  # a real driver has none (the tuner then runs reset-free)
            self.create_service(Reset, '~/reset', self._on_reset)
        self._msg = ActuatorState()
        self._conflicts = reports.ConflictReport()
        self._msg.header.frame_id = str(cfg.frame_id)
        self._clock_msg, self._next_clock_ns = ClockMsg(), 0
        if self._lockstep is not None:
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
        try:
            cfg = self._axis.config.changed(self._values(params))
        except PlantError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self._axis.reconfigure(cfg)
        if self._lockstep is not None:
            self._lockstep.configure(cfg.lockstep_timeout_s, cfg.lockstep_max_rtf)
        return SetParametersResult(successful=True)

    def _clock_ns(self) -> int:
        """The sim's clock: sim time in lockstep, the node's (wall) clock in real time."""
        if self._lockstep is not None:
            return self._axis.t_ns
        return self.get_clock().now().nanoseconds

    @quiet_after_shutdown
    def _on_command(self, msg: ValveCommand) -> None:
        stamp = stamp_ns(msg.header.stamp)
        if not self._axis.watchdog.offer(msg.voltage, self._clock_ns(), stamp):
            u_max = self._axis.config.params.u_max
            self.get_logger().warn(reports.refused_line(msg.voltage, u_max),
                                   throttle_duration_sec=1.0)
        if self._lockstep is not None:
            was_locked = self._lockstep.locked
            if self._lockstep.answers(stamp, self._axis.t_ns):
                if not was_locked:
                    self.get_logger().info(reports.LOCKSTEP_CLOSED)
                time.sleep(self._lockstep.pace(time.monotonic(), self._axis.t_ns))
                self._advance()
        elif self._axis.config.latency_report_period_s > 0.0:
            self._latency.command(stamp, self.get_clock().now().nanoseconds)

    def _advance(self) -> None:
        self._axis.step(self._clock_ns(), self._cmd_sub.get_publisher_count())
        cfg, guard = self._axis.config, self._axis.commanders
        if self._axis.watchdog.just_tripped():
            self.get_logger().warn(reports.watchdog_line(cfg.watchdog_s),
                                   throttle_duration_sec=1.0)
        if self._conflicts.due(blocked=guard.blocked, publishers=guard.publishers,
                               new_conflict=guard.just_conflicted(), now_s=time.monotonic()):
            topic = self._cmd_sub.topic_name
            names = [f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                     for i in self.get_publishers_info_by_topic(topic)]
            self._conflicts.reported(names, time.monotonic())
            self.get_logger().error(reports.conflict_line(guard, topic, names,
                                                          cfg.commander_quiet_s))
        elif self._axis.resumed:
            self.get_logger().info(reports.RESUMED)
        self._publish()

    def _publish(self) -> None:
        s, m, cfg = self._axis.sample(), self._msg, self._axis.config
        if self._lockstep is not None:
            stamp = stamp_msg(self._axis.t_ns)
            if self._axis.t_ns >= self._next_clock_ns:
                self._clock_msg.clock = stamp
                self._clock_pub.publish(self._clock_msg)
                self._next_clock_ns = self._axis.t_ns + round(cfg.clock_period_s * 1e9)
        else:
            stamp = self.get_clock().now().to_msg()
        m.header.stamp = stamp
        m.position, m.velocity = float(s.state[X]), float(s.state[V])
        m.pressure_1, m.pressure_2 = float(s.state[P1]), float(s.state[P2])
        m.spool_position, m.supply_pressure = float(s.state[XV]), s.supply_pressure
        m.disturbance_force = s.disturbance_force
        m.status = sum(bit for flag, bit in _STATUS_BITS if getattr(s, flag))
        m.sequence = s.sequence
        self._state_pub.publish(m)
        self._latency.published(stamp_ns(stamp))
        if self._lockstep is not None:
            self._lockstep.published(time.monotonic())

    @quiet_after_shutdown
    def _on_realtime_timer(self) -> None:
        self._advance()
        period_ns = round(self._axis.config.latency_report_period_s * 1e9)
        if period_ns:
            self._latency.tick()
            now = self.get_clock().now().nanoseconds
            if self._latency.due(now, period_ns):
                self.get_logger().info(self._latency.report(now).text())

    @quiet_after_shutdown
    def _on_lockstep_timer(self) -> None:
        """Lockstep: time out a silent commander; while the loop is open, free-run."""
        assert self._lockstep is not None
        tick = self._lockstep.tick(time.monotonic(), self._cmd_sub.get_publisher_count() > 0)
        if tick.timed_out:
            self.get_logger().error(reports.lockstep_timeout_line(
                self._axis.t_ns, self._lockstep.timeout_s, self._lockstep.timeouts),
                throttle_duration_sec=1.0)
        if tick.opened is not None:
            self.get_logger().warn(reports.lockstep_open_line(tick.opened))
        for _ in range(tick.steps):
            self._axis.uncommanded = True
            self._advance()

    def on_shutdown(self) -> None:
        """On the way out: leave the valve closed (0 V) and advance no more (the driver
        contract: a real driver commands its valve to 0 V here)."""
        self._axis.watchdog.close()
        self.get_logger().info('shutting down: valve closed (0 V)')

    def _on_reset(self, request: Reset.Request, response: Reset.Response) -> Reset.Response:
        first_ns = self._axis.reset(self._clock_ns())
        if self._lockstep is not None:
            self._publish()  # the reset state, one period later: see SimAxis.reset
        response.success = True
        response.first_stamp = stamp_msg(first_ns)
        response.message = reports.reset_message(self._axis.config, first_ns,
                                                 self._axis.episode)
        self.get_logger().info(response.message)
        return response


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run pneu_plant_sim plant_sim``: exit code 0 on Ctrl-C/SIGTERM,
    2 on a bad parameter (see :mod:`pneu_util.lifecycle`)."""
    return run_nodes('plant_sim', lambda: [PlantSimNode()], (PlantError,), args)


if __name__ == '__main__':
    raise SystemExit(main())


__all__ = ['PlantSimNode', 'main']
