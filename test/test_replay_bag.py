"""replay_bag: the replay timing in isolation, and the installed executable in a live graph.

The schedule, clock and plan are checked as pure functions; the system tests write small bags
into ``tmp_path``, run the installed ``replay_bag`` (domain isolated by ``conftest.py``) and
receive what it publishes in the in-process ``probe`` node. Recorded valve commands are
replayed only with ``publish_commands``: beside a live ``plant_sim`` a default replay of a bag
full of commands publishes none and leaves the plant at rest, the same replay asked to publish
them moves it.
"""

from __future__ import annotations

import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ros_harness import executable  # test/ is on sys.path (conftest.py)
from rosbags.rosbag2 import StoragePlugin, Writer

from ca_tuner.bags.io import BagMessages, BagWriter, pneu_typestore, read_messages, stamp_ns
from ca_tuner.bags.replay import ReplayClock, replay_plan, replay_schedule, replayed_items
from ca_tuner.errors import BagError, TunerError

STORE = pneu_typestore()
MS = 1_000_000  # [ns]
#: (log time [ns], position [m]) of the recorded setpoint profile
SETPOINTS = [(0, 0.0), (200 * MS, 0.05), (300 * MS, 0.1), (600 * MS, -0.02)]
END_NS = 800 * MS  # last state of the record [ns]
TOL_S = 0.03  # inter-arrival tolerance [s] (shared, noisy machine)


