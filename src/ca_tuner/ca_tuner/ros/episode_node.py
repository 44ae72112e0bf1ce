"""Run episodes against a live axis over ROS: set gains, reset, drive setpoints, record a bag.

:class:`EpisodeRunner` is the ROS side shared by the ``tuner`` node, ``make demo`` and the
system tests. It talks only to what a real axis also offers (``state``, ``valve_command``,
``setpoint``, ``controller_state``, the controller's parameter services); the sim's
``plant_sim/reset`` service is used when it exists, otherwise the runner waits for the axis to
come to rest. The time base of an episode is the state stamps (sim time in lockstep).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from pneu_msgs.msg import ActuatorState, ControllerState, PositionSetpoint, ValveCommand
from pneu_msgs.srv import Reset
from pneu_util.stamps import stamp_ns
from rcl_interfaces.msg import Parameter as ParameterMsg
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.serialization import serialize_message

from ca_tuner.bags.io import BagWriter
from ca_tuner.scoring.profile import Profile as SetpointProfile
from ca_tuner.errors import TunerError

#: a setpoint profile: time since the episode's start [s] -> position [m]
Profile = Callable[[float], float]
#: why an episode with a ``STATUS_UNCOMMANDED`` state is invalid
UNCOMMANDED = ('the plant advanced without the command of its state at t = {t:.6f} s '
               '(STATUS_UNCOMMANDED: a lockstep timeout, or no controller answered)')


def profile_function(profile: SetpointProfile, start_m: float = 0.0) -> Profile:
    """The setpoint function ``t -> start_m + profile.offset(t)`` of a closed-loop profile."""
    return lambda t: start_m + float(profile.offset(t))


def step_profile(start_m: float, size_m: float, step_time_s: float) -> Profile:
    """Hold ``start_m`` until ``step_time_s``, then ``start_m + size_m``."""
    return profile_function(SetpointProfile.step(size_m, step_time_s), start_m)


@dataclass(frozen=True)
class SafetyLimits:
    """Limits that abort an episode (scored as failed).

    Attributes
    ----------
    max_error_m : float
        Largest allowed |r - y| beyond the step size [m].
    min_pressure_pa, max_pressure_pa : float
        Band of both chamber pressures [Pa abs].
    max_saturated_s : float
        Longest allowed run of consecutive saturated commands [s].
    """

    max_error_m: float = 0.05
    min_pressure_pa: float = 0.9e5
    max_pressure_pa: float = 8.0e5
    max_saturated_s: float = 0.5


@dataclass(frozen=True)
class EpisodeResult:
    """Outcome of one episode."""

    bag: Path | None
    completed: bool
    message: str
    n_states: int
    duration_s: float
    #: False if the episode says nothing about the gains and should be rerun: the controller
    #: did not take a setpoint change within ``setpoint_timeout_s`` (a lost DDS sample, or
    #: the runner fell behind the lockstep sim and published the change late), or the plant
    #: advanced without the command of a state (``STATUS_UNCOMMANDED``: a lockstep timeout)
    valid: bool = True


def _to_param_msg(name: str, value: Any) -> ParameterMsg:
    return Parameter(name, value=value).to_parameter_msg()


class EpisodeRunner(Node):
    """An rclpy node that drives episodes on one axis (namespace ``ns``).

    Spins in a background thread; the public methods block until done and are meant to be
    called from the main thread.
    """

    def __init__(self, ns: str = '', *, use_sim_time: bool = True, name: str = 'episode_runner'
                 ) -> None:
        super().__init__(name, namespace=ns or '/',
                         parameter_overrides=[Parameter('use_sim_time', value=use_sim_time)])
        self.ns = ns.rstrip('/')
        self._lock = threading.RLock()
        self._bag: BagWriter | None = None
        self._profile: Profile | None = None
        self._t0_ns: int | None = None
        self._last_state: ActuatorState | None = None
        self._n_states = 0
        self._last_r: float | None = None
        self._diag_setpoint: float | None = None
        self._setpoint_timeout_s: float | None = None
        self._r_change_t = 0.0
        self._r_publish_t = 0.0
        self._invalid: str | None = None
        self._taken_t: float | None = None
        self._abort: str | None = None
        self._sat_run_ns = 0
        self._limits = SafetyLimits()
        self._step_size = 0.0
        self._sp_pub = self.create_publisher(PositionSetpoint, 'setpoint', QoSProfile(depth=10))
        # best effort (matches any publisher) with deep queues so that bursts are not lost
        deep = QoSProfile(depth=1000, reliability=qos_profile_sensor_data.reliability)
        self.create_subscription(ActuatorState, 'state', self._on_state, deep)
        self.create_subscription(ValveCommand, 'valve_command',
                                 lambda m: self._record('valve_command', m), deep)
        self.create_subscription(ControllerState, 'controller_state', self._on_diag,
                                 QoSProfile(depth=1000))
        # service clients live on a node of their own with its own executor thread: this node
        # is flooded by the 1 kHz streams (and lags behind a lockstep sim), answers must not
        self._svc = rclpy.create_node(f'{name}_services', namespace=ns or '/',
                                      parameter_overrides=[
                                          Parameter('use_sim_time', value=use_sim_time)])
        self._params = AsyncParameterClient(self._svc, f'{self.ns}/controller')
        self._reset = self._svc.create_client(Reset, f'{self.ns}/plant_sim/reset')
        self._svc_executor = EventsExecutor()
        self._svc_executor.add_node(self._svc)
        # deterministic step episodes (run_reset_step): a window of stamps to keep
        self._wbag: BagWriter | None = None
        self._window: tuple[int, int] | None = None
        self._prebuf: list[tuple[str, int, bytes]] = []
        self._seen_end = False
        self._taken_ns: int | None = None
        self._target: float | None = None
        self._step_ns = 0
        self._start_m = 0.0
        self._last_seq: int | None = None
        self._lost = 0
        self._n_window = 0
        self._executor = EventsExecutor()
        self._executor.add_node(self)
        self._spinning = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self._svc_thread = threading.Thread(target=self._spin_services, daemon=True)
        self._svc_thread.start()

    def _spin(self) -> None:
        while self._spinning and rclpy.ok():
            self._executor.spin_once(timeout_sec=0.05)

    def _spin_services(self) -> None:
        while self._spinning and rclpy.ok():
            self._svc_executor.spin_once(timeout_sec=0.05)

    # ------------------------------------------------------------------ plumbing
    def _wait(self, future: Any, timeout_s: float, what: str) -> Any:
        deadline = time.monotonic() + timeout_s
        while not future.done():
            if time.monotonic() > deadline:
                raise TunerError(f'{what}: no answer within {timeout_s} s')
            time.sleep(0.002)
        return future.result()

    def wait_for_axis(self, timeout_s: float = 20.0) -> None:
        """Block until states arrive, the controller's parameter services and the setpoint
        subscription are up."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if (self._last_state is not None and self._params.services_are_ready()
                    and self._sp_pub.get_subscription_count() > 0):
                return
            time.sleep(0.05)
        missing = [w for w, ok in (('state', self._last_state is not None),
                                   ('controller parameters', self._params.services_are_ready()),
                                   ('setpoint subscriber', self._sp_pub.get_subscription_count()))
                   if not ok]
        raise TunerError(f'axis {self.ns or "/"!r} not ready after {timeout_s} s: '
                         f'missing {missing}')

    def set_gains(self, values: Mapping[str, Any], timeout_s: float = 20.0) -> tuple[bool, str]:
        """Set controller parameters in one ``set_parameters_atomically`` call.

        Returns ``(successful, reason)``; a refusal is not an exception.
        """
        params = [Parameter(k, value=v) for k, v in values.items()]
        result = self._wait(self._params.set_parameters_atomically(params), timeout_s,
                            'set_parameters_atomically')
        return bool(result.result.successful), str(result.result.reason)

    def get_params(self, names: list[str], timeout_s: float = 20.0) -> dict[str, Any]:
        """Read controller parameters."""
        result = self._wait(self._params.get_parameters(names), timeout_s, 'get_parameters')
        return {n: Parameter.from_parameter_msg(ParameterMsg(name=n, value=v)).value
                for n, v in zip(names, result.values)}

    def has_reset(self) -> bool:
        """Whether the axis offers the sim's ``plant_sim/reset`` service."""
        return self._reset.wait_for_service(timeout_sec=2.0)

    def reset_axis(self, settle_timeout_s: float = 5.0) -> str:
        """Reset the plant through ``plant_sim/reset`` if offered, else wait for rest."""
        if self._reset.wait_for_service(timeout_sec=2.0):
            res = self._wait(self._reset.call_async(Reset.Request()), 20.0, 'plant reset')
            if not res.success:
                raise TunerError(f'plant reset refused: {res.message}')
            return res.message
        deadline = time.monotonic() + settle_timeout_s
        while time.monotonic() < deadline:
            s = self._last_state
            if s is not None and abs(s.velocity) < 1e-3:
                return 'no reset service: axis at rest'
            time.sleep(0.01)
        raise TunerError(f'axis did not come to rest within {settle_timeout_s} s')

    def publish_setpoint(self, position: float, stamp: Any = None) -> None:
        """Publish a setpoint stamped ``stamp`` (default: the node's clock)."""
        msg = PositionSetpoint(position=float(position))
        msg.header.stamp = self.get_clock().now().to_msg() if stamp is None else stamp
        self._sp_pub.publish(msg)
        with self._lock:
            self._record('setpoint', msg)
        self._last_r = float(position)

    def wait_for_rest(self, position_m: float, *, tol_m: float = 1e-3,
                      tol_m_s: float = 5e-3, timeout_s: float = 2.0) -> bool:
        """Block until the axis is within ``tol_m`` [m] of ``position_m`` and slower than
        ``tol_m_s`` [m/s]; False after ``timeout_s`` [s, wall] (not an error)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            s = self._last_state
            if s is not None and abs(s.position - position_m) <= tol_m \
                    and abs(s.velocity) <= tol_m_s:
                return True
            time.sleep(0.002)
        return False

    def confirm_setpoint(self, position: float, timeout_s: float = 5.0,
                         repeat_s: float = 0.2) -> None:
        """Publish the setpoint ``position`` [m] and block until the controller reports it.

        The controller's ``controller_state.setpoint`` must equal ``position``: this proves
        the whole loop (setpoint in, diagnostics out) is matched, which
        :meth:`wait_for_axis` cannot (a publisher may see a subscription before that
        subscription accepts its samples, so the first setpoints can arrive late). The
        setpoint is published again every ``repeat_s`` [s, wall] until confirmed.

        Raises
        ------
        TunerError
            Not confirmed within ``timeout_s`` [s, wall].
        """
        target = float(position)
        deadline = time.monotonic() + timeout_s
        next_publish = 0.0
        while self._diag_setpoint != target:
            now = time.monotonic()
            if now > deadline:
                msg = (f'{self.ns or "/"}: the controller did not confirm the setpoint '
                       f'{target!r} m within {timeout_s} s (last seen: {self._diag_setpoint!r})')
                raise TunerError(msg)
            if now >= next_publish:
                last = self._last_state
                self.publish_setpoint(target, last.header.stamp if last is not None else None)
                next_publish = now + repeat_s
            time.sleep(0.002)

    # ------------------------------------------------------------------ callbacks
    def _record(self, topic: str, msg: Any) -> None:
        # log time = the message's source stamp: exact in lockstep, where /clock is coarse
        with self._lock:
            stamp = stamp_ns(msg.header.stamp)
            if self._bag is not None:
                self._bag.write_cdr(topic, serialize_message(msg), stamp)
            if self._wbag is not None:
                self._record_window(topic, msg, stamp)

    def _on_diag(self, msg: ControllerState) -> None:
        self._diag_setpoint = float(msg.setpoint)
        if (self._profile is not None and self._taken_t is None and self._t0_ns is not None
                and self._diag_setpoint == self._last_r):
            stamp = stamp_ns(msg.header.stamp)
            self._taken_t = (stamp - self._t0_ns) * 1e-9
        self._record('controller_state', msg)
        if self._bag is not None and self._profile is not None:
            if msg.saturated:
                self._sat_run_ns += 1_000_000
                if self._sat_run_ns * 1e-9 > self._limits.max_saturated_s:
                    self._abort = f'saturated for more than {self._limits.max_saturated_s} s'
            else:
                self._sat_run_ns = 0

    def _on_state(self, msg: ActuatorState) -> None:
        self._last_state = msg
        if self._wbag is not None:
            self._record('state', msg)
        if self._bag is None or self._profile is None:
            return
        with self._lock:
            self._record('state', msg)
            stamp = stamp_ns(msg.header.stamp)
            if msg.status & ActuatorState.STATUS_UNCOMMANDED:
                self._invalid = UNCOMMANDED.format(t=stamp * 1e-9)
            if self._t0_ns is None:
                self._t0_ns = stamp
            self._n_states += 1
            t = (stamp - self._t0_ns) * 1e-9
            self._t_last = t
            r = self._profile(t)
            if r != self._last_r:
                self.publish_setpoint(r, msg.header.stamp)
                self._r_change_t = self._r_publish_t = t
                self._taken_t = None
            elif self._setpoint_timeout_s is not None and self._diag_setpoint != r:
                if t - self._r_change_t > self._setpoint_timeout_s:
                    self._invalid = (f'the controller did not take the setpoint {r!r} m within '
                                     f'{self._setpoint_timeout_s} s (state time)')
                elif t - self._r_publish_t >= 0.005:  # again, in case the sample was lost
                    self.publish_setpoint(r, msg.header.stamp)
                    self._r_publish_t = t
            lim = self._limits
            if not (math.isfinite(msg.position) and abs(r - msg.position)
                    <= abs(self._step_size) + lim.max_error_m):
                self._abort = f'position {msg.position!r} m left the band around {r} m'
            for p in (msg.pressure_1, msg.pressure_2):
                if not (lim.min_pressure_pa <= p <= lim.max_pressure_pa):
                    self._abort = f'pressure {p!r} Pa outside the safety band'

    # ------------------------------------------------------------------ episodes
    def _wait_episode(self, running: Callable[[], bool], wall_timeout_s: float
                      ) -> tuple[str, bool, bool]:
        """Wait while ``running()``; ``(message, completed, valid)`` of the episode."""
        deadline = time.monotonic() + wall_timeout_s
        while running():
            if self._invalid:
                return f'invalid: {self._invalid}', False, False
            if self._abort:
                return f'aborted: {self._abort}', False, True
            if time.monotonic() > deadline:
                return f'wall timeout after {wall_timeout_s} s', False, True
            time.sleep(0.002)
        return 'completed', True, True

    def run_episode(self, profile: Profile, duration_s: float, bag_path: Path | str | None,
                    *, storage: str = 'mcap', step_size_m: float = 0.0,
                    limits: SafetyLimits | None = None, wall_timeout_s: float = 120.0,
                    setpoint_timeout_s: float | None = None,
                    after_change_s: float | None = None,
                    confirm_timeout_s: float | None = 5.0) -> EpisodeResult:
        """Drive ``profile`` for ``duration_s`` of state time, recording to ``bag_path``.

        With ``setpoint_timeout_s`` [s, state time], every setpoint change must show up in
        the controller's ``controller_state.setpoint`` within that time (it is republished
        every 5 ms until it does), else the episode stops with ``valid=False``. With
        ``after_change_s`` [s, state time] the recording goes on at least that long after
        the controller took the last setpoint change: the runner sees the states late when
        it falls behind the lockstep sim, so its setpoints reach the controller late, and
        this keeps the recorded response after the step as long as asked.

        Before recording, the first setpoint ``profile(0.0)`` is confirmed
        (:meth:`confirm_setpoint`, ``confirm_timeout_s`` [s, wall]; None skips it): right
        after start-up the first setpoints can arrive late, and an episode would then record
        an axis that ignores its setpoint.
        """
        if confirm_timeout_s is not None:
            self.confirm_setpoint(profile(0.0), timeout_s=confirm_timeout_s)
        self._limits = limits or SafetyLimits()
        self._step_size = step_size_m
        self._abort = None
        self._sat_run_ns = 0
        self._n_states = 0
        self._t0_ns = None
        self._t_last = 0.0
        self._last_r = None
        self._setpoint_timeout_s = setpoint_timeout_s
        self._r_change_t = self._r_publish_t = 0.0
        self._invalid = None
        self._taken_t = None

        def running() -> bool:
            if self._t_last < duration_s:
                return True
            if after_change_s is None:
                return False
            return self._taken_t is None or self._t_last < self._taken_t + after_change_s
        bag = BagWriter(bag_path, storage=storage, namespace=self.ns) if bag_path else None
        with self._lock:
            self._bag = bag
            self._profile = profile
            # stamp the first setpoint in the states' time base (the last state's stamp), not
            # the node's clock: with several axes (each its own sim clock) or wall time in the
            # runner, the node clock may lie ahead of this axis' stamps and the setpoint would
            # then be logged after the states it applies to
            last = self._last_state
        self.publish_setpoint(profile(0.0), last.header.stamp if last is not None else None)
        try:
            message, completed, valid = self._wait_episode(running, wall_timeout_s)
        finally:
            with self._lock:
                self._profile = None
                self._bag = None
                path = bag.close() if bag else None
        return EpisodeResult(bag=path, completed=completed, message=message,
                             n_states=self._n_states, duration_s=self._t_last, valid=valid)

    def _record_window(self, topic: str, msg: Any, stamp: int) -> None:
        """Keep a message of a :meth:`run_reset_step` episode if stamped inside its window."""
        if self._window is None:  # reset not answered yet: keep until the window is known
            self._prebuf.append((topic, stamp, serialize_message(msg)))
            return
        lo, hi = self._window
        if lo <= stamp <= hi:
            self._wbag.write_cdr(topic, serialize_message(msg), stamp)  # type: ignore[union-attr]
            if topic == 'state':
                self._n_window += 1
                if msg.status & ActuatorState.STATUS_UNCOMMANDED and self._invalid is None:
                    self._invalid = UNCOMMANDED.format(t=stamp * 1e-9)
                if self._last_seq is not None and msg.sequence != self._last_seq + 1:
                    self._lost += 1
                self._last_seq = msg.sequence
                lim = self._limits
                r = self._target if stamp >= self._step_ns else self._start_m
                if not (math.isfinite(msg.position)
                        and abs(r - msg.position) <= abs(self._step_size) + lim.max_error_m):
                    self._abort = f'position {msg.position!r} m left the band around {r} m'
                for p in (msg.pressure_1, msg.pressure_2):
                    if not (lim.min_pressure_pa <= p <= lim.max_pressure_pa):
                        self._abort = f'pressure {p!r} Pa outside the safety band'
            elif (topic == 'controller_state' and self._taken_ns is None
                  and msg.setpoint == self._target):
                self._taken_ns = stamp
        if topic == 'state' and stamp >= hi:
            self._seen_end = True

    def run_reset_step(self, start_m: float, step_m: float, hold_s: float, episode_s: float,
                       bag_path: Path | str, *, storage: str = 'mcap',
                       limits: SafetyLimits | None = None, wall_timeout_s: float = 120.0
                       ) -> EpisodeResult:
        """A deterministic step episode on a sim that offers ``plant_sim/reset``.

        The plant is reset; its first state after the reset (stamp ``t_r``, named in the
        service's answer) carries ``STATUS_RESET``, so the controller starts from clean
        filters. The setpoints go out at once, stamped ``t_r`` (``start_m``) and
        ``t_r + hold_s`` (``start_m + step_m``); the controller applies each from the state with
        that stamp. The bag keeps exactly the messages stamped in
        ``[t_r, t_r + hold_s + episode_s]``. The episode then does not depend on how far this
        node lags behind a lockstep sim, as long as no message is lost (pace the sim with
        ``lockstep_max_rtf`` if this node cannot keep up). ``valid`` is False if the
        controller took the step at another instant (the setpoint came too late).
        """
        self._limits = limits or SafetyLimits()
        self._step_size, self._start_m = step_m, start_m
        self._abort, self._invalid, self._seen_end, self._taken_ns = None, None, False, None
        self._last_seq, self._lost, self._n_window = None, 0, 0
        self._target = float(start_m + step_m)
        bag = BagWriter(bag_path, storage=storage, namespace=self.ns)
        with self._lock:
            self._window, self._prebuf, self._wbag = None, [], bag
        message, completed, valid = 'completed', True, True
        try:
            if not self._reset.wait_for_service(timeout_sec=2.0):
                raise TunerError(f'{self.ns or "/"}: no plant_sim/reset service')
            res = self._wait(self._reset.call_async(Reset.Request()), 20.0, 'plant reset')
            if not res.success:
                raise TunerError(f'plant reset refused: {res.message!r}')
            t_r = stamp_ns(res.first_stamp)
            self._step_ns = t_r + round(hold_s * 1e9)
            t_end = self._step_ns + round(episode_s * 1e9)
            for position, t in ((start_m, t_r), (self._target, self._step_ns)):
                msg = PositionSetpoint(position=float(position))
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
                self._sp_pub.publish(msg)
                with self._lock:
                    bag.write_cdr('setpoint', serialize_message(msg), t)
            with self._lock:
                early = sorted(self._prebuf, key=lambda item: item[1])
                self._window, self._prebuf = (t_r, t_end), []
                for topic, t, data in early:
                    if t_r <= t <= t_end:
                        bag.write_cdr(topic, data, t)
            message, completed, valid = self._wait_episode(lambda: not self._seen_end,
                                                           wall_timeout_s)
            time.sleep(0.05)  # the command and diagnostics of the last state
            if completed and self._invalid:
                valid, message = False, f'invalid: {self._invalid}'
            elif completed and self._taken_ns != self._step_ns:
                valid = False
                message = (f'invalid: the controller took the step at t_ns={self._taken_ns}, '
                           f'not at the scheduled {self._step_ns}')
            elif completed and self._lost:
                valid = False
                message = (f'invalid: {self._lost} gap(s) in the state sequence (this node lost '
                           'states: pace the sim with lockstep_max_rtf)')
        finally:
            with self._lock:
                self._wbag, self._window, self._prebuf = None, None, []
                path = bag.close()
        return EpisodeResult(bag=path, completed=completed, message=message,
                             n_states=self._n_window, duration_s=hold_s + episode_s,
                             valid=valid)

    def close(self) -> None:
        """Stop spinning and destroy the nodes."""
        self._spinning = False
        self._thread.join(timeout=2.0)
        self._svc_thread.join(timeout=2.0)
        self._executor.shutdown(timeout_sec=1.0)
        self._svc_executor.shutdown(timeout_sec=1.0)
        self._svc.destroy_node()
        self.destroy_node()


__all__ = ['EpisodeRunner', 'EpisodeResult', 'SafetyLimits', 'profile_function', 'step_profile']
