"""Run episodes against a live axis over ROS: set gains, reset, drive setpoints, record a bag.

:class:`EpisodeRunner` is the ROS side shared by the ``tuner`` node, ``make demo`` and the
system tests. It talks only to what a real axis also offers (``state``, ``valve_command``,
``setpoint``, ``controller_state``, the controller's parameter services); the sim's
``plant_sim/reset`` service is used when it exists, otherwise the runner waits for the axis to
come to rest. The time base of an episode is the state stamps (sim time in lockstep). The
rules that judge an episode (safety aborts, invalid episodes, the reset-step window) are the
ROS-free monitors of :mod:`ca_tuner.tuning.episode_monitor`; this node feeds them the messages.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.serialization import serialize_message

from ca_tuner.bags.io import BagWriter
from ca_tuner.errors import TunerError
from ca_tuner.tuning.episode_monitor import (
    UNCOMMANDED,
    EpisodeMonitor,
    EpisodeResult,
    Profile,
    ProfileMonitor,
    SafetyLimits,
    StepWindowMonitor,
    Verdict,
    profile_function,
    step_profile,
)
from pneu_msgs.msg import ActuatorState, ControllerState, PositionSetpoint, ValveCommand
from pneu_msgs.srv import Reset
from pneu_util.resend import NoAnswer, call_until_answered
from pneu_util.stamps import stamp_ns

#: wall time [s] after which an unanswered service request is sent again
RESEND_S = 3.0
#: queue depth of the recorded streams [messages]
DEPTH = 10_000
#: wall time [s] an ended reset-step episode waits for the commands of its last states
COMMAND_DRAIN_S = 2.0


def _until(condition: Callable[[], bool], timeout_s: float, period_s: float) -> bool:
    """Poll ``condition`` every ``period_s`` [s] for at most ``timeout_s`` [s, wall]."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(period_s)
    return False


