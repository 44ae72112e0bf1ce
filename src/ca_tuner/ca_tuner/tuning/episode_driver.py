"""Driving and recording the episodes of one axis, free of ROS: what the episode runner does.

:class:`EpisodeDriver` is the part of :class:`~ca_tuner.ros.episode_node.EpisodeRunner` that
needs no ROS. It keeps the axis' last state and the setpoint the controller last reported,
writes the messages of a running episode to its bag (:class:`~ca_tuner.bags.io.BagWriter`, the
log time of a message is its header stamp), feeds them to the monitors of
:mod:`ca_tuner.tuning.episode_monitor` and waits for their verdict; it confirms a setpoint,
waits for the axis to rest and resets it. The ROS shell subclasses it, supplies the primitives
(:meth:`EpisodeDriver._send_setpoint`, :meth:`~EpisodeDriver._serialize`,
:meth:`~EpisodeDriver._call_reset`, :meth:`~EpisodeDriver._links_ready`,
:meth:`~EpisodeDriver.has_reset`, :meth:`~EpisodeDriver.plant_is_lockstep`) and hands the
messages of its subscriptions to :meth:`~EpisodeDriver.on_state`,
:meth:`~EpisodeDriver.on_controller_state` and :meth:`~EpisodeDriver.on_valve_command` (from
its spinning thread; the episodes run in the caller's thread, the two share a lock).

Messages are the ``pneu_msgs`` objects, read duck-typed (``header.stamp``, ``position``,
``velocity`` of a state; ``setpoint``, ``saturated``, ``safe_reason`` of a controller state).
Stamps are integer nanoseconds, the time base of an episode is the state stamps; the waits are
polled on the steady wall clock (``timeout_s`` [s, wall]).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ca_tuner.bags.io import BagWriter, stamp_ns
from ca_tuner.errors import TunerError
from ca_tuner.tuning.episode_monitor import (
    EpisodeMonitor,
    EpisodeResult,
    Profile,
    ProfileMonitor,
    SafetyLimits,
    StepWindowMonitor,
    Verdict,
)
from ca_tuner.tuning.rest import RestCriterion, RestWatch

__all__ = ['COMMAND_DRAIN_S', 'EpisodeDriver', 'until', 'wait_episode']

#: wall time [s] an ended reset-step episode waits for the commands of its last states
COMMAND_DRAIN_S = 2.0


def until(condition: Callable[[], bool], timeout_s: float, period_s: float) -> bool:
    """Poll ``condition`` every ``period_s`` [s] for at most ``timeout_s`` [s, wall]; whether
    it became true.

    >>> until(lambda: True, 0.0, 0.01), until(lambda: False, 0.02, 0.01)
    (False, False)
    >>> until(lambda: True, 1.0, 0.01)
    True
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(period_s)
    return False


def wait_episode(running: Callable[[], bool], monitor: EpisodeMonitor,
                 wall_timeout_s: float) -> Verdict:
    """Wait while ``running()``: ``(message, completed, valid)`` of the episode, the
    monitor's verdict as soon as it has one, a wall timeout after ``wall_timeout_s`` [s]
    (completed False, valid)."""
    deadline = time.monotonic() + wall_timeout_s
    while running():
        verdict = monitor.verdict()
        if verdict is not None:
            return verdict
        if time.monotonic() > deadline:
            return f'wall timeout after {wall_timeout_s} s', False, True
        time.sleep(0.002)
    return 'completed', True, True


