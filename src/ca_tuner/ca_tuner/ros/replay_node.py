"""``replay_bag BAG``: publish a bag's recorded setpoints (or states) into a live graph.

The ROS shell of the command line :mod:`ca_tuner.cli.replay_bag` (options, the plan read from
the bag, exit codes, output lines) and of the replay's
:class:`~ca_tuner.bags.replay.ReplayCursor` (timing: the recorded gaps divided by the rate
factor, on the steady wall clock; the ROS parameter ``rate`` may change while replaying). It
publishes on the relative topics ``setpoint`` / ``state`` (``-r __ns:=/axis1`` replays into
axis 1) and, only with the read-only parameter ``publish_commands``, the recorded valve commands
on ``valve_command``: without it the node has no ``valve_command`` publisher at all. Header
stamps are rewritten with the node's clock at publish time unless ``--keep-stamps``; messages
are converted exactly (CDR into the generated ``pneu_msgs`` types). QoS: ``setpoint`` and
``valve_command`` reliable, volatile, depth 10; ``state`` sensor data. Before the first message
the node waits up to ``--wait-subscribers`` seconds for a subscriber on every replayed topic.
About 190 lines, not 150: :func:`main` wires the options, the bag, rclpy's start-up and shutdown
and turns each error into its exit code, all ROS-side.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from rclpy.utilities import remove_ros_args

from ca_tuner.bags.replay import COMMAND_TOPIC, ReplayCursor, rate_reason, replayed_items
from ca_tuner.cli import replay_bag as cli
from ca_tuner.errors import TunerError
from pneu_msgs.msg import ActuatorState, PositionSetpoint, ValveCommand
from pneu_util.lifecycle import TeardownGuard, init

MSG_TYPES: dict[str, Any] = {'setpoint': PositionSetpoint, 'state': ActuatorState,
                             COMMAND_TOPIC: ValveCommand}
SPIN_MAX_NS = 100_000_000  # longest wait inside the executor [ns]
SLEEP_BELOW_NS = 2_000_000  # closer than this to a due time, sleep instead of spinning [ns]
SPIN_EVERY_NS = 50_000_000  # serve parameter requests at least this often in a burst [ns]

#: one message to publish: (record time [ns], relative topic, generated message)
Item = tuple[int, str, Any]


class ReplayNode(Node):
    """Publishes a replay plan (``(record time [ns], relative topic, generated message)`` in
    publishing order, one pass ``duration_ns`` [ns] long) at the rate of the parameter
    ``rate`` (default ``rate``); ``loop``, ``keep_stamps`` and the default of the read-only
    parameter ``publish_commands`` as the options of the same names. Raises ``BagError`` when
    ``publish_commands`` is true and the plan has no valve command (``bag_namespace`` names
    the bag's namespace in the message)."""

    def __init__(self, plan: list[Item], duration_ns: int, *, rate: float = 1.0,
                 loop: bool = False, keep_stamps: bool = False, publish_commands: bool = False,
                 bag_namespace: str = '') -> None:
        super().__init__('replay_bag')
        self.publish_commands = bool(self.declare_parameter(
            'publish_commands', bool(publish_commands), ParameterDescriptor(
                description='also publish the recorded valve_command messages: they drive the '
                            'valve of any axis listening (fixed at start)',
                read_only=True)).value)
        self.cursor = ReplayCursor(replayed_items(plan, self.publish_commands,
                                                  where=bag_namespace), duration_ns, loop=loop)
        topic = self.resolve_topic_name(COMMAND_TOPIC)
        if (note := cli.commands_note(plan, self.publish_commands, topic)) is not None:
            log = self.get_logger()
            (log.warning if self.publish_commands else log.info)(note)
        self.keep_stamps = keep_stamps
        self.add_on_set_parameters_callback(self._check_params)
        self.add_post_set_parameters_callback(self._apply_params)
        self.declare_parameter('rate', float(rate), ParameterDescriptor(
            description='replay speed factor [-] (2.0: twice as fast); changes apply at once',
            dynamic_typing=True))
        self.rate = float(self.get_parameter('rate').value)
        qos = {'setpoint': QoSProfile(depth=10), 'state': qos_profile_sensor_data,
               COMMAND_TOPIC: QoSProfile(depth=10)}
        self.pubs = {name: self.create_publisher(MSG_TYPES[name], name, qos[name])
                     for name in self.cursor.published}

    def _check_params(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            reason = rate_reason(param.value) if param.name == 'rate' else None
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_params(self, params: list[Parameter]) -> None:
        for param in params:
            if param.name == 'rate':
                self.rate = float(param.value)
                self.cursor.set_rate(self.rate, time.monotonic_ns())

    def wait_for_subscribers(self, executor: SingleThreadedExecutor, timeout_s: float,
                             stop: Callable[[], bool] = lambda: False) -> list[str]:
        """Spin until every topic has a subscriber, ``timeout_s`` passed or ``stop()``;
        returns the topics still without one."""
        deadline = time.monotonic() + timeout_s
        while True:
            missing = [p.topic_name for p in self.pubs.values() if p.get_subscription_count() == 0]
            if not missing or time.monotonic() >= deadline or not rclpy.ok() or stop():
                return missing
            executor.spin_once(timeout_sec=0.02)

    def run(self, executor: SingleThreadedExecutor, stop: Callable[[], bool] = lambda: False
            ) -> None:
        """Publish the plan (forever with ``loop``), serving parameter requests meanwhile,
        until done or ``stop()``."""
        cursor = self.cursor
        cursor.start(self.rate, time.monotonic_ns())
        last_spin = time.monotonic_ns()
        while rclpy.ok() and not stop():
            now = time.monotonic_ns()
            wait = cursor.wait_ns(now)
            if wait is None:
                break
            if wait > SLEEP_BELOW_NS:
                executor.spin_once(timeout_sec=min(wait - SLEEP_BELOW_NS // 2, SPIN_MAX_NS) * 1e-9)
                last_spin = time.monotonic_ns()
            elif wait > 0:
                time.sleep(wait * 1e-9)
            else:
                topic, msg = cursor.take()
                if not self.keep_stamps:
                    msg.header.stamp = self.get_clock().now().to_msg()
                self.pubs[topic].publish(msg)
                if now - last_spin > SPIN_EVERY_NS:
                    executor.spin_once(timeout_sec=0.0)
                    last_spin = time.monotonic_ns()
        if 'setpoint' in self.pubs and not stop():  # reliable: let the last ones arrive
            self.pubs['setpoint'].wait_for_all_acked(Duration(seconds=2.0))


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``replay_bag``; returns the exit code (0 replayed, 1 bad bag, 2 bad arguments)."""
    full = [cli.PROG, *(sys.argv[1:] if argv is None else argv)]
    try:
        args = cli.build_parser().parse_args(remove_ros_args(full)[1:])
    except SystemExit as exc:  # argparse: 0 for --help, 2 for bad arguments
        return int(exc.code or 0)
    try:  # the plan of the bag, in the generated message types
        cdr, duration_ns, bag_namespace = cli.read_plan(args)
        plan = [(due, topic, deserialize_message(data, MSG_TYPES[topic]))
                for due, topic, data in cdr]
    except TunerError as err:
        print(cli.error_line(args.bag, err), file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0
    stop = init(full)  # Ctrl-C/SIGTERM: the replay stops between two messages, exit code 0
    node = None
    code = 0
    start = time.monotonic()
    try:
        node = ReplayNode(plan, duration_ns, rate=args.rate, loop=args.loop,
                          keep_stamps=args.keep_stamps, publish_commands=args.publish_commands,
                          bag_namespace=bag_namespace)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        missing = node.wait_for_subscribers(executor, args.wait_subscribers,
                                            stop=lambda: stop.requested)
        if missing and args.wait_subscribers > 0:
            node.get_logger().warning(
                f'no subscriber on {missing} after {args.wait_subscribers} s: replaying anyway')
        start = time.monotonic()
        node.run(executor, stop=lambda: stop.requested)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterException as err:  # e.g. -p rate:=0
        print(cli.error_line('parameter', err), file=sys.stderr)
        code = 2
    except TunerError as err:  # publish_commands asked of a bag without commands
        print(cli.error_line(args.bag, err), file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            cur = node.cursor
            print(cli.summary_line(cur.published, cur.passes, cur.loop, args.bag,
                                   time.monotonic() - start, node.rate), flush=True)
        with TeardownGuard(cli.PROG, code):  # bounded (pneu_util.lifecycle)
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
            stop.restore()
    return code


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