# ------------------------------------------------------------------------------ bag makers
def _header(ns: int, frame_id: str = 'axis') -> Any:
    t = STORE.types
    return t['std_msgs/msg/Header'](
        stamp=t['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9),
        frame_id=frame_id)


def _setpoint(ns: int, position: float) -> Any:
    return STORE.types['pneu_msgs/msg/PositionSetpoint'](
        header=_header(ns), position=position, velocity=0.0)


def _state(ns: int, position: float, frame_id: str = 'axis') -> Any:
    return STORE.types['pneu_msgs/msg/ActuatorState'](
        header=_header(ns, frame_id), position=position, velocity=0.0, pressure_1=3.7e5,
        pressure_2=3.7e5, spool_position=0.0, supply_pressure=6e5, disturbance_force=0.0,
        status=0, sequence=ns // MS)


def write_profile(path: Path, setpoints: list[tuple[int, float]] = SETPOINTS,
                  state_times_ns: range = range(0, END_NS + 1, 100 * MS)) -> Path:
    """A bag of the setpoint profile and states every 100 ms (position = log time [s])."""
    with BagWriter(path, typestore=STORE) as bag:
        for ns, position in setpoints:
            bag.write('setpoint', _setpoint(ns, position), ns)
        for ns in state_times_ns:
            bag.write('state', _state(ns, ns * 1e-9), ns)
    return path


def write_two_axes(path: Path) -> Path:
    """A bag recorded on /rec and /other (``ros2 bag record -a`` of two axes)."""
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    for ns_name, sign in (('/rec', 1.0), ('/other', -1.0)):
        sp = writer.add_connection(f'{ns_name}/setpoint', 'pneu_msgs/msg/PositionSetpoint',
                                   typestore=STORE)
        st = writer.add_connection(f'{ns_name}/state', 'pneu_msgs/msg/ActuatorState',
                                   typestore=STORE)
        for ns, position in SETPOINTS:
            writer.write(sp, ns, STORE.serialize_cdr(_setpoint(ns, sign * position),
                                                     'pneu_msgs/msg/PositionSetpoint'))
        for ns in range(0, END_NS + 1, 100 * MS):
            writer.write(st, ns, STORE.serialize_cdr(_state(ns, sign * ns * 1e-9),
                                                     'pneu_msgs/msg/ActuatorState'))
    writer.close()
    return path


def _command(ns: int, voltage: float) -> Any:
    return STORE.types['pneu_msgs/msg/ValveCommand'](header=_header(ns), voltage=voltage)


def write_commanded(path: Path, voltage: float = 3.0, end_ns: int = 600 * MS) -> Path:
    """A recorded run: setpoints 0 then 0.1 m, a state and a valve command of ``voltage`` [V]
    every 5 ms (inside the plant's 20 ms watchdog: replayed, they keep its valve open); the
    states' frame_id is ``'recorded'``, unlike a live plant's."""
    with BagWriter(path, typestore=STORE) as bag:
        bag.write('setpoint', _setpoint(0, 0.0), 0)
        bag.write('setpoint', _setpoint(100 * MS, 0.1), 100 * MS)
        for ns in range(0, end_ns + 1, 5 * MS):
            bag.write('state', _state(ns, 0.0, 'recorded'), ns)
            bag.write('valve_command', _command(ns, voltage), ns)
    return path


def fake_bag(setpoint_ns: list[int], state_ns: list[int], command_ns: list[int] | None = None
             ) -> BagMessages:
    """BagMessages with setpoints/states/commands logged at the given times (values = index)."""
    command_ns = command_ns or []
    topics: dict[str, list[tuple[int, Any]]] = {
        'setpoint': [(ns, _setpoint(ns, float(i))) for i, ns in enumerate(setpoint_ns)],
        'state': [(ns, _state(ns, float(i))) for i, ns in enumerate(state_ns)],
        'valve_command': [(ns, _command(ns, float(i))) for i, ns in enumerate(command_ns)],
        'controller_state': []}
    return BagMessages(path=Path('fake'), namespace='', topics=topics)


# ------------------------------------------------------------------------------ schedule
def test_replay_schedule_rate_divides_gaps() -> None:
    """At rate 2 every gap of the log times is halved, from the first message."""
    s = replay_schedule([5 * MS, 205 * MS, 305 * MS, 605 * MS], rate=2.0)
    assert s.index.tolist() == [0, 1, 2, 3]
    assert s.due_ns.tolist() == [0, 100 * MS, 150 * MS, 300 * MS]
    assert s.duration_ns == 300 * MS


def test_replay_schedule_origin_and_end() -> None:
    """origin_ns and end_ns align a stream with the whole record and set the pass length."""
    s = replay_schedule([200 * MS, 300 * MS], rate=0.5, origin_ns=0, end_ns=800 * MS)
    assert s.due_ns.tolist() == [400 * MS, 600 * MS]
    assert s.duration_ns == 1600 * MS


def test_replay_schedule_start_offset_drops_earlier() -> None:
    """A start offset skips what was logged before it and shifts the rest."""
    s = replay_schedule([0, 200 * MS, 300 * MS, 600 * MS], start_offset_s=0.25)
    assert s.index.tolist() == [2, 3]
    assert s.due_ns.tolist() == [50 * MS, 350 * MS]
    assert s.duration_ns == 350 * MS


def test_replay_schedule_carry_in_holds_value_at_offset() -> None:
    """carry_in replays the value in force at the offset first, due at 0."""
    s = replay_schedule([0, 200 * MS, 300 * MS], start_offset_s=0.25, carry_in=True)
    assert s.index.tolist() == [1, 2]
    assert s.due_ns.tolist() == [0, 50 * MS]
    exact = replay_schedule([0, 200 * MS, 300 * MS], start_offset_s=0.2, carry_in=True)
    assert exact.index.tolist() == [1, 2]  # a message at the start supersedes the carry-in


def test_replay_schedule_equal_log_times_keep_order() -> None:
    """Messages logged at the same time are due together, in their order."""
    s = replay_schedule([0, 10, 10, 10, 30], rate=1.0)
    assert s.index.tolist() == [0, 1, 2, 3, 4]
    assert s.due_ns.tolist() == [0, 10, 10, 10, 30]


def test_replay_schedule_empty_stream() -> None:
    """An empty stream has nothing due and spans origin..end."""
    s = replay_schedule([], origin_ns=0, end_ns=10 * MS)
    assert s.index.size == 0 and s.due_ns.size == 0
    assert s.duration_ns == 10 * MS


@pytest.mark.parametrize('rate', [0.0, -1.0, float('nan'), float('inf'), 'fast'])
def test_replay_schedule_bad_rate_raises(rate: Any) -> None:
    """A rate that is not a finite factor > 0 is refused."""
    with pytest.raises(TunerError, match=r'rate must be a finite factor > 0, got'):
        replay_schedule([0, 1], rate=rate)


@pytest.mark.parametrize('offset', [-0.1, float('nan')])
def test_replay_schedule_bad_offset_raises(offset: float) -> None:
    """A negative or NaN start offset is refused."""
    with pytest.raises(TunerError, match=r'start offset must be a finite time >= 0 s'):
        replay_schedule([0, 1], start_offset_s=offset)


def test_replay_schedule_offset_beyond_end_raises() -> None:
    """A start offset past the end of the record is refused, naming both."""
    with pytest.raises(TunerError, match=r'start offset 1.0 s is beyond the end of the record'):
        replay_schedule([0, 500 * MS], start_offset_s=1.0)


def test_replay_schedule_unsorted_raises() -> None:
    """Log times that go backwards are refused."""
    with pytest.raises(TunerError, match=r'log times must be non-decreasing'):
        replay_schedule([0, 20, 10])


# ------------------------------------------------------------------------------ clock
def test_replay_clock_maps_both_ways() -> None:
    """Record time runs rate times as fast as wall time, from the start."""
    clock = ReplayClock(2.0, start_wall_ns=1_000 * MS)
    assert clock.wall_ns(300 * MS) == 1_150 * MS
    assert clock.record_ns(1_150 * MS) == 300 * MS


def test_replay_clock_rate_change_reanchors() -> None:
    """A rate change keeps what passed and rescales only what is ahead."""
    clock = ReplayClock(1.0, start_wall_ns=0)
    clock.set_rate(4.0, wall_ns=100 * MS)
    assert clock.record_ns(100 * MS) == 100 * MS
    assert clock.wall_ns(500 * MS) == 200 * MS
    with pytest.raises(TunerError, match=r'rate must be a finite factor > 0'):
        clock.set_rate(0.0, wall_ns=0)
    assert clock.rate == 4.0


# ------------------------------------------------------------------------------ plan
def test_replay_plan_setpoints_timed_from_record_start() -> None:
    """Setpoints are due at their log time since the first log time of any topic."""
    items, duration = replay_plan(fake_bag([100, 300], [0, 200, 400]))
    assert [(i.due_ns, i.topic, i.msg.position) for i in items] == [
        (100, 'setpoint', 0.0), (300, 'setpoint', 1.0)]
    assert duration == 400


def test_replay_plan_both_merged_setpoints_first_on_ties() -> None:
    """Both topics merge by due time; at equal times the setpoint goes first."""
    items, _ = replay_plan(fake_bag([0, 200], [0, 100, 200]), 'both')
    assert [(i.due_ns, i.topic) for i in items] == [
        (0, 'setpoint'), (0, 'state'), (100, 'state'), (200, 'setpoint'), (200, 'state')]


def test_replay_plan_offset_carries_setpoint_not_state() -> None:
    """With an offset the setpoint in force is replayed at 0; earlier states are dropped."""
    items, duration = replay_plan(fake_bag([0, 300], [0, 100, 200, 300]), 'both',
                                  start_offset_s=150e-9)
    assert [(i.due_ns, i.topic, i.msg.position) for i in items] == [
        (0, 'setpoint', 0.0), (50, 'state', 2.0), (150, 'setpoint', 1.0), (150, 'state', 3.0)]
    assert duration == 150


def test_replay_plan_no_messages_raises() -> None:
    """A bag without messages on the replayed topic is a BagError naming the topic."""
    with pytest.raises(BagError, match=r"bag 'fake' has no messages on /setpoint"):
        replay_plan(fake_bag([], [0, 100]))
    with pytest.raises(TunerError, match=r"topics must be one of"):
        replay_plan(fake_bag([0], [0]), 'command')


def test_replay_plan_commands_only_when_asked() -> None:
    """The recorded commands are never part of a topics choice; commands=True lists them,
    after the state of the same time; replayed_items drops them unless publish_commands."""
    bag = fake_bag([0], [0, 100], [0, 100])
    for topics in ('setpoint', 'state', 'both'):
        items, _ = replay_plan(bag, topics)
        assert all(i.topic != 'valve_command' for i in items), topics
    items, duration = replay_plan(bag, 'both', commands=True)
    assert [(i.due_ns, i.topic) for i in items] == [
        (0, 'setpoint'), (0, 'state'), (0, 'valve_command'), (100, 'state'),
        (100, 'valve_command')]
    assert duration == 100
    assert [i.topic for i in replayed_items(items, False)] == ['setpoint', 'state', 'state']
    assert replayed_items(items, True) == items
    no_commands, _ = replay_plan(fake_bag([0], [0, 100]), commands=True)
    assert replayed_items(no_commands, False) == no_commands
    with pytest.raises(BagError, match=r'publish_commands is true but there are no messages '
                                       r'on /axis1/valve_command'):
        replayed_items(no_commands, True, where='/axis1')


def test_replay_plan_of_written_bag(tmp_path: Path) -> None:
    """The plan of a bag written with BagWriter has the recorded profile at its log times."""
    items, duration = replay_plan(read_messages(write_profile(tmp_path / 'run')))
    assert [(i.due_ns, i.msg.position) for i in items] == SETPOINTS
    assert duration == END_NS


def test_replay_read_plan_serializes_every_item(tmp_path: Path) -> None:
    """The command line's plan holds every item of the bag's plan (commands included), each
    the CDR of its recorded message, with the pass's duration and the bag's namespace."""
    from ca_tuner.bags.io import TOPIC_TYPES
    from ca_tuner.cli.replay_bag import build_parser, read_plan

    bag = write_commanded(tmp_path / 'run', end_ns=20 * MS)
    plan, duration_ns, namespace = read_plan(build_parser().parse_args(
        [str(bag), '--topics', 'both', '--start-offset', '0.01']))
    items, duration = replay_plan(read_messages(bag, typestore=STORE), 'both',
                                  start_offset_s=0.01, commands=True)
    assert (duration_ns, namespace) == (duration, '') and duration == 90 * MS  # to 100 ms
    assert [(due, topic) for due, topic, _ in plan] == [(i.due_ns, i.topic) for i in items]
    assert {topic for _, topic, _ in plan} == {'setpoint', 'state', 'valve_command'}
    for (_, topic, data), item in zip(plan, items, strict=True):
        assert STORE.deserialize_cdr(data, TOPIC_TYPES[topic]) == item.msg


@pytest.mark.parametrize(('argv', 'says'), [
    (['--topics', 'state', '--start-offset', '0.2'],
     'nothing to replay after the offset of 0.2 s'),
    (['--loop', '--start-offset', '0.3'],
     '--loop needs a record longer than 0 s after the offset of 0.3 s'),
])
def test_replay_read_plan_refuses_an_empty_replay(tmp_path: Path, argv: list[str], says: str
                                                  ) -> None:
    """Only commands left after the offset, or a looped pass of 0 s: a TunerError naming the
    offset."""
    from ca_tuner.cli.replay_bag import build_parser, read_plan

    with BagWriter(tmp_path / 'run', typestore=STORE) as bag:  # states end before a command
        bag.write('setpoint', _setpoint(0, 0.0), 0)
        bag.write('state', _state(100 * MS, 0.0), 100 * MS)
        bag.write('valve_command', _command(300 * MS, 1.0), 300 * MS)
    with pytest.raises(TunerError) as err:
        read_plan(build_parser().parse_args([str(tmp_path / 'run'), *argv]))
    assert str(err.value) == says


# ------------------------------------------------------------------------------ CLI
def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(executable('ca_tuner', 'replay_bag')), *args],
                          capture_output=True, text=True, timeout=30)