class EpisodeDriver:
    """Episodes on the axis of namespace ``ns`` (module docstring); subclassed by the ROS
    shell, which supplies the primitives."""

    def __init__(self, ns: str = '') -> None:
        self.ns = ns.rstrip('/')
        self._lock = threading.RLock()
        self._last_state: Any = None
        self._diag_setpoint: float | None = None
        # run_episode: the bag and the monitor of the profile episode
        self._bag: BagWriter | None = None
        self._monitor: ProfileMonitor | None = None
        # run_reset_step: the bag, the monitor of its window, messages before the window is known
        self._wbag: BagWriter | None = None
        self._step: StepWindowMonitor | None = None
        self._prebuf: list[tuple[str, int, Any]] = []
        # wait_still: the rest watch fed by every state
        self._rest: RestWatch | None = None

    # ------------------------------------------------------------------ primitives
    def _send_setpoint(self, position_m: float, stamp_ns: int | None) -> Any:
        """Publish a setpoint ``position_m`` [m] stamped ``stamp_ns`` [ns] (None: the node's
        clock now), without recording it; the message published."""
        raise NotImplementedError

    def _serialize(self, msg: Any) -> bytes:
        """The CDR bytes of a message (what the bag stores)."""
        raise NotImplementedError

    def _call_reset(self) -> tuple[bool, str, int]:
        """Call the sim's ``plant_sim/reset`` service (resent while unanswered):
        ``(success, message, stamp of the first state after the reset [ns])``."""
        raise NotImplementedError

    def _links_ready(self) -> Mapping[str, bool]:
        """Readiness of the links to the axis beside the states, by name (the controller's
        parameter services, the setpoint subscription)."""
        raise NotImplementedError

    def has_reset(self) -> bool:
        """Whether the axis offers the sim's ``plant_sim/reset`` service."""
        raise NotImplementedError

    def plant_is_lockstep(self) -> bool:
        """Whether the axis is the sim in lockstep (False for a real driver)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ messages in
    def _record(self, topic: str, msg: Any) -> None:
        """Write ``msg`` to the running episode's bag, at its stamp (exact in lockstep, where
        the clock is coarse); a reset-step episode keeps what lies in its window and holds
        back what comes before the window is known."""
        with self._lock:
            stamp = stamp_ns(msg.header)
            if self._bag is not None:
                self._bag.write_cdr(topic, self._serialize(msg), stamp)
            if self._wbag is not None and self._step is not None:
                keep = self._step.keep(topic, msg, stamp)
                if keep is None:  # reset not answered yet: keep until the window is known
                    self._prebuf.append((topic, stamp, msg))
                elif keep:
                    self._wbag.write_cdr(topic, self._serialize(msg), stamp)

    def on_valve_command(self, msg: Any) -> None:
        """A ``valve_command`` message of the axis."""
        self._record('valve_command', msg)

    def on_controller_state(self, msg: Any) -> None:
        """A ``controller_state`` message: the setpoint the controller reports, the profile
        monitor's checks."""
        self._diag_setpoint = float(msg.setpoint)
        monitor = self._monitor
        if monitor is not None:
            monitor.on_controller_state(self._diag_setpoint, bool(msg.saturated),
                                        stamp_ns(msg.header), int(msg.safe_reason))
        self._record('controller_state', msg)

    def on_state(self, msg: Any) -> None:
        """A ``state`` message: the last state; in a profile episode the monitor's checks and
        the setpoint it asks for, published stamped like the state."""
        self._last_state = msg
        rest = self._rest
        if rest is not None:
            rest.on_state(float(msg.position), float(msg.velocity), stamp_ns(msg.header))
        if self._wbag is not None:
            self._record('state', msg)
        with self._lock:
            monitor = self._monitor
            if monitor is None:
                return
            self._record('state', msg)
            r = monitor.on_state(msg, stamp_ns(msg.header), self._diag_setpoint)
            if r is not None:
                self.publish_setpoint(r, msg.header.stamp)

    # ------------------------------------------------------------------ axis
    def publish_setpoint(self, position: float, stamp: Any = None) -> None:
        """Publish a setpoint stamped ``stamp`` (a header stamp; default: the node's clock),
        recorded like the axis' messages."""
        t_ns = None if stamp is None else int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        msg = self._send_setpoint(float(position), t_ns)
        with self._lock:
            self._record('setpoint', msg)

    def _last_stamp(self) -> Any:
        """Header stamp of the last state, None before the first."""
        last = self._last_state
        return last.header.stamp if last is not None else None

    def wait_for_axis(self, timeout_s: float = 20.0) -> None:
        """Block until states arrive and the links are up (:meth:`_links_ready`).

        Raises
        ------
        TunerError
            Not ready within ``timeout_s`` [s, wall], naming what is missing.
        """
        def ready() -> dict[str, bool]:
            return {'state': self._last_state is not None, **self._links_ready()}

        if until(lambda: all(ready().values()), timeout_s, 0.05):
            return
        missing = [what for what, ok in ready().items() if not ok]
        raise TunerError(f'axis {self.ns or "/"!r} not ready after {timeout_s} s: '
                         f'missing {missing}')

    def reset_axis(self, settle_timeout_s: float = 5.0) -> str:
        """Reset the plant through ``plant_sim/reset`` if offered, else wait (at most
        ``settle_timeout_s`` [s, wall]) for it to rest (slower than 1 mm/s); what happened.

        Raises
        ------
        TunerError
            The reset was refused, or the axis did not come to rest.
        """
        if self.has_reset():
            success, message, _ = self._call_reset()
            if not success:
                raise TunerError(f'plant reset refused: {message}')
            return message

        def at_rest() -> bool:
            s = self._last_state
            return s is not None and abs(s.velocity) < 1e-3

        if until(at_rest, settle_timeout_s, 0.01):
            return 'no reset service: axis at rest'
        raise TunerError(f'axis did not come to rest within {settle_timeout_s} s')

    def wait_for_rest(self, position_m: float, *, tol_m: float = 1e-3,
                      tol_m_s: float = 5e-3, timeout_s: float = 2.0) -> bool:
        """Block until the axis is within ``tol_m`` [m] of ``position_m`` and slower than
        ``tol_m_s`` [m/s]; False after ``timeout_s`` [s, wall] (not an error)."""
        def at_rest() -> bool:
            s = self._last_state
            return (s is not None and abs(s.position - position_m) <= tol_m
                    and abs(s.velocity) <= tol_m_s)
        return until(at_rest, timeout_s, 0.002)

    def wait_still(self, position_m: float, criterion: RestCriterion, timeout_s: float
                   ) -> bool:
        """Block until the axis has been still at ``position_m`` [m] as ``criterion`` says
        (every state judged, on its stamp: :class:`~ca_tuner.tuning.rest.RestWatch`); False
        after ``timeout_s`` [s, wall] (not an error)."""
        watch = RestWatch(position_m, criterion)
        self._rest = watch
        try:
            return until(lambda: watch.still, timeout_s, 0.002)
        finally:
            self._rest = None

    def confirm_setpoint(self, position: float, timeout_s: float = 5.0,
                         repeat_s: float = 0.2) -> None:
        """Publish the setpoint ``position`` [m] and block until the controller reports it.

        The controller's ``controller_state.setpoint`` must equal ``position``: this proves
        the whole loop (setpoint in, diagnostics out) is matched, which
        :meth:`wait_for_axis` cannot (a publisher may see a subscription before that
        subscription accepts its samples, so the first setpoints can arrive late). The
        setpoint is published again every ``repeat_s`` [s, wall] until confirmed, stamped
        like the last state.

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
                self.publish_setpoint(target, self._last_stamp())
                next_publish = now + repeat_s
            time.sleep(0.002)

    # ------------------------------------------------------------------ episodes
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
            self.publish_setpoint(first, self._last_stamp())
        try:
            message, completed, valid = wait_episode(monitor.running, monitor, wall_timeout_s)
        finally:
            with self._lock:
                self._monitor, self._bag = None, None
                path = bag.close() if bag else None
        return EpisodeResult(bag=path, completed=completed, message=message,
                             n_states=monitor.n_states, duration_s=monitor.t_s, valid=valid)

    def run_reset_step(self, start_m: float, step_m: float, hold_s: float, episode_s: float,
                       bag_path: Path | str, *, storage: str = 'mcap',
                       limits: SafetyLimits | None = None, wall_timeout_s: float = 120.0,
                       confirm_timeout_s: float = 5.0) -> EpisodeResult:
        """A deterministic step episode on a sim that offers ``plant_sim/reset``.

        First the controller must report ``start_m`` as its setpoint
        (:meth:`confirm_setpoint`, ``confirm_timeout_s`` [s, wall]; an invalid episode if it
        does not): a lockstep sim publishes its reset state from inside the reset service, so
        the controller answers the first states before the scheduled setpoints below reach it,
        with the setpoint it holds; one left at the target by the previous episode would take
        the step at the reset. Then the plant is reset; its first state after the reset
        (stamp ``t_r``, named in the service's answer) carries ``STATUS_RESET``, so the
        controller starts from clean filters. The setpoints go out at once, stamped ``t_r``
        (``start_m``) and ``t_r + hold_s`` (``start_m + step_m``); the controller applies each
        from the state with that stamp. The bag keeps exactly the messages stamped in
        ``[t_r, t_r + hold_s + episode_s]``. The episode then does not depend on how far this
        node lags behind a lockstep sim, as long as no message is lost (pace the sim with
        ``lockstep_max_rtf`` if this node cannot keep up). ``valid`` is False if the
        controller took the step at another instant (the setpoint came too late); the rules
        are :class:`~ca_tuner.tuning.episode_monitor.StepWindowMonitor`'s. On a lockstep sim
        the end waits up to :data:`COMMAND_DRAIN_S` for the commands of the last states.
        """
        if not self.has_reset():
            raise TunerError(f'{self.ns or "/"}: no plant_sim/reset service')
        try:
            self.confirm_setpoint(start_m, timeout_s=confirm_timeout_s)
        except TunerError as err:
            return EpisodeResult(bag=None, completed=False, message=f'invalid: {err}',
                                 n_states=0, duration_s=0.0, valid=False)
        monitor = StepWindowMonitor(start_m, step_m, hold_s, episode_s, limits,
                                    commands_required=self.plant_is_lockstep())
        bag = BagWriter(bag_path, storage=storage, namespace=self.ns)
        with self._lock:
            self._step, self._prebuf, self._wbag = monitor, [], bag
        message, completed, valid = 'completed', True, True
        try:
            success, answer, t_r = self._call_reset()
            if not success:
                raise TunerError(f'plant reset refused: {answer!r}')
            step_ns, _ = monitor.schedule(t_r)
            for position, t in ((start_m, t_r), (monitor.target_m, step_ns)):
                msg = self._send_setpoint(float(position), t)
                with self._lock:
                    bag.write_cdr('setpoint', self._serialize(msg), t)
            with self._lock:
                early = sorted(self._prebuf, key=lambda item: item[1])
                monitor.open()
                self._prebuf = []
                for topic, t, early_msg in early:  # judged like the messages after them
                    if monitor.keep(topic, early_msg, t):
                        bag.write_cdr(topic, self._serialize(early_msg), t)
            verdict = wait_episode(lambda: not monitor.seen_end, monitor, wall_timeout_s)
            # the commands and diagnostics of the last states (the commands are counted)
            if monitor.commands_required:
                until(lambda: monitor.missing_commands == 0, COMMAND_DRAIN_S, 0.005)
            time.sleep(0.05)
            message, completed, valid = monitor.final(verdict)
        finally:
            with self._lock:
                self._wbag, self._step, self._prebuf = None, None, []
                path = bag.close()
        return EpisodeResult(bag=path, completed=completed, message=message,
                             n_states=monitor.n_states, duration_s=hold_s + episode_s,
                             valid=valid)
