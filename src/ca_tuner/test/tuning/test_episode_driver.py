"""Tests of the episode driver without ROS: a simulated axis in a thread, recorded episodes.

:class:`FakeAxis` supplies the driver's primitives and feeds it what an axis publishes: every
tick a state, its valve command and the controller's state, ``PERIOD_NS`` of stamp time apart.
Its controller takes the last setpoint stamped at or before the state (as the real one does)
and the piston follows it at once; the node's clock runs ahead of the state stamps, and the
reset service answers late, as both can on a busy machine. The messages are ``rosbags``
objects of the ``pneu_msgs`` types, so the bags the driver writes are read back and checked
message by message.
"""

from __future__ import annotations

import doctest
import math
import threading
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pytest

from ca_tuner.bags.io import pneu_typestore, read_messages
from ca_tuner.errors import TunerError
from ca_tuner.tuning import episode_driver
from ca_tuner.tuning.episode_driver import EpisodeDriver, until, wait_episode
from ca_tuner.tuning.episode_monitor import EpisodeMonitor, SafetyLimits, step_profile
from ca_tuner.tuning.rest import RestCriterion

ROOT = Path(__file__).resolve().parents[4]
STORE = pneu_typestore(ROOT / 'src' / 'pneu_msgs' / 'msg')
T = STORE.types
MS = 1_000_000  # [ns]
PERIOD_NS = MS  # stamp time between two states [ns]
T0_NS = 1_000 * 10**9  # stamp of the first state [ns]
RESET_JUMP_NS = 7 * MS  # how far the reset moves the stamps on [ns]
CLOCK_AHEAD_NS = 5 * MS  # the node's clock runs ahead of the state stamps [ns]


def _header(ns: int) -> Any:
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
        sec=ns // 10**9, nanosec=ns % 10**9), frame_id='fake')


def _ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)


