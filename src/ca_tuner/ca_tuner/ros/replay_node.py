"""``replay_bag BAG``: publish a bag's recorded setpoints (or states) into a live graph.

The node reads the episode topics of one namespace of a rosbag2 bag (``--namespace``, see
:func:`~ca_tuner.bags.io.read_messages`) and publishes the recorded setpoints (default), states or
both on its relative topics ``setpoint`` / ``state``, so ``--ros-args -r __ns:=/axis1`` replays
into axis 1 and ``-r setpoint:=...`` remaps.

Timing follows :mod:`ca_tuner.bags.replay`: the gaps of the recorded log times divided by the
rate factor (``--rate``, also the ROS parameter ``rate``, which may be changed while
replaying), measured on the steady wall clock.

Valve commands: the recorded ``valve_command`` messages are published only when asked, with the
read-only parameter ``publish_commands`` (default false; ``--publish-commands`` sets its
default), on the relative topic ``valve_command``: they open the valve of whatever axis listens
there. Without it the node has no ``valve_command`` publisher at all, so a replay beside a live
axis never commands its valve (it logs how many recorded commands it leaves out); asked for,
a bag without commands is an error (exit code 1). The rule is
:func:`~ca_tuner.bags.replay.replayed_items`.

Header stamps are rewritten with the node's clock at publish time (ROS time, or sim time with
``use_sim_time``), so a controller sees fresh setpoints and states; ``--keep-stamps`` keeps the
recorded stamps. Messages are converted exactly: the rosbags object is serialized to CDR and
deserialized into the generated ``pneu_msgs`` type.

QoS: ``setpoint`` and ``valve_command`` reliable, volatile, depth 10 (as the controller
subscribes and publishes); ``state`` sensor data (best effort). Before the first message the
node waits up to ``--wait-subscribers`` seconds until every replayed topic has a subscriber, so
that the first setpoint is not lost; after that it warns and replays anyway.

Exit codes: 0 replayed (or stopped with Ctrl-C), 1 bad bag, nothing to replay, or
``publish_commands`` with no recorded command (one line ``replay_bag: error: <bag>: <reason>``
on stderr), 2 bad arguments or parameters.
"""

from __future__ import annotations

import argparse
import math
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

from ca_tuner.bags.io import TOPIC_TYPES, pneu_typestore, read_messages
from ca_tuner.bags.replay import (
    COMMAND_TOPIC,
    TOPIC_CHOICES,
    ReplayClock,
    check_rate,
    replay_plan,
    replayed_items,
)
from ca_tuner.errors import TunerError
from pneu_msgs.msg import ActuatorState, PositionSetpoint, ValveCommand
from pneu_util.lifecycle import init

PROG = 'replay_bag'
MSG_TYPES: dict[str, Any] = {'setpoint': PositionSetpoint, 'state': ActuatorState,
                             COMMAND_TOPIC: ValveCommand}
SPIN_MAX_NS = 100_000_000  # longest wait inside the executor [ns]
SLEEP_BELOW_NS = 2_000_000  # closer than this to a due time, sleep instead of spinning [ns]
SPIN_EVERY_NS = 50_000_000  # serve parameter requests at least this often in a burst [ns]

#: one message to publish: (record time [ns], relative topic, generated message)
Item = tuple[int, str, Any]