@pytest.mark.parametrize('case', ['missing', 'no_setpoints'])
def test_replay_bag_bad_bag_one_error_line(tmp_path: Path, case: str) -> None:
    """A bad bag exits 1 with one stderr line naming it, without a traceback."""
    if case == 'missing':
        bag, reason = tmp_path / 'missing', 'does not exist'
    else:
        bag = write_profile(tmp_path / 'states', setpoints=[])
        reason = 'has no messages on /setpoint'
    res = _run(str(bag), '--wait-subscribers', '0')
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 1, res.stderr
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith(f'replay_bag: error: {bag}: ') and reason in lines[0]
    assert 'Traceback' not in res.stderr


def test_replay_bag_bad_arguments_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                         ) -> None:
    """Bad options exit 2 before ROS starts; an empty folder exits 1 (in-process main)."""
    from ca_tuner.ros.replay_node import main

    assert main([str(tmp_path), '--rate', '0']) == 2
    assert 'rate must be a finite factor > 0' in capsys.readouterr().err
    assert main([str(tmp_path), '--start-offset', '-1']) == 2
    assert main([str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == (f"replay_bag: error: {tmp_path}: bag {str(tmp_path)!r} is an empty "
                       'folder, not a rosbag2 bag')


# ------------------------------------------------------------------------------ live graph
class Inbox:
    """Messages received by the probe, with their arrival time (monotonic [s])."""

    def __init__(self) -> None:
        self.items: list[tuple[float, Any]] = []
        self._lock = threading.Lock()

    def __call__(self, msg: Any) -> None:
        with self._lock:
            self.items.append((time.monotonic(), msg))

    def __len__(self) -> int:
        with self._lock:
            return len(self.items)


def _subscribe(probe: Any, msg_type: Any, topic: str, qos: Any) -> Inbox:
    inbox = Inbox()
    probe.node.create_subscription(msg_type, topic, inbox, qos)
    return inbox


def _finish(probe: Any, spawn: Any, proc: Any, label: str) -> str:
    probe.wait_until(lambda: proc.poll() is not None, 20.0, f'{label} to exit')
    log = spawn.log(label)
    assert proc.returncode == 0, log
    return log


def test_replay_bag_setpoints_values_order_timing(tmp_path: Path, spawn: Any, probe: Any
                                                  ) -> None:
    """The recorded setpoints arrive in order, with their gaps halved by --rate 2.0, restamped."""
    from rclpy.qos import QoSProfile

    from pneu_msgs.msg import PositionSetpoint

    bag = write_profile(tmp_path / 'run')
    inbox = _subscribe(probe, PositionSetpoint, '/setpoint', QoSProfile(depth=10))
    wall_before = time.time_ns()
    proc = spawn.start('ca_tuner', 'replay_bag', [str(bag), '--rate', '2.0'], label='replay')
    log = _finish(probe, spawn, proc, 'replay')
    probe.wait_until(lambda: len(inbox) >= len(SETPOINTS), 2.0, 'all setpoints')
    assert [m.position for _, m in inbox.items] == [p for _, p in SETPOINTS]
    expected = np.diff([ns for ns, _ in SETPOINTS]) * 1e-9 / 2.0
    # the gaps of the publish stamps (the node restamps each message as it publishes it): the
    # schedule the replay keeps, without the delivery delay into this test process, which a
    # loaded machine stretched to 0.1 s (two messages then arrived 0.2 ms apart)
    stamps = [stamp_ns(m.header) for _, m in inbox.items]
    gaps = np.diff(stamps) * 1e-9
    assert np.allclose(gaps, expected, atol=TOL_S), (gaps, expected)
    assert all(wall_before <= s <= time.time_ns() for s in stamps)  # node's clock, not 0 s
    assert stamps == sorted(stamps)
    assert 'published 4 message(s) (setpoint 4)' in log, log


def test_replay_bag_namespaced_both_keep_stamps(tmp_path: Path, spawn: Any, probe: Any) -> None:
    """--namespace picks the bag's axis, __ns places the output; -p rate sets the rate."""
    from rclpy.qos import QoSProfile, qos_profile_sensor_data

    from pneu_msgs.msg import ActuatorState, PositionSetpoint

    bag = write_two_axes(tmp_path / 'two')
    setpoints = _subscribe(probe, PositionSetpoint, '/axis1/setpoint', QoSProfile(depth=10))
    states = _subscribe(probe, ActuatorState, '/axis1/state', qos_profile_sensor_data)
    stray = _subscribe(probe, PositionSetpoint, '/setpoint', QoSProfile(depth=10))
    proc = spawn.start('ca_tuner', 'replay_bag', [
        str(bag), '--namespace', '/rec', '--topics', 'both', '--keep-stamps',
        '--ros-args', '-r', '__ns:=/axis1', '-p', 'rate:=4.0'], label='replay_ns')
    log = _finish(probe, spawn, proc, 'replay_ns')
    probe.wait_until(lambda: len(setpoints) >= len(SETPOINTS), 2.0, 'all setpoints')
    assert [m.position for _, m in setpoints.items] == [p for _, p in SETPOINTS]  # not /other
    assert [stamp_ns(m.header) for _, m in setpoints.items] == [ns for ns, _ in SETPOINTS]
    # the rate parameter reached the replay (its start line names it: asserted below); the
    # schedule a rate gives is checked on the publish stamps of
    # test_replay_bag_setpoints_values_order_timing: with --keep-stamps only the arrival times
    # would show it, and they include this process' delivery delay (0.1 s on a loaded machine)
    # best effort: a state may be lost, but what arrives is the recorded axis, in order
    got = [(stamp_ns(m.header), m.position) for _, m in states.items]
    assert len(got) >= 5, got
    assert got == sorted(got) and all(abs(pos - ns * 1e-9) < 1e-12 for ns, pos in got)
    assert len(stray) == 0
    assert 'rate 4,' in log and 'setpoint 4, state 9' in log, log



def _live_plant_replay(tmp_path: Path, spawn: Any, probe: Any, args: list[str],
                       ros_params: list[str] = (), asked: bool = False
                       ) -> tuple[list[Any], list[float], str]:
    """A real-time plant_sim alone on /axis (nobody commands it: valve closed, at rest), a
    replay of a recorded run with +3 V valve commands into /axis (``args``, then ``-p``
    ``ros_params`` after --ros-args); returns the valve commands seen on /axis/valve_command,
    the live plant's positions [m] from just before the replay until about 0.3 s after it
    (replayed states left out), and the replay's log. Unless ``asked``, no publisher of
    /axis/valve_command may be seen."""
    from rclpy.qos import QoSProfile, qos_profile_sensor_data

    from pneu_msgs.msg import ActuatorState, ValveCommand

    bag = write_commanded(tmp_path / 'commanded')
    spawn.start('pneu_plant_sim', 'plant_sim', ['--ros-args', '-r', '__ns:=/axis'],
                label='plant')
    states = _subscribe(probe, ActuatorState, '/axis/state', qos_profile_sensor_data)
    commands = _subscribe(probe, ValveCommand, '/axis/valve_command', QoSProfile(depth=1000))
    probe.wait_until(lambda: len(states) >= 50, 30.0, 'plant states')
    time.sleep(0.2)  # the plant starts at rest with the valve closed
    n_before = len(states) - 1
    params = [a for p in ros_params for a in ('-p', p)]
    proc = spawn.start('ca_tuner', 'replay_bag', [
        str(bag), *args, '--ros-args', '-r', '__ns:=/axis', *params], label='replay')
    publishers: list[int] = []

    def done() -> bool:
        publishers.append(probe.node.count_publishers('/axis/valve_command'))
        return proc.poll() is not None
    probe.wait_until(done, 30.0, 'replay to exit')
    log = spawn.log('replay')
    assert proc.returncode == 0, log
    n_after = len(states)
    probe.wait_until(lambda: len(states) > n_after + 300, 10.0, 'states after the replay')
    if not asked:
        assert max(publishers) == 0, publishers  # no valve_command publisher, ever seen
    positions = [m.position for _, m in states.items[n_before:]
                 if m.header.frame_id != 'recorded']
    return [m for _, m in commands.items], positions, log


def _summary(log: str) -> str:
    lines = [line for line in log.splitlines() if line.startswith('replay_bag: done: ')]
    assert len(lines) == 1, log
    return lines[0]


@pytest.mark.parametrize('topics', ['setpoint', 'both'])
def test_replay_beside_a_live_axis_publishes_no_command(tmp_path: Path, spawn: Any, probe: Any,
                                                       topics: str) -> None:
    """By default a replay of a bag full of valve commands into the namespace of a live
    plant_sim has no valve_command publisher, sends no command and leaves the plant where it
    rests; it says how many recorded commands it left out."""
    commands, positions, log = _live_plant_replay(
        tmp_path, spawn, probe, ['--topics', topics, '--wait-subscribers', '1'])
    assert commands == []
    assert max(positions) - min(positions) < 1e-6, (min(positions), max(positions))
    assert 'not publishing the 121 recorded valve command(s)' in log, log
    assert 'valve_command' not in _summary(log), log


@pytest.mark.parametrize('how', ['option', 'parameter'])
def test_replay_publishes_commands_when_asked(tmp_path: Path, spawn: Any, probe: Any, how: str
                                              ) -> None:
    """Asked (--publish-commands, or -p publish_commands:=true), the same replay publishes
    the recorded commands and moves the live plant, which the default test above would see."""
    option = ['--publish-commands'] if how == 'option' else []
    params = ['publish_commands:=true'] if how == 'parameter' else []
    commands, positions, log = _live_plant_replay(
        tmp_path, spawn, probe, ['--wait-subscribers', '5', *option], params, asked=True)
    assert len(commands) >= 100 and all(c.voltage == 3.0 for c in commands), len(commands)
    assert max(positions) - min(positions) > 1e-3, (min(positions), max(positions))
    assert ('publish_commands is true: publishing 121 recorded valve command(s) on '
            '/axis/valve_command') in log, log
    assert 'valve_command 121' in _summary(log), log


def test_replay_publish_commands_without_commands_exit_1(tmp_path: Path) -> None:
    """Asked for commands, a bag without any is one error line and exit code 1."""
    bag = write_profile(tmp_path / 'run')
    res = _run(str(bag), '--publish-commands', '--wait-subscribers', '0')
    assert res.returncode == 1, res.stderr
    errors = [line for line in res.stderr.splitlines() if 'error' in line.lower()]
    assert errors == [f'replay_bag: error: {bag}: publish_commands is true but there are no '
                      'messages on /valve_command to replay'], res.stderr
    assert 'Traceback' not in res.stderr