class FakeAxis(EpisodeDriver):
    """A simulated axis and controller behind the driver's primitives (module docstring)."""

    def __init__(self, *, reset: bool = True, lockstep: bool = False, deaf: bool = False,
                 velocity: float = 0.0, reset_answer: tuple[bool, str] = (True, 'reset done'),
                 reset_delay_s: float = 0.0, links: Mapping[str, bool] | None = None) -> None:
        super().__init__('/fake/')
        self.reset, self.lockstep, self.deaf, self.velocity = reset, lockstep, deaf, velocity
        self.reset_answer, self.reset_delay_s = reset_answer, reset_delay_s
        self.links = dict(links or {'controller parameters': True, 'setpoint subscriber': True})
        self.sent: list[Any] = []  # every setpoint published, in order
        self.resets: list[int] = []  # stamps of the first states after each reset [ns]
        self.t_ns, self.seq, self.position = T0_NS, 0, 0.0
        self._sim = threading.RLock()  # the simulation's state (never held by the driver)
        self._sent_lock = threading.Lock()  # only around the list of sent setpoints
        self._feeding = False
        self._thread: threading.Thread | None = None

    # the driver's primitives
    def _send_setpoint(self, position_m: float, stamp_ns: int | None) -> Any:
        msg = T['pneu_msgs/msg/PositionSetpoint'](
            header=_header(self.t_ns + CLOCK_AHEAD_NS if stamp_ns is None else stamp_ns),
            position=position_m,
            velocity=0.0)
        with self._sent_lock:
            self.sent.append(msg)
        return msg

    def _serialize(self, msg: Any) -> bytes:
        return bytes(STORE.serialize_cdr(msg, msg.__msgtype__))

    def _call_reset(self) -> tuple[bool, str, int]:
        """The reset: states before it and after it flow while the answer is on its way
        (``reset_delay_s`` [s, wall] each)."""
        time.sleep(self.reset_delay_s)
        with self._sim:
            success, message = self.reset_answer
            if success:
                self.t_ns += RESET_JUMP_NS
                self.position = 0.0
                self.resets.append(self.t_ns)
            t_r = self.t_ns
        time.sleep(self.reset_delay_s)
        return success, message, t_r

    def _links_ready(self) -> Mapping[str, bool]:
        return self.links

    def has_reset(self) -> bool:
        return self.reset

    def plant_is_lockstep(self) -> bool:
        return self.lockstep

    # the axis
    def controller_setpoint(self, t_ns: int) -> float | None:
        """The last setpoint stamped at or before ``t_ns`` [ns] (None before the first)."""
        with self._sent_lock:
            sent = list(self.sent)
        return next((m.position for m in reversed(sent) if _ns(m) <= t_ns), None)

    def tick(self) -> None:
        """One state, its command and the controller's state, all stamped alike."""
        with self._sim:
            t = self.t_ns
            r = self.controller_setpoint(t)
            status = 8 if self.resets and self.resets[-1] == t else 0  # STATUS_RESET
            self.on_state(T['pneu_msgs/msg/ActuatorState'](
                header=_header(t), position=self.position, velocity=self.velocity,
                pressure_1=3e5, pressure_2=3e5, spool_position=0.0, supply_pressure=6e5,
                disturbance_force=0.0, status=status, sequence=self.seq))
            self.on_valve_command(T['pneu_msgs/msg/ValveCommand'](header=_header(t),
                                                                   voltage=0.0))
            reported = math.nan if self.deaf or r is None else r
            self.on_controller_state(T['pneu_msgs/msg/ControllerState'](
                header=_header(t), setpoint=reported, position=self.position, error=0.0,
                error_rate=0.0, z_lower=0.0, z_upper=0.0, pressure_feedback=0.0,
                command_unsaturated=0.0, command=0.0, saturated=False,
                safe_reason=0 if r is not None else 1, fault_count=0, refused_setpoints=0,
                command_publishers=1, setpoint_publishers=1))
            if r is not None:
                self.position = r
            self.t_ns += PERIOD_NS
            self.seq += 1

    def start(self) -> FakeAxis:
        """Feed ticks from a thread until :meth:`stop`."""
        self._feeding = True

        def feed() -> None:
            while self._feeding:
                self.tick()
                time.sleep(0.0002)
        self._thread = threading.Thread(target=feed, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._feeding = False
        if self._thread is not None:
            self._thread.join(timeout=5.0)


@pytest.fixture
def axis() -> Iterator[FakeAxis]:
    fake = FakeAxis().start()
    try:
        yield fake
    finally:
        fake.stop()


def _topics(bag: Path) -> dict[str, list[tuple[int, Any]]]:
    return read_messages(bag, typestore=STORE).topics


def test_doctests() -> None:
    assert doctest.testmod(episode_driver).failed == 0


def test_primitives_are_the_shells() -> None:
    """The base class does not pretend to talk to an axis."""
    bare = EpisodeDriver('/x/')
    assert bare.ns == '/x'
    for call in (lambda: bare._send_setpoint(0.0, None), lambda: bare._serialize(None),
                 bare._call_reset, bare._links_ready, bare.has_reset, bare.plant_is_lockstep):
        with pytest.raises(NotImplementedError):
            call()


def test_wait_episode_verdict_timeout_completed() -> None:
    monitor = EpisodeMonitor()
    assert wait_episode(lambda: False, monitor, 1.0) == ('completed', True, True)
    assert wait_episode(lambda: True, monitor, 0.02) == ('wall timeout after 0.02 s', False, True)
    monitor.set_abort('position left the band')
    assert wait_episode(lambda: True, monitor, 1.0) == (
        'aborted: position left the band', False, True)
    assert until(lambda: False, 0.01, 0.001) is False


def test_wait_for_axis_names_what_is_missing() -> None:
    fake = FakeAxis(links={'controller parameters': False, 'setpoint subscriber': True})
    with pytest.raises(TunerError) as err:
        fake.wait_for_axis(0.1)
    assert str(err.value) == ("axis '/fake' not ready after 0.1 s: missing ['state', "
                              "'controller parameters']")
    fake.links['controller parameters'] = True
    fake.start()
    try:
        fake.wait_for_axis(5.0)
    finally:
        fake.stop()


def test_confirm_setpoint_until_the_controller_reports_it(axis: FakeAxis) -> None:
    axis.confirm_setpoint(0.02, timeout_s=5.0)
    assert axis.sent and axis.sent[-1].position == 0.02
    assert all(_ns(m) < axis.t_ns for m in axis.sent)  # stamped like a state, not the clock


def test_confirm_setpoint_republishes_then_names_the_target() -> None:
    fake = FakeAxis(deaf=True).start()
    try:
        with pytest.raises(TunerError) as err:
            fake.confirm_setpoint(0.03, timeout_s=0.2, repeat_s=0.03)
    finally:
        fake.stop()
    assert str(err.value) == ('/fake: the controller did not confirm the setpoint 0.03 m '
                              'within 0.2 s (last seen: nan)')
    assert len(fake.sent) >= 3 and {m.position for m in fake.sent} == {0.03}


def test_wait_for_rest_and_reset_axis_without_service() -> None:
    fake = FakeAxis(reset=False).start()
    try:
        fake.confirm_setpoint(0.01)
        assert fake.wait_for_rest(0.01, timeout_s=2.0)
        assert not fake.wait_for_rest(0.5, timeout_s=0.05)
        assert fake.reset_axis() == 'no reset service: axis at rest'
    finally:
        fake.stop()
    moving = FakeAxis(reset=False, velocity=0.1).start()
    try:
        with pytest.raises(TunerError, match='did not come to rest within 0.05 s'):
            moving.reset_axis(settle_timeout_s=0.05)
    finally:
        moving.stop()


def test_wait_still_judges_every_state_on_its_stamp() -> None:
    """Still at the start for rest_time_s of state time: True; a moving axis or one away from
    the target: False after the timeout; the watch is gone afterwards."""
    fake = FakeAxis(reset=False).start()
    try:
        fake.confirm_setpoint(0.01)
        assert fake.wait_still(0.01, RestCriterion(band_m=1e-4, time_s=0.05), timeout_s=10.0)
        assert not fake.wait_still(0.02, RestCriterion(band_m=1e-4, time_s=0.05),
                                   timeout_s=0.1)
        assert fake._rest is None
    finally:
        fake.stop()
    moving = FakeAxis(reset=False, velocity=0.1).start()
    try:
        assert not moving.wait_still(0.0, RestCriterion(speed_m_s=0.01), timeout_s=0.1)
    finally:
        moving.stop()


def test_reset_axis_through_the_service(axis: FakeAxis) -> None:
    assert axis.reset_axis() == 'reset done' and len(axis.resets) == 1
    axis.reset_answer = (False, 'busy')
    with pytest.raises(TunerError) as err:
        axis.reset_axis()
    assert str(err.value) == 'plant reset refused: busy'


def test_run_episode_records_the_profile(axis: FakeAxis, tmp_path: Path) -> None:
    """The episode drives the step at its state time and records every topic by stamp."""
    res = axis.run_episode(step_profile(0.0, 0.05, 0.04), 0.1, tmp_path / 'bag',
                           step_size_m=0.05, setpoint_timeout_s=0.02)
    assert (res.completed, res.valid, res.message) == (True, True, 'completed')
    assert res.bag == tmp_path / 'bag' and res.n_states >= 100 and res.duration_s >= 0.1
    topics = _topics(tmp_path / 'bag')
    states = [t for t, _ in topics['state']]
    assert len(states) == res.n_states and states == sorted(states)
    assert len(topics['valve_command']) >= len(states) - 1  # one per state
    setpoints = [(t, m.position) for t, m in topics['setpoint']]
    assert setpoints[0][1] == 0.0 and setpoints[-1][1] == 0.05
    step_t = next(t for t, r in setpoints if r == 0.05)
    assert step_t - states[0] == 40 * MS  # published with the state at 40 ms
    assert all(t == _ns(m) for _, msgs in topics.items() for t, m in msgs)  # log time = stamp


def test_run_episode_without_the_controller_is_invalid(tmp_path: Path) -> None:
    """A controller that never reports the step makes the episode invalid, and the runner
    stops driving it (nothing is recorded without a bag path)."""
    fake = FakeAxis(deaf=True).start()
    try:
        res = fake.run_episode(step_profile(0.0, 0.05, 0.01), 1.0, None,
                               setpoint_timeout_s=0.02, confirm_timeout_s=None)
    finally:
        fake.stop()
    assert (res.completed, res.valid, res.bag) == (False, False, None)
    assert res.message == ('invalid: the controller did not take the setpoint 0.05 m within '
                           '0.02 s (state time)')
    assert 0.03 < res.duration_s < 1.0


def test_run_episode_abort_by_the_safety_band(axis: FakeAxis, tmp_path: Path) -> None:
    res = axis.run_episode(step_profile(0.0, 0.2, 0.02), 0.2, tmp_path / 'bag', step_size_m=0.0,
                           limits=SafetyLimits(max_error_m=0.05))
    assert (res.completed, res.valid) == (False, True)
    assert res.message.startswith('aborted: position 0.0 m left the band around 0.2 m')
    assert (tmp_path / 'bag').is_dir()  # closed, not left incomplete


@pytest.mark.parametrize('lockstep', [False, True])
def test_run_reset_step_keeps_exactly_the_window(tmp_path: Path, lockstep: bool) -> None:
    """The bag holds the messages stamped in [t_r, t_r + hold + episode] (also those that
    came before the reset was answered, none from before the reset) and the two scheduled
    setpoints; the controller took the step at its scheduled stamp."""
    fake = FakeAxis(lockstep=lockstep, reset_delay_s=0.005).start()
    try:
        fake.confirm_setpoint(0.0)
        res = fake.run_reset_step(0.0, 0.04, 0.3, 0.05, tmp_path / 'bag')
    finally:
        fake.stop()
    assert (res.completed, res.valid) == (True, True), res.message
    assert res.message == 'completed'
    assert res.duration_s == pytest.approx(0.35) and res.n_states == 351
    t_r = fake.resets[0]
    topics = _topics(tmp_path / 'bag')
    states = [t for t, _ in topics['state']]
    assert states == list(range(t_r, t_r + 350 * MS + 1, PERIOD_NS))
    assert topics['state'][0][1].status == 8  # the reset-flagged first state
    assert [t for t, _ in topics['valve_command']] == states
    assert [t for t, _ in topics['controller_state']] == states
    assert [(t, m.position) for t, m in topics['setpoint']] == [(t_r, 0.0),
                                                                (t_r + 300 * MS, 0.04)]


def test_run_reset_step_confirms_the_start_first(tmp_path: Path) -> None:
    """Two reset episodes of the same move in a row, nothing in between: the controller still
    holds the first one's target when the second resets, and would take the step at the reset
    (the states after a reset flow before the scheduled setpoints are out). The second
    confirms ``start_m`` first and takes the step at its stamp; without a controller the
    episode is invalid, with no bag."""
    fake = FakeAxis(reset_delay_s=0.005).start()
    try:
        results = [fake.run_reset_step(0.0, 0.04, 0.05, 0.05, tmp_path / f'bag{i}')
                   for i in range(2)]
    finally:
        fake.stop()
    assert [(r.completed, r.valid) for r in results] == [(True, True)] * 2, \
        [r.message for r in results]
    deaf = FakeAxis(reset_delay_s=0.005)  # never started: no controller reports anything
    res = deaf.run_reset_step(0.0, 0.04, 0.05, 0.05, tmp_path / 'deaf', confirm_timeout_s=0.05)
    assert (res.completed, res.valid, res.bag) == (False, False, None)
    assert res.message == ('invalid: /fake: the controller did not confirm the setpoint 0.0 m '
                           'within 0.05 s (last seen: None)')
    assert not (tmp_path / 'deaf').exists()


def test_run_reset_step_refusals_close_the_bag(tmp_path: Path) -> None:
    """No reset service: a TunerError naming it, no bag; a refused reset: a TunerError
    naming it, the bag closed."""
    fake = FakeAxis(reset=False)
    with pytest.raises(TunerError) as err:
        fake.run_reset_step(0.0, 0.04, 0.02, 0.05, tmp_path / 'none')
    assert str(err.value) == '/fake: no plant_sim/reset service'
    assert not (tmp_path / 'none').exists() and fake._wbag is None and fake._step is None
    fake = FakeAxis(reset_answer=(False, 'not now')).start()
    try:
        with pytest.raises(TunerError) as err:
            fake.run_reset_step(0.0, 0.04, 0.02, 0.05, tmp_path / 'refused')
    finally:
        fake.stop()
    assert str(err.value) == "plant reset refused: 'not now'"