class ReplayNode(Node):
    """Publishes a replay plan at the rate of the parameter ``rate``.

    Parameters
    ----------
    plan : list of (int, str, message)
        Record time [ns], relative topic and generated message, in publishing order; its
        valve commands are published only with the parameter ``publish_commands``
        (:func:`~ca_tuner.bags.replay.replayed_items`).
    duration_ns : int
        Record time of one pass [ns]; a looped replay starts its next pass there.
    rate : float
        Default of the parameter ``rate`` [-].
    loop : bool
        Replay until stopped.
    keep_stamps : bool
        Keep the recorded header stamps instead of restamping.
    publish_commands : bool
        Default of the read-only parameter ``publish_commands``.
    bag_namespace : str
        Namespace of the bag's topics (for the error of a bag without commands).

    Raises
    ------
    BagError
        ``publish_commands`` is true and ``plan`` has no valve command.
    """

    def __init__(self, plan: list[Item], duration_ns: int, *, rate: float = 1.0,
                 loop: bool = False, keep_stamps: bool = False, publish_commands: bool = False,
                 bag_namespace: str = '') -> None:
        super().__init__('replay_bag')
        self.publish_commands = bool(self.declare_parameter(
            'publish_commands', bool(publish_commands), ParameterDescriptor(
                description='also publish the recorded valve_command messages: they drive the '
                            'valve of any axis listening (fixed at start)',
                read_only=True)).value)
        self.plan = replayed_items(plan, self.publish_commands, where=bag_namespace)
        n_commands = sum(topic == COMMAND_TOPIC for _, topic, _ in plan)
        if self.publish_commands:
            self.get_logger().warning(
                f'publish_commands is true: publishing {n_commands} recorded valve command(s) '
                f'on {self.resolve_topic_name(COMMAND_TOPIC)}; they drive the valve of any '
                f'axis listening there')
        elif n_commands:
            self.get_logger().info(
                f'not publishing the {n_commands} recorded valve command(s) of the bag '
                f'(publish_commands is false)')
        self.duration_ns = duration_ns
        self.loop = loop
        self.keep_stamps = keep_stamps
        self.clock: ReplayClock | None = None
        self.published = {name: 0 for name in dict.fromkeys(topic for _, topic, _ in self.plan)}
        self.passes = 0
        self.add_on_set_parameters_callback(self._check_params)
        self.add_post_set_parameters_callback(self._apply_params)
        self.declare_parameter('rate', float(rate), ParameterDescriptor(
            description='replay speed factor [-] (2.0: twice as fast); changes apply at once',
            dynamic_typing=True))
        self.rate = float(self.get_parameter('rate').value)
        qos = {'setpoint': QoSProfile(depth=10), 'state': qos_profile_sensor_data,
               COMMAND_TOPIC: QoSProfile(depth=10)}
        self.pubs = {name: self.create_publisher(MSG_TYPES[name], name, qos[name])
                     for name in self.published}

    def _check_params(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name == 'rate':
                try:
                    if isinstance(param.value, bool) or not isinstance(param.value, int | float):
                        raise TunerError(f'rate must be a number, got {param.value!r}')
                    check_rate(param.value)
                except TunerError as err:
                    return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_params(self, params: list[Parameter]) -> None:
        for param in params:
            if param.name == 'rate':
                self.rate = float(param.value)
                if self.clock is not None:
                    self.clock.set_rate(self.rate, time.monotonic_ns())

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
        self.clock = ReplayClock(self.rate, time.monotonic_ns())
        k, last_spin = 0, time.monotonic_ns()
        while rclpy.ok() and not stop():
            if k == len(self.plan):
                self.passes += 1
                if not self.loop:
                    break
                k = 0
            due, topic, msg = self.plan[k]
            now = time.monotonic_ns()
            wait = self.clock.wall_ns(self.passes * self.duration_ns + due) - now
            if wait > SLEEP_BELOW_NS:
                executor.spin_once(timeout_sec=min(wait - SLEEP_BELOW_NS // 2, SPIN_MAX_NS) * 1e-9)
                last_spin = time.monotonic_ns()
            elif wait > 0:
                time.sleep(wait * 1e-9)
            else:
                if not self.keep_stamps:
                    msg.header.stamp = self.get_clock().now().to_msg()
                self.pubs[topic].publish(msg)
                self.published[topic] += 1
                k += 1
                if now - last_spin > SPIN_EVERY_NS:
                    executor.spin_once(timeout_sec=0.0)
                    last_spin = time.monotonic_ns()
        if 'setpoint' in self.pubs and not stop():  # reliable: let the last ones arrive
            self.pubs['setpoint'].wait_for_all_acked(Duration(seconds=2.0))


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f'must be a time >= 0 s, got {text!r}')
    return value


def _rate(text: str) -> float:
    try:
        return check_rate(text)
    except TunerError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``replay_bag`` (without the ``--ros-args``)."""
    parser = argparse.ArgumentParser(
        prog=PROG, description="Publish a bag's recorded setpoints or states with their timing.",
        epilog='ROS arguments follow --ros-args, e.g. --ros-args -r __ns:=/axis1 -p rate:=2.0 '
               '-p publish_commands:=true. Exit codes: 0 replayed, 1 bad bag, 2 bad arguments.')
    parser.add_argument('bag', metavar='BAG', help='rosbag2 bag directory (mcap or sqlite3)')
    parser.add_argument('--topics', choices=sorted(TOPIC_CHOICES), default='setpoint',
                        help='what to replay (default: setpoint)')
    parser.add_argument('--rate', type=_rate, default=1.0, metavar='FACTOR',
                        help='speed factor, default of the parameter rate (default 1.0)')
    parser.add_argument('--namespace', metavar='NS', default=None,
                        help="namespace of the bag's topics to read (default: the only one)")
    parser.add_argument('--loop', action='store_true', help='replay until stopped')
    parser.add_argument('--start-offset', type=_non_negative, default=0.0, metavar='S',
                        help='skip the first S seconds of the record (default 0)')
    parser.add_argument('--keep-stamps', action='store_true',
                        help='keep the recorded header stamps (default: restamp at publish)')
    parser.add_argument('--wait-subscribers', type=_non_negative, default=5.0, metavar='S',
                        help='wait up to S seconds for subscribers before starting (default 5)')
    parser.add_argument('--publish-commands', action='store_true',
                        help='also publish the recorded valve commands (they move a live axis); '
                             'default of the read-only parameter publish_commands (default: '
                             'not published)')
    return parser


def load_plan(args: argparse.Namespace) -> tuple[list[Item], int, str]:
    """Read the bag and convert its messages to the generated types (raises TunerError):
    the plan with the recorded valve commands (the node leaves them out unless asked), its
    duration [ns] and the bag's namespace."""
    store = pneu_typestore()
    bag = read_messages(args.bag, namespace=args.namespace, typestore=store)
    items, duration_ns = replay_plan(bag, args.topics, start_offset_s=args.start_offset,
                                     commands=True)
    if not any(it.topic != COMMAND_TOPIC for it in items):
        raise TunerError(f'nothing to replay after the offset of {args.start_offset!r} s')
    if args.loop and duration_ns <= 0:
        raise TunerError(f'--loop needs a record longer than 0 s after the offset of '
                         f'{args.start_offset!r} s')
    plan = [(it.due_ns, it.topic, deserialize_message(
        bytes(store.serialize_cdr(it.msg, TOPIC_TYPES[it.topic])), MSG_TYPES[it.topic]))
        for it in items]
    return plan, duration_ns, bag.namespace


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``replay_bag``; returns the exit code (0 replayed, 1 bad bag, 2 bad arguments)."""
    full = [PROG, *(sys.argv[1:] if argv is None else argv)]
    try:
        args = build_parser().parse_args(remove_ros_args(full)[1:])
    except SystemExit as exc:  # argparse: 0 for --help, 2 for bad arguments
        return int(exc.code or 0)
    try:
        plan, duration_ns, bag_namespace = load_plan(args)
    except TunerError as err:
        print(f"{PROG}: error: {args.bag}: {' '.join(str(err).split())}", file=sys.stderr)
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
        print(f"{PROG}: error: parameter: {' '.join(str(err).split())}", file=sys.stderr)
        code = 2
    except TunerError as err:  # publish_commands asked of a bag without commands
        print(f"{PROG}: error: {args.bag}: {' '.join(str(err).split())}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            counts = ', '.join(f'{name} {n}' for name, n in node.published.items())
            total = sum(node.published.values())
            done = 'done' if node.passes > 0 and not node.loop else 'stopped'
            print(f'{PROG}: {done}: published {total} message(s) ({counts}) from {args.bag} in '
                  f'{time.monotonic() - start:.3f} s wall (rate {node.rate:g}, '
                  f'{node.passes} full pass(es))', flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
        stop.restore()
    return code


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