class EpisodeRunner(Node):
    """An rclpy node that drives episodes on one axis (namespace ``ns``).

    Spins in a background thread; the public methods block until done and are meant to be
    called from the main thread. The safety and validity rules are the ROS-free monitors of
    :mod:`ca_tuner.tuning.episode_monitor`.
    """

    def __init__(self, ns: str = '', *, use_sim_time: bool = True, name: str = 'episode_runner'
                 ) -> None:
        super().__init__(name, namespace=ns or '/',
                         parameter_overrides=[Parameter('use_sim_time', value=use_sim_time)])
        self.ns = ns.rstrip('/')
        self._lock = threading.RLock()
        self._last_state: ActuatorState | None = None
        self._diag_setpoint: float | None = None
        # run_episode: the bag and the monitor of the profile episode
        self._bag: BagWriter | None = None
        self._monitor: ProfileMonitor | None = None
        # run_reset_step: the bag, the monitor of its window, messages before the window is known
        self._wbag: BagWriter | None = None
        self._step: StepWindowMonitor | None = None
        self._prebuf: list[tuple[str, int, Any]] = []
        self._sp_pub = self.create_publisher(PositionSetpoint, 'setpoint', QoSProfile(depth=10))
        # best effort (matches any publisher) with deep queues (10 s at 1 kHz) so that a
        # runner starved of CPU for a while catches up instead of losing states
        deep = QoSProfile(depth=DEPTH, reliability=qos_profile_sensor_data.reliability)
        self.create_subscription(ActuatorState, 'state', self._on_state, deep)
        self.create_subscription(ValveCommand, 'valve_command',
                                 lambda m: self._record('valve_command', m), deep)
        self.create_subscription(ControllerState, 'controller_state', self._on_diag,
                                 QoSProfile(depth=DEPTH))
        # service clients live on a node of their own with its own executor thread: this node
        # is flooded by the 1 kHz streams (and lags behind a lockstep sim), answers must not
        self._svc = rclpy.create_node(f'{name}_services', namespace=ns or '/',
                                      parameter_overrides=[
                                          Parameter('use_sim_time', value=use_sim_time)])
        self._params = AsyncParameterClient(self._svc, f'{self.ns}/controller')
        self._reset = self._svc.create_client(Reset, f'{self.ns}/plant_sim/reset')
        self._plant_params = AsyncParameterClient(self._svc, f'{self.ns}/plant_sim')
        self._lockstep: bool | None = None
        # the standard executor for the few service answers (they are rare; speed does not
        # matter here): with the experimental EventsExecutor a fresh tuner was seen to get no
        # answer to seven requests in 20 s (the cause is not proven)
        self._svc_executor = SingleThreadedExecutor()
        self._svc_executor.add_node(self._svc)
        self._executor = EventsExecutor()
        self._executor.add_node(self)
        self._spinning = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self._svc_thread = threading.Thread(target=self._spin_services, daemon=True)
        self._svc_thread.start()

    def _spin(self) -> None:
        self._spin_loop(self._executor)

    def _spin_services(self) -> None:
        self._spin_loop(self._svc_executor)

    def _spin_loop(self, executor: Any) -> None:
        """Spin ``executor`` in this thread until :meth:`close`. An exception out of
        ``spin_once`` (rclpy raises InvalidHandle when an entity is destroyed while the
        executor waits on it) is logged and the loop goes on: a thread that ended here left
        the runner deaf (a service answer never arrived; seen as 'no answer within 20 s')."""
        while self._spinning and rclpy.ok():
            try:
                executor.spin_once(timeout_sec=0.05)
            except Exception as err:  # noqa: BLE001 - keep the runner alive, say why
                if not (self._spinning and rclpy.ok()):
                    return
                self.get_logger().warn(f'episode runner: spin_once failed: {err!r}',
                                       throttle_duration_sec=1.0)

    # ------------------------------------------------------------------ plumbing
    def _call(self, request: Callable[[], Any], timeout_s: float, what: str) -> Any:
        """The answer to ``request()``, sent again while unanswered (an answer can be lost
        on a busy machine; see :mod:`pneu_util.resend`)."""
        try:
            return call_until_answered(request, timeout_s, what, resend_s=RESEND_S,
                                       on_resend=self.get_logger().warn)
        except NoAnswer as err:
            raise TunerError(str(err)) from None

    def wait_for_axis(self, timeout_s: float = 20.0) -> None:
        """Block until states arrive, the controller's parameter services and the setpoint
        subscription are up."""
        if _until(lambda: (self._last_state is not None and self._params.services_are_ready()
                           and self._sp_pub.get_subscription_count() > 0), timeout_s, 0.05):
            return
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
        result = self._call(lambda: self._params.set_parameters_atomically(params), timeout_s,
                            'set_parameters_atomically')
        return bool(result.result.successful), str(result.result.reason)

    def get_params(self, names: list[str], timeout_s: float = 20.0) -> dict[str, Any]:
        """Read controller parameters."""
        result = self._call(lambda: self._params.get_parameters(names), timeout_s,
                            'get_parameters')
        return {n: Parameter.from_parameter_msg(ParameterMsg(name=n, value=v)).value
                for n, v in zip(names, result.values)}

    def plant_is_lockstep(self, timeout_s: float = 10.0) -> bool:
        """Whether the axis is the sim in lockstep (its ``clock_mode`` parameter; read once).
        False for an axis without the sim's parameters (a real driver)."""
        if self._lockstep is None:
            if not self._plant_params.wait_for_services(timeout_sec=2.0):
                self._lockstep = False
            else:
                res = self._call(lambda: self._plant_params.get_parameters(['clock_mode']),
                                 timeout_s, 'get_parameters of plant_sim')
                self._lockstep = res.values[0].string_value == 'lockstep'
        return self._lockstep

    def has_reset(self) -> bool:
        """Whether the axis offers the sim's ``plant_sim/reset`` service."""
        return self._reset.wait_for_service(timeout_sec=2.0)

    def reset_axis(self, settle_timeout_s: float = 5.0) -> str:
        """Reset the plant through ``plant_sim/reset`` if offered, else wait for rest."""
        if self._reset.wait_for_service(timeout_sec=2.0):
            res = self._call(lambda: self._reset.call_async(Reset.Request()), 20.0, 'plant reset')
            if not res.success:
                raise TunerError(f'plant reset refused: {res.message}')
            return str(res.message)
        if _until(lambda: self._last_state is not None and abs(self._last_state.velocity) < 1e-3,
                  settle_timeout_s, 0.01):
            return 'no reset service: axis at rest'
        raise TunerError(f'axis did not come to rest within {settle_timeout_s} s')

    def publish_setpoint(self, position: float, stamp: Any = None) -> None:
        """Publish a setpoint stamped ``stamp`` (default: the node's clock)."""
        msg = PositionSetpoint(position=float(position))
        msg.header.stamp = self.get_clock().now().to_msg() if stamp is None else stamp
        self._sp_pub.publish(msg)
        with self._lock:
            self._record('setpoint', msg)

    def wait_for_rest(self, position_m: float, *, tol_m: float = 1e-3,
                      tol_m_s: float = 5e-3, timeout_s: float = 2.0) -> bool:
        """Block until the axis is within ``tol_m`` [m] of ``position_m`` and slower than
        ``tol_m_s`` [m/s]; False after ``timeout_s`` [s, wall] (not an error)."""
        def at_rest() -> bool:
            s = self._last_state
            return (s is not None and abs(s.position - position_m) <= tol_m
                    and abs(s.velocity) <= tol_m_s)
        return _until(at_rest, timeout_s, 0.002)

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
            if self._wbag is not None and self._step is not None:
                keep = self._step.keep(topic, msg, stamp)
                if keep is None:  # reset not answered yet: keep until the window is known
                    self._prebuf.append((topic, stamp, msg))
                elif keep:
                    self._wbag.write_cdr(topic, serialize_message(msg), stamp)

    def _on_diag(self, msg: ControllerState) -> None:
        self._diag_setpoint = float(msg.setpoint)
        monitor = self._monitor
        if monitor is not None:
            monitor.on_controller_state(self._diag_setpoint, bool(msg.saturated),
                                        stamp_ns(msg.header.stamp), int(msg.safe_reason))
        self._record('controller_state', msg)

    def _on_state(self, msg: ActuatorState) -> None:
        self._last_state = msg
        if self._wbag is not None:
            self._record('state', msg)
        with self._lock:
            monitor = self._monitor
            if monitor is None:
                return
            self._record('state', msg)
            r = monitor.on_state(msg, stamp_ns(msg.header.stamp), self._diag_setpoint)
            if r is not None:
                self.publish_setpoint(r, msg.header.stamp)

    # ------------------------------------------------------------------ episodes
    @staticmethod
    def _wait_episode(running: Callable[[], bool], monitor: EpisodeMonitor,
                      wall_timeout_s: float) -> Verdict:
        """Wait while ``running()``; ``(message, completed, valid)`` of the episode."""
        deadline = time.monotonic() + wall_timeout_s
        while running():
            verdict = monitor.verdict()
            if verdict is not None:
                return verdict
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
        this keeps the recorded response after the step as long as asked. The rules are
        :class:`~ca_tuner.tuning.episode_monitor.ProfileMonitor`'s.

        Before recording, the first setpoint ``profile(0.0)`` is confirmed
        (:meth:`confirm_setpoint`, ``confirm_timeout_s`` [s, wall]; None skips it): right
        after start-up the first setpoints can arrive late, and an episode would then record
        an axis that ignores its setpoint.
        """
        first = profile(0.0)
        if confirm_timeout_s is not None:
            self.confirm_setpoint(first, timeout_s=confirm_timeout_s)
        monitor = ProfileMonitor(profile, duration_s, published_m=first, limits=limits,
                                 step_size_m=step_size_m, setpoint_timeout_s=setpoint_timeout_s,
                                 after_change_s=after_change_s)
        bag = BagWriter(bag_path, storage=storage, namespace=self.ns) if bag_path else None
        with self._lock:
            self._bag, self._monitor = bag, monitor
            # stamp the first setpoint in the states' time base (the last state's stamp), not
            # the node's clock: with several axes (each its own sim clock) or wall time in the
            # runner, the node clock may lie ahead of this axis' stamps and the setpoint would
            # then be logged after the states it applies to
            last = self._last_state
            self.publish_setpoint(first, last.header.stamp if last is not None else None)
        try:
            message, completed, valid = self._wait_episode(monitor.running, monitor,
                                                           wall_timeout_s)
        finally:
            with self._lock:
                self._monitor, self._bag = None, None
                path = bag.close() if bag else None
        return EpisodeResult(bag=path, completed=completed, message=message,
                             n_states=monitor.n_states, duration_s=monitor.t_s, valid=valid)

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
        controller took the step at another instant (the setpoint came too late); the rules
        are :class:`~ca_tuner.tuning.episode_monitor.StepWindowMonitor`'s.
        """
        monitor = StepWindowMonitor(start_m, step_m, hold_s, episode_s, limits,
                                    commands_required=self.plant_is_lockstep())
        bag = BagWriter(bag_path, storage=storage, namespace=self.ns)
        with self._lock:
            self._step, self._prebuf, self._wbag = monitor, [], bag
        message, completed, valid = 'completed', True, True
        try:
            if not self._reset.wait_for_service(timeout_sec=2.0):
                raise TunerError(f'{self.ns or "/"}: no plant_sim/reset service')
            res = self._call(lambda: self._reset.call_async(Reset.Request()), 20.0, 'plant reset')
            if not res.success:
                raise TunerError(f'plant reset refused: {res.message!r}')
            t_r = stamp_ns(res.first_stamp)
            step_ns, _ = monitor.schedule(t_r)
            for position, t in ((start_m, t_r), (monitor.target_m, step_ns)):
                msg = PositionSetpoint(position=float(position))
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
                self._sp_pub.publish(msg)
                with self._lock:
                    bag.write_cdr('setpoint', serialize_message(msg), t)
            with self._lock:
                early = sorted(self._prebuf, key=lambda item: item[1])
                monitor.open()
                self._prebuf = []
                for topic, t, early_msg in early:  # judged like the messages after them
                    if monitor.keep(topic, early_msg, t):
                        bag.write_cdr(topic, serialize_message(early_msg), t)
            verdict = self._wait_episode(lambda: not monitor.seen_end, monitor, wall_timeout_s)
            # the commands and diagnostics of the last states (the commands are counted)
            if monitor.commands_required:
                _until(lambda: monitor.missing_commands == 0, COMMAND_DRAIN_S, 0.005)
            time.sleep(0.05)
            message, completed, valid = monitor.final(verdict)
        finally:
            with self._lock:
                self._wbag, self._step, self._prebuf = None, None, []
                path = bag.close()
        return EpisodeResult(bag=path, completed=completed, message=message,
                             n_states=monitor.n_states, duration_s=hold_s + episode_s,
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


__all__ = ['UNCOMMANDED', 'EpisodeResult', 'EpisodeRunner', 'SafetyLimits', 'profile_function',
           'step_profile']
