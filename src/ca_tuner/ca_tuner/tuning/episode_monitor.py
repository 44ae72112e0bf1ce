"""Safety and validity of one online episode, judged from its messages (no ``rclpy``).

:class:`~ca_tuner.tuning.episode_driver.EpisodeDriver` (the ROS-free base of
:class:`~ca_tuner.ros.episode_node.EpisodeRunner`) feeds the monitors with the states and
controller states of an episode (the ``pneu_msgs`` objects, read duck-typed: ``position``,
``pressure_1``, ``pressure_2``, ``status``, ``sequence`` of a state; the stamps passed in as
integer ns), and asks them whether to stop:

* **abort** (the episode is scored as failed): the position left the band
  ``|r - y| <= |step| + max_error_m`` around the setpoint ``r``, a chamber pressure left
  ``[min_pressure_pa, max_pressure_pa]`` (one check, :meth:`SafetyLimits.violation`, for both
  episode kinds), the command stayed saturated longer than ``max_saturated_s``, timed by the
  controller states' stamps (:class:`SaturationTimer`), or the control law gave a non-finite
  command;
* **invalid** (the episode says nothing about the gains and is rerun): a state carries
  ``STATUS_UNCOMMANDED`` or ``STATUS_COMMANDERS``, the controller commanded 0 V instead of its
  control law (:meth:`EpisodeMonitor.check_controller`), it took a setpoint change too late or
  at another instant than scheduled, states are missing (sequence gaps,
  :func:`state_gap_reason`), or, in a reset-step episode on a lockstep sim, a state's valve
  command is missing from the recording (:meth:`EpisodeMonitor.missing_reason`).

:class:`ProfileMonitor` judges an episode that drives a setpoint profile as the states arrive
(``EpisodeRunner.run_episode``); :class:`StepWindowMonitor` a deterministic reset-step episode
whose messages are kept by their stamps (``EpisodeRunner.run_reset_step``). The first reason
found is the one reported. :class:`EpisodeResult` is the outcome of an episode;
:func:`step_profile` and :func:`profile_function` make setpoint profiles.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from ca_tuner.scoring.profile import Profile as SetpointProfile
from it2flc_controller.supervisor import SafeReason

#: ``pneu_msgs/msg/ActuatorState.STATUS_UNCOMMANDED`` (the cores do not import ``pneu_msgs``)
STATUS_UNCOMMANDED = 16
#: ``pneu_msgs/msg/ActuatorState.STATUS_COMMANDERS``: more than one commander on the valve
STATUS_COMMANDERS = 32
#: why an episode with a ``STATUS_COMMANDERS`` state is invalid
COMMANDERS = ('the valve refused every command at t = {t:.6f} s: more than one publisher on '
              'valve_command (STATUS_COMMANDERS)')
#: why an episode with a ``STATUS_UNCOMMANDED`` state is invalid
UNCOMMANDED = ('the plant advanced without the command of its state at t = {t:.6f} s '
               '(STATUS_UNCOMMANDED: a lockstep timeout, or no controller answered)')
#: setpoint republished this often while the controller has not taken it [s, state time]
REPUBLISH_S = 0.005

#: a setpoint profile: time since the episode's start [s] -> position [m]
Profile = Callable[[float], float]
#: ``(message, completed, valid)`` of an episode
Verdict = tuple[str, bool, bool]


def profile_function(profile: SetpointProfile, start_m: float = 0.0) -> Profile:
    """The setpoint function ``t -> start_m + profile.offset(t)`` of a closed-loop profile."""
    return lambda t: start_m + float(profile.offset(t))


def step_profile(start_m: float, size_m: float, step_time_s: float) -> Profile:
    """Hold ``start_m`` until ``step_time_s``, then ``start_m + size_m``."""
    return profile_function(SetpointProfile.step(size_m, step_time_s), start_m)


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


class State(Protocol):
    """What the monitors read of an ``ActuatorState``."""

    position: float
    pressure_1: float
    pressure_2: float
    status: int
    sequence: int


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

    def violation(self, reference_m: float, step_size_m: float, position_m: float,
                  pressures_pa: Iterable[float]) -> str | None:
        """Why a state at ``position_m`` [m] with chamber ``pressures_pa`` [Pa abs] aborts an
        episode whose setpoint is ``reference_m`` [m] and step ``step_size_m`` [m]; None if
        it is inside every band. A pressure outside its band is named before the position.

        >>> SafetyLimits().violation(0.1, 0.1, 0.26, (2e5, 3e5))
        'position 0.26 m left the band around 0.1 m'
        """
        reason = None
        if not (math.isfinite(position_m)
                and abs(reference_m - position_m) <= abs(step_size_m) + self.max_error_m):
            reason = f'position {position_m!r} m left the band around {reference_m} m'
        for p in pressures_pa:
            if not (self.min_pressure_pa <= p <= self.max_pressure_pa):
                reason = f'pressure {p!r} Pa outside the safety band'
        return reason


class SaturationTimer:
    """Length of the current run of saturated commands, from the controller states' stamps.

    A command is held until the next one, so at a saturated controller state stamped ``t``
    the run has lasted ``t - t_first + period``: ``t_first`` is the stamp of the run's first
    saturated state, ``period`` the interval since the previous controller state (0 for the
    first one). At any constant rate the run is too long at the same instant,
    ``t_first + max_saturated_s`` (to the rate's resolution).
    """

    def __init__(self, max_saturated_s: float) -> None:
        self.max_ns = round(max_saturated_s * 1e9)
        self._start_ns: int | None = None
        self._prev_ns: int | None = None

    def update(self, saturated: bool, stamp_ns: int) -> bool:
        """Feed one controller state; True if the saturated run is now longer than the
        limit."""
        period = 0 if self._prev_ns is None else stamp_ns - self._prev_ns
        self._prev_ns = stamp_ns
        if not saturated:
            self._start_ns = None
            return False
        if self._start_ns is None:
            self._start_ns = stamp_ns
        return stamp_ns - self._start_ns + period > self.max_ns


def state_gap_reason(t_s: ArrayLike, max_gap_s: float) -> str | None:
    """Why recorded states with times ``t_s`` [s] make an episode invalid (a gap longer than
    ``max_gap_s`` [s]: the runner lost them); None if they do not."""
    t = np.asarray(t_s, dtype=float)
    if t.size < 2:
        return None
    gap = float(np.max(np.diff(t)))
    if gap > max_gap_s:
        return f'invalid: {gap:.4f} s without states (the runner lost them)'
    return None


class EpisodeMonitor:
    """Abort and invalid reasons and counts of one episode, fed state by state.

    Parameters
    ----------
    limits : SafetyLimits, optional
        The safety limits (defaults: :class:`SafetyLimits`).
    step_size_m : float
        Step size of the episode, widens the position band [m].
    """

    def __init__(self, limits: SafetyLimits | None = None, step_size_m: float = 0.0) -> None:
        self.limits = limits or SafetyLimits()
        self.step_size_m = float(step_size_m)
        #: why the episode is aborted (scored as failed), None while it is not
        self.abort: str | None = None
        #: why the episode is invalid (to be rerun), None while it is not
        self.invalid: str | None = None
        #: states judged
        self.n_states = 0
        #: gaps in the state sequence numbers
        self.gaps = 0
        self._last_seq: int | None = None
        # stamps [ns] of judged states whose valve command was not seen yet, and of commands
        # seen before their state (the two topics arrive in either order)
        self._awaiting: set[int] = set()
        self._early: set[int] = set()

    def set_abort(self, reason: str) -> None:
        """Abort for ``reason`` unless already aborted."""
        if self.abort is None:
            self.abort = reason

    def set_invalid(self, reason: str) -> None:
        """Mark the episode invalid for ``reason`` unless already invalid."""
        if self.invalid is None:
            self.invalid = reason

    def check_state(self, state: State, stamp_ns: int, reference_m: float) -> None:
        """Judge one state stamped ``stamp_ns`` [ns] against the setpoint ``reference_m``
        [m]: ``STATUS_UNCOMMANDED``, sequence gap, safety bands."""
        self.n_states += 1
        if stamp_ns in self._early:
            self._early.discard(stamp_ns)
        else:
            self._awaiting.add(stamp_ns)
        if state.status & STATUS_UNCOMMANDED:
            self.set_invalid(UNCOMMANDED.format(t=stamp_ns * 1e-9))
        if state.status & STATUS_COMMANDERS:
            self.set_invalid(COMMANDERS.format(t=stamp_ns * 1e-9))
        seq = int(state.sequence)
        if self._last_seq is not None and seq != self._last_seq + 1:
            self.gaps += 1
        self._last_seq = seq
        reason = self.limits.violation(reference_m, self.step_size_m, float(state.position),
                                       (state.pressure_1, state.pressure_2))
        if reason is not None:
            self.set_abort(reason)

    def on_command(self, stamp_ns: int) -> None:
        """A valve command stamped ``stamp_ns`` [ns] (the stamp of the state it answers)."""
        if stamp_ns in self._awaiting:
            self._awaiting.discard(stamp_ns)
        else:
            self._early.add(stamp_ns)

    @property
    def missing_commands(self) -> int:
        """Judged states whose valve command has not been seen (yet)."""
        return len(self._awaiting)

    def missing_reason(self) -> str | None:
        """Why the judged states' commands make the episode invalid: some were not seen (the
        recorder lost them, so the recorded effort and the response disagree); None if all
        were seen."""
        if not self._awaiting:
            return None
        return (f'{len(self._awaiting)} of {self.n_states} state(s) without their valve command '
                f'in the recording, the first at t = {min(self._awaiting) * 1e-9:.6f} s '
                '(the recorder lost them)')

    def check_controller(self, safe_reason: int, stamp_ns: int) -> None:
        """Judge the ``safe_reason`` of a controller state stamped ``stamp_ns`` [ns]: a
        command the control law did not compute (0 V for a stale or bad state, no setpoint,
        shutdown) makes the episode invalid, it says nothing about the gains; a non-finite
        output of the control law aborts it (the gains failed). The notes (filters reset on a
        plant reset or a clock jump, command computed) are fine."""
        reason = SafeReason(safe_reason)
        if reason in (SafeReason.NONE, SafeReason.PLANT_RESET, SafeReason.CLOCK_JUMP):
            return
        text = f'the controller commanded 0 V at t = {stamp_ns * 1e-9:.6f} s ({reason.name})'
        if reason == SafeReason.NONFINITE_OUTPUT:
            self.set_abort(text)
        else:
            self.set_invalid(text)

    def verdict(self) -> Verdict | None:
        """``(message, completed, valid)`` if the episode must stop now (invalid before
        aborted), else None."""
        if self.invalid:
            return f'invalid: {self.invalid}', False, False
        if self.abort:
            return f'aborted: {self.abort}', False, True
        return None


class ProfileMonitor(EpisodeMonitor):
    """An episode that drives ``profile`` for ``duration_s`` of state time.

    The episode's time starts at the first state's stamp. Each state gives the setpoint
    ``profile(t)``; :meth:`on_state` returns the setpoint to publish (a change, or a republish
    every 5 ms while the controller has not taken it and ``setpoint_timeout_s`` is set). With
    ``setpoint_timeout_s`` [s, state time] a change the controller does not take within that
    time makes the episode invalid. With ``after_change_s`` [s, state time] the episode runs
    at least that long after the controller took the last change. ``published_m`` is the
    setpoint already published before the first state.
    """

    def __init__(self, profile: Profile, duration_s: float, *, published_m: float | None,
                 limits: SafetyLimits | None = None, step_size_m: float = 0.0,
                 setpoint_timeout_s: float | None = None,
                 after_change_s: float | None = None) -> None:
        super().__init__(limits, step_size_m)
        self.profile = profile
        self.duration_s = duration_s
        self.setpoint_timeout_s = setpoint_timeout_s
        self.after_change_s = after_change_s
        self.saturation = SaturationTimer(self.limits.max_saturated_s)
        #: stamp of the first state [ns]
        self.t0_ns: int | None = None
        #: time of the last state since the first [s]
        self.t_s = 0.0
        #: the setpoint last published [m]
        self.last_r = published_m
        #: when the controller took the last change [s], None while it has not
        self.taken_s: float | None = None
        self._change_s = self._publish_s = 0.0

    def on_state(self, state: State, stamp_ns: int, controller_setpoint_m: float | None
                 ) -> float | None:
        """Judge a state stamped ``stamp_ns`` [ns], with the controller's last reported
        setpoint ``controller_setpoint_m`` [m]; the setpoint to publish now [m], or None."""
        if self.t0_ns is None:
            self.t0_ns = stamp_ns
        t = self.t_s = (stamp_ns - self.t0_ns) * 1e-9
        r = self.profile(t)
        publish = None
        if r != self.last_r:
            publish = self.last_r = r
            self._change_s = self._publish_s = t
            self.taken_s = None
        elif self.setpoint_timeout_s is not None and controller_setpoint_m != r:
            if t - self._change_s > self.setpoint_timeout_s:
                self.set_invalid(f'the controller did not take the setpoint {r!r} m within '
                                 f'{self.setpoint_timeout_s} s (state time)')
            elif t - self._publish_s >= REPUBLISH_S:  # again, in case the sample was lost
                publish = r
                self._publish_s = t
        self.check_state(state, stamp_ns, r)
        return publish

    def on_controller_state(self, setpoint_m: float, saturated: bool, stamp_ns: int,
                            safe_reason: int = 0) -> None:
        """A controller state stamped ``stamp_ns`` [ns]: when the change was taken, the
        saturation time, and whether its command came from the control law
        (:meth:`check_controller`, once the episode has its first state)."""
        if self.t0_ns is not None and stamp_ns >= self.t0_ns:
            self.check_controller(safe_reason, stamp_ns)
        if self.taken_s is None and self.t0_ns is not None and setpoint_m == self.last_r:
            self.taken_s = (stamp_ns - self.t0_ns) * 1e-9
        if self.saturation.update(saturated, stamp_ns):
            self.set_abort(f'saturated for more than {self.limits.max_saturated_s} s')

    def running(self) -> bool:
        """Whether the episode goes on (state time short of its end)."""
        if self.t_s < self.duration_s:
            return True
        if self.after_change_s is None:
            return False
        return self.taken_s is None or self.t_s < self.taken_s + self.after_change_s


class StepWindowMonitor(EpisodeMonitor):
    """A deterministic step episode: ``start_m`` from the reset stamp ``t_r``, the step to
    ``start_m + step_m`` scheduled at ``t_r + hold_s``, kept until ``t_r + hold_s +
    episode_s`` (times [s], stamps [ns]).

    :meth:`schedule` computes the instants from ``t_r`` (the reset's answer), :meth:`open`
    opens the window; until then :meth:`keep` returns None and the caller holds the message
    back. The saturation time is not judged here (the runner never did for this kind).
    The controller applies the step from the first state stamped at or after ``t_r +
    hold_s``: in lockstep the state of exactly that stamp, on a real-time sim (whose states
    are stamped by its wall clock, not on the schedule) the next one; the step must be taken
    at one of the two. With ``commands_required`` (a lockstep sim, where every state is
    answered by a command) a state in the window whose valve command was not recorded makes
    the episode invalid.
    """

    def __init__(self, start_m: float, step_m: float, hold_s: float, episode_s: float,
                 limits: SafetyLimits | None = None, *, commands_required: bool = False
                 ) -> None:
        super().__init__(limits, step_m)
        self.commands_required = commands_required
        self.start_m = float(start_m)
        self.target_m = float(start_m + step_m)
        self.hold_s, self.episode_s = hold_s, episode_s
        #: ``(t_r, t_end)`` [ns] once open
        self.window: tuple[int, int] | None = None
        #: stamp at which the step is scheduled [ns]
        self.step_ns = 0
        self._bounds = (0, 0)
        #: stamp of the first controller state with the step's setpoint [ns]
        self.taken_ns: int | None = None
        #: stamp of the first state at or after ``step_ns`` [ns] (where the step is due)
        self.due_ns: int | None = None
        #: a state at or after the window's end was seen
        self.seen_end = False

    def schedule(self, t_r_ns: int) -> tuple[int, int]:
        """The step's and the end's stamps ``(step_ns, end_ns)`` [ns] after a reset whose first
        state is stamped ``t_r_ns`` [ns]; the window stays closed until :meth:`open`."""
        self.step_ns = t_r_ns + round(self.hold_s * 1e9)
        end_ns = self.step_ns + round(self.episode_s * 1e9)
        self._bounds = (t_r_ns, end_ns)
        return self.step_ns, end_ns

    def open(self) -> tuple[int, int]:
        """Open the scheduled window; ``(t_r, t_end)`` [ns]."""
        self.window = self._bounds
        return self.window

    def keep(self, topic: str, msg: Any, stamp_ns: int) -> bool | None:
        """Judge a message of ``topic`` stamped ``stamp_ns`` [ns]: whether it belongs in the
        bag (stamped inside the window), None while the window is unknown."""
        if self.window is None:
            return None
        lo, hi = self.window
        inside = lo <= stamp_ns <= hi
        if inside and topic == 'state':
            reference = self.target_m if stamp_ns >= self.step_ns else self.start_m
            self.check_state(msg, stamp_ns, reference)
            if stamp_ns >= self.step_ns and (self.due_ns is None or stamp_ns < self.due_ns):
                self.due_ns = stamp_ns
        elif inside and topic == 'valve_command':
            self.on_command(stamp_ns)
        elif inside and topic == 'controller_state':
            self.check_controller(msg.safe_reason, stamp_ns)
            if self.taken_ns is None and msg.setpoint == self.target_m:
                self.taken_ns = stamp_ns
        if topic == 'state' and stamp_ns >= hi:
            self.seen_end = True
        return inside

    def final(self, verdict: Verdict) -> Verdict:
        """The verdict of a finished episode: a completed one is invalid after all if a state
        was uncommanded, the step was taken neither at the scheduled stamp nor at the first
        state recorded at or after it, states were lost, or (``commands_required``) commands were
        lost."""
        message, completed, valid = verdict
        if completed and self.invalid:
            return f'invalid: {self.invalid}', completed, False
        # due at the scheduled stamp (lockstep), or at the first state recorded at or after
        # it (real time; in lockstep also when the scheduled state was lost: a gap, below)
        due = self.step_ns if self.due_ns is None else self.due_ns
        if completed and self.taken_ns not in (self.step_ns, due):
            where = '' if due == self.step_ns else f' (due at its first state, t_ns={due})'
            return (f'invalid: the controller took the step at t_ns={self.taken_ns}, '
                    f'not at the scheduled {self.step_ns}{where}', completed, False)
        if completed and self.gaps:
            return (f'invalid: {self.gaps} gap(s) in the state sequence (this node lost '
                    'states: pace the sim with lockstep_max_rtf)', completed, False)
        missing = self.missing_reason() if self.commands_required else None
        if completed and missing:
            return f'invalid: {missing}', completed, False
        return message, completed, valid


__all__ = ['COMMANDERS', 'STATUS_COMMANDERS', 'STATUS_UNCOMMANDED', 'UNCOMMANDED',
           'EpisodeMonitor', 'EpisodeResult', 'Profile',
           'ProfileMonitor', 'SafetyLimits', 'SaturationTimer', 'StepWindowMonitor', 'State',
           'Verdict', 'profile_function', 'state_gap_reason', 'step_profile']
