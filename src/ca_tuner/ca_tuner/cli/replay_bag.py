"""The command line of ``replay_bag BAG`` without ROS: options, the plan read from the bag, the
error and summary lines. The node and its ``main`` are :mod:`ca_tuner.ros.replay_node`.

``replay_bag`` reads the episode topics of one namespace of a rosbag2 bag (``--namespace``, see
:func:`~ca_tuner.bags.io.read_messages`) and publishes the recorded setpoints (default), states or
both (``--topics``), timed by :mod:`ca_tuner.bags.replay`: the gaps of the recorded log times
divided by ``--rate`` (the default of the ROS parameter ``rate``), from ``--start-offset``
seconds into the record, once or ``--loop``. ``--publish-commands`` sets the default of the
read-only parameter ``publish_commands`` (the recorded valve commands are published only with
it, :func:`~ca_tuner.bags.replay.replayed_items`); ``--keep-stamps`` keeps the recorded header
stamps; ``--wait-subscribers`` is how long [s] to wait for subscribers before the first message.

Exit codes: 0 replayed (or stopped with Ctrl-C), 1 bad bag, nothing to replay, or
``publish_commands`` with no recorded command (one line ``replay_bag: error: <bag>: <reason>``
on stderr, :func:`error_line`), 2 bad arguments or parameters.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping, Sequence
from typing import Any

from ca_tuner.bags.io import TOPIC_TYPES, pneu_typestore, read_messages
from ca_tuner.bags.replay import COMMAND_TOPIC, TOPIC_CHOICES, check_rate, replay_plan
from ca_tuner.errors import TunerError

__all__ = ['PROG', 'CdrItem', 'build_parser', 'commands_note', 'error_line', 'read_plan',
           'summary_line']

PROG = 'replay_bag'

#: one message of a plan: (record time [ns], relative topic, CDR-serialized message)
CdrItem = tuple[int, str, bytes]


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0.0):
        msg = f'must be a time >= 0 s, got {text!r}'
        raise argparse.ArgumentTypeError(msg)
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


def read_plan(args: argparse.Namespace) -> tuple[list[CdrItem], int, str]:
    """The replay plan of the bag the options ``args`` name, its messages CDR-serialized (the
    node turns them into the generated types): every item with the recorded valve commands
    (the node leaves them out unless asked), the duration of one pass [ns] and the bag's
    namespace.

    Raises
    ------
    TunerError
        The bag cannot be read (:class:`~ca_tuner.errors.BagError`), nothing but commands is
        left after ``--start-offset``, or ``--loop`` with a pass of 0 s.
    """
    store = pneu_typestore()
    bag = read_messages(args.bag, namespace=args.namespace, typestore=store)
    items, duration_ns = replay_plan(bag, args.topics, start_offset_s=args.start_offset,
                                     commands=True)
    if not any(it.topic != COMMAND_TOPIC for it in items):
        msg = f'nothing to replay after the offset of {args.start_offset!r} s'
        raise TunerError(msg)
    if args.loop and duration_ns <= 0:
        msg = (f'--loop needs a record longer than 0 s after the offset of '
               f'{args.start_offset!r} s')
        raise TunerError(msg)
    plan = [(it.due_ns, it.topic, bytes(store.serialize_cdr(it.msg, TOPIC_TYPES[it.topic])))
            for it in items]
    return plan, duration_ns, bag.namespace


def commands_note(plan: Sequence[tuple[int, str, Any]], publish_commands: bool, topic: str
                  ) -> str | None:
    """What the node says at start about the recorded valve commands of ``plan`` (a warning
    when it publishes them on ``topic``, an info when it leaves them out), None for a plan
    without commands that are not asked for."""
    n = sum(t == COMMAND_TOPIC for _, t, _ in plan)
    if publish_commands:
        return (f'publish_commands is true: publishing {n} recorded valve command(s) on '
                f'{topic}; they drive the valve of any axis listening there')
    if n:
        return (f'not publishing the {n} recorded valve command(s) of the bag '
                '(publish_commands is false)')
    return None


def error_line(what: str, err: BaseException) -> str:
    """The one error line ``replay_bag: error: <what>: <reason>`` (the reason on one line)."""
    return f"{PROG}: error: {what}: {' '.join(str(err).split())}"


def summary_line(published: Mapping[str, int], passes: int, loop: bool, bag: str,
                 wall_s: float, rate: float) -> str:
    """The last line of a replay: ``done`` after its one pass, else ``stopped``, with the
    messages ``published`` per topic in ``wall_s`` [s] at the last ``rate`` [-].

    >>> print(summary_line({'setpoint': 4}, 1, False, 'run', 0.3011, 2.0))
    ... # doctest: +NORMALIZE_WHITESPACE
    replay_bag: done: published 4 message(s) (setpoint 4) from run in 0.301 s wall
    (rate 2, 1 full pass(es))
    """
    counts = ', '.join(f'{name} {n}' for name, n in published.items())
    done = 'done' if passes > 0 and not loop else 'stopped'
    return (f'{PROG}: {done}: published {sum(published.values())} message(s) ({counts}) from '
            f'{bag} in {wall_s:.3f} s wall (rate {rate:g}, {passes} full pass(es))')
