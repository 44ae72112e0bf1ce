"""The ``tuner`` node's run over live axes, free of ROS: axes checked, episodes, best gains saved.

:class:`TunerRun` is what the ``tuner`` node (:mod:`ca_tuner.ros.tuner_node`) does with its
checked settings (:func:`~ca_tuner.tuning.settings.check_settings`) and one :class:`Axis` per
namespace (the node's :class:`~ca_tuner.ros.episode_node.EpisodeRunner`):

1. :meth:`TunerRun.check_axes`: wait for every axis; an axis whose controller has its gains
   locked is a configuration error, found before any episode
   (:func:`~ca_tuner.tuning.settings.gains_locked_reason`);
2. :meth:`TunerRun.run`: the controllers' current parameters are the base of every candidate
   (:func:`~ca_tuner.tuning.online.candidate_params`), the current values of the variables are
   candidate 0 with ``include_current`` (if inside the bounds); the loop is
   :class:`~ca_tuner.tuning.online.OnlineTuning`, one worker per axis. Per candidate: one
   ``set_gains`` call (a refusal costs :func:`~ca_tuner.tuning.online.refused_cost`, no
   episode); then, on a sim with a reset service, the start setpoint confirmed, the axis left
   to rest there with the candidate's gains and a reset step; on an axis without one (a real
   driver) the axis returns to the start under the **incumbent's** gains (the best scored
   episode's so far, at first the warm start's or the controllers' own), must rest there
   (:class:`~ca_tuner.tuning.rest.RestCriterion`: ``rest_band_m``, ``rest_speed_m_s`` for
   ``rest_time_s``, within ``settle_timeout_s``, else the episode is invalid and run again),
   then gets the candidate's gains and the step profile. The episode is recorded to its bag,
   read back and scored (:func:`~ca_tuner.tuning.online.trace_cost`). After an aborted
   episode (the safety monitor) the incumbent's gains are set back at once. An invalid
   episode (the monitors' verdict, or a gap in the recorded states,
   :func:`~ca_tuner.tuning.episode_monitor.state_gap_reason`) is run again, at most
   ``max_retries`` times (:func:`~ca_tuner.tuning.settings.retry_invalid`).
   At the end the best gains are set on every controller, read back from the first and
   written to ``controller.yaml``, and ``summary.json`` is written (with the episodes' wall
   times, ``episode_wall_s``, and which axes ran without a reset, ``reset_free``).
"""

from __future__ import annotations

import math
import shutil
import statistics
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

from ca_tuner.bags.io import read_trace
from ca_tuner.errors import TunerError
from ca_tuner.jsonio import write_json_atomic
from ca_tuner.tuning.episode_monitor import (
    EpisodeResult,
    Profile,
    SafetyLimits,
    state_gap_reason,
    step_profile,
)
from ca_tuner.tuning.offline import write_params_yaml
from ca_tuner.tuning.online import (
    EpisodeRecord,
    OnlineTuning,
    candidate_params,
    cost_weights,
    refused_cost,
    trace_cost,
)
from ca_tuner.tuning.rest import RestCriterion
from ca_tuner.tuning.settings import (
    Invalid,
    candidate_values,
    gains_locked_reason,
    plain_params,
    rest_criterion,
    retry_invalid,
    safety_limits,
    solver_kwargs,
)
from ca_tuner.tuning.warm_start import OnlineChecks, online_checks
from it2flc_controller import ControllerConfig

__all__ = ['Axis', 'TunerRun']


class Axis(Protocol):
    """What the tuner needs of one axis (:class:`~ca_tuner.ros.episode_node.EpisodeRunner`)."""

    ns: str

    def wait_for_axis(self, timeout_s: float = ...) -> None:
        """Block until the axis answers; TunerError if it does not."""

    def get_params(self, names: list[str], timeout_s: float = ...) -> dict[str, Any]:
        """The controller's parameters ``names``."""
        ...

    def set_gains(self, values: Mapping[str, Any], timeout_s: float = ...) -> tuple[bool, str]:
        """Set controller parameters at once: ``(successful, reason)``."""
        ...

    def has_reset(self) -> bool:
        """Whether the axis offers the sim's reset service."""
        ...

    def confirm_setpoint(self, position: float, timeout_s: float = ...,
                         repeat_s: float = ...) -> None:
        """Publish a setpoint [m] until the controller reports it."""

    def wait_for_rest(self, position_m: float, *, tol_m: float = ..., tol_m_s: float = ...,
                      timeout_s: float = ...) -> bool:
        """Wait for the axis to rest at ``position_m`` [m]; whether it did."""
        ...

    def reset_axis(self, settle_timeout_s: float = ...) -> str:
        """Reset the plant, or wait for it to rest."""
        ...

    def wait_still(self, position_m: float, criterion: RestCriterion, timeout_s: float
                   ) -> bool:
        """Wait until the axis has been still at ``position_m`` [m]; whether it was."""
        ...

    def run_reset_step(self, start_m: float, step_m: float, hold_s: float, episode_s: float,
                       bag_path: Path | str, *, storage: str = ...,
                       limits: SafetyLimits | None = ..., wall_timeout_s: float = ...
                       ) -> EpisodeResult:
        """A deterministic step episode after a plant reset, recorded to ``bag_path``."""
        ...

    def run_episode(self, profile: Profile, duration_s: float, bag_path: Path | str | None,
                    *, storage: str = ..., step_size_m: float = ...,
                    limits: SafetyLimits | None = ..., wall_timeout_s: float = ...,
                    setpoint_timeout_s: float | None = ...,
                    after_change_s: float | None = ...,
                    confirm_timeout_s: float | None = ...) -> EpisodeResult:
        """Drive a setpoint profile, recorded to ``bag_path``."""
        ...


class TunerRun:
    """The online tuning of ``axes`` with checked ``settings`` (module docstring).

    Parameters
    ----------
    settings : mapping
        Checked settings (:func:`~ca_tuner.tuning.settings.check_settings`).
    axes : sequence of Axis
        One per namespace of the settings, in their order; the first one's parameters are the
        base of the candidates.
    log, warn : callable
        Info and warning lines (the node's logger).
    """

    def __init__(self, settings: Mapping[str, Any], axes: Sequence[Axis], *,
                 log: Callable[[str], Any], warn: Callable[[str], Any]) -> None:
        self.s = dict(settings)
        self.axes = list(axes)
        self.log, self.warn = log, warn
        self.weights = cost_weights(self.s['cost'], self.s['failure_cost'])
        self.limits = safety_limits(self.s)
        self.output_dir = Path(self.s['output_dir'])
        self.rest = rest_criterion(self.s)
        self._base: dict[str, Any] = {}
        self._checks: OnlineChecks | None = None
        self._has_reset: list[bool] = []
        # the incumbent: the gains of the best scored episode so far (at first the warm
        # start's, or the controllers' own); the axis returns to the start under them and gets
        # them back after an aborted episode
        self._incumbent: dict[str, float] = {}
        self._incumbent_cost = math.inf
        self._incumbent_lock = threading.Lock()

    def check_axes(self) -> str | None:
        """Wait for every axis (``axis_timeout_s``); the error naming the axes whose gains are
        locked, or the warm start's incumbent that fails the margin pre-check; None if neither
        (then :meth:`run` may follow).

        Raises
        ------
        TunerError
            An axis did not come up.
        """
        for axis in self.axes:
            axis.wait_for_axis(self.s['axis_timeout_s'])
        locked = gains_locked_reason({axis.ns: axis.get_params(['gains_locked'])['gains_locked']
                                      for axis in self.axes})
        if locked is not None:
            return locked
        return self._check_start()

    def _check_start(self) -> str | None:
        """Read the base of every candidate (the first controller's parameters) and check the
        warm start's incumbent (margin pre-check, :mod:`ca_tuner.tuning.warm_start`)."""
        self._base = plain_params(self.axes[0].get_params(list(ControllerConfig().to_params())))
        self._checks = online_checks(self.s, self._base)
        for line in self._checks.warnings:
            self.warn(line)
        return self._checks.error

    def run(self) -> dict[str, Any]:
        """Tune, apply the best gains to every controller, write ``controller.yaml`` and
        ``summary.json`` in the output folder; the summary.

        Raises
        ------
        TunerError
            An axis stopped answering, gave invalid episodes ``1 + max_retries`` times in a
            row, or refused the best gains; a bag or the checkpoint could not be used; the
            warm start's incumbent fails the margin pre-check (when :meth:`check_axes`, which
            says so instead, was not called first).
        """
        s, out = self.s, self.output_dir
        if self._checks is None:  # not checked by check_axes()
            error = self._check_start()
            if error is not None:
                raise TunerError(error)
        assert self._checks is not None
        self._has_reset = [axis.has_reset() for axis in self.axes]
        names = list(ControllerConfig().to_params())
        space = s['space']
        x0 = None
        try:
            current: list[float] | None = candidate_values(space.names, self._base)
        except TunerError:  # arrays a set shape cannot represent; a cold start checked them
            if s['incumbent'] is None:
                raise
            current = None  # a warm start does not use them
        if current is not None and s['include_current'] and space.contains(current):
            x0 = [current]
        elif current is not None and s['include_current']:
            self.warn(f'current gains {current} lie outside the bounds '
                      f'{space.bounds.tolist()}: not a candidate')
        tuning = OnlineTuning(space, out, self._episode, len(self.axes), log=self.log,
                              method=s['method'], ca_kwargs=solver_kwargs(s, x0),
                              precheck=self._checks.precheck,
                              refused=refused_cost(self.weights))
        start = s['incumbent'] if s['incumbent'] is not None else current
        assert start is not None  # a cold start has the current values (else raised above)
        self._incumbent = {n: float(v) for n, v in zip(space.names, start, strict=True)}
        for record in tuning.records:  # a resumed run: the best scored episode so far
            self._offer(record)
        wall = time.monotonic()
        n_before = len(tuning.records)
        result = tuning.run()
        wall = time.monotonic() - wall
        best = candidate_params(result.x_dict, self._base)
        for axis in self.axes:
            ok, reason = axis.set_gains(best)
            if not ok:
                raise TunerError(f'{axis.ns}/controller refused the best gains {best}: {reason}')
        config = ControllerConfig.from_params(plain_params(self.axes[0].get_params(names)))
        write_params_yaml(out / 'controller.yaml', config,
                          f'tuned online by ca_tuner tuner ({s["method"]}): cost '
                          f'{result.fun!r} ({s["cost"]})\n'
                          f'variables {dict(result.x_dict)}')
        summary = tuning.summary(result)
        n_run = len(tuning.records) - n_before
        summary.update({
            'method': s['method'], 'cost': s['cost'], 'weights': self.weights.to_dict(),
            'reevaluate': s['reevaluate'],
            'applied': best,
            'namespaces': s['namespaces'], 'controller_yaml': str(out / 'controller.yaml'),
            'episodes_run': n_run, 'wall_s': wall,
            'episodes_per_min': 60.0 * n_run / wall if wall > 0 else None,
            'episode': {k: s[k] for k in ('start_m', 'step_m', 'hold_s', 'episode_s', 'storage')},
            'reset_free': [not r for r in self._has_reset],
            'episode_wall_s': _wall_stats(tuning.records[n_before:]),
        })
        write_json_atomic(out / 'summary.json', summary)
        self.log(f'best cost {result.fun:.6g} with {dict(result.x_dict)}, applied to '
                 f'{len(self.axes)} controller(s); {n_run} episodes in {wall:.1f} s; wrote '
                 f'{out}/controller.yaml, summary.json')
        return summary

    def _episode(self, worker: int, g: int, i: int, x: dict[str, float], bag: Path
                 ) -> EpisodeRecord:
        """Run candidate ``x`` on axis ``worker`` into ``bag``; score the bag."""
        s, weights = self.s, self.weights
        axis, t0 = self.axes[worker], time.monotonic()
        ok, reason = axis.set_gains(candidate_params(x, self._base))
        if not ok:
            self.warn(f'gen {g} cand {i}: controller refused {x}: {reason}')
            return EpisodeRecord(g, i, x, refused_cost(weights), False, True,
                                 f'refused: {reason}', None, axis.ns, time.monotonic() - t0)

        def rerun(why: str, attempt: int) -> None:
            self.warn(f'gen {g} cand {i} on {axis.ns or "/"}: {why}; running it again '
                      f'({attempt}/{s["max_retries"]})')
            shutil.rmtree(bag, ignore_errors=True)

        def attempt() -> EpisodeRecord | Invalid:
            res = self._run_step(worker, bag, x)
            if not res.valid:
                return Invalid(res.message)
            try:
                trace = read_trace(bag)
                why = state_gap_reason(trace.t_s, s['max_gap_s'])
                if why is not None:
                    return Invalid(why)
                score = trace_cost(trace, weights, completed=res.completed,
                                   end_stop_m=s['end_stop_m'])
            except TunerError as err:  # e.g. aborted right at the step: nothing to score
                return EpisodeRecord(g, i, x, refused_cost(weights), False, True,
                                     f'{res.message}; unscorable bag: {err}', str(bag),
                                     axis.ns, time.monotonic() - t0)
            return EpisodeRecord.scored(g, i, x, score, completed=res.completed,
                                        message=res.message, bag=bag, namespace=axis.ns,
                                        wall_s=time.monotonic() - t0)
        record = retry_invalid(attempt, s['max_retries'], where=axis.ns or '/', on_retry=rerun)
        self._offer(record)
        return record

    def _offer(self, record: EpisodeRecord) -> None:
        """A scored, completed episode better than the incumbent makes its gains the
        incumbent."""
        if record.bag is None or not record.completed or record.failed:
            return
        with self._incumbent_lock:
            if record.cost < self._incumbent_cost:
                self._incumbent, self._incumbent_cost = dict(record.x), float(record.cost)

    def _restore_incumbent(self, axis: Axis, why: str) -> None:
        """Give ``axis`` the incumbent's gains (after an abort, or to return to the start)."""
        with self._incumbent_lock:
            x = dict(self._incumbent)
        ok, reason = axis.set_gains(candidate_params(x, self._base))
        if not ok:
            raise TunerError(f'{axis.ns or "/"}: the incumbent gains {x} were refused ({why}): '
                             f'{reason}')

    def _run_step(self, worker: int, bag: Path, x: Mapping[str, float]) -> EpisodeResult:
        """One step episode of candidate ``x`` (its gains already set) on axis ``worker`` into
        ``bag``, from rest at ``start_m``; after an abort the incumbent's gains are set back."""
        res = self._step_episode(worker, bag, x)
        if not res.completed and res.message.startswith('aborted'):
            self._restore_incumbent(self.axes[worker], res.message)
            self.warn(f'{self.axes[worker].ns or "/"}: {res.message}; the incumbent gains are '
                      'back on the controller')
        return res

    def _step_episode(self, worker: int, bag: Path, x: Mapping[str, float]) -> EpisodeResult:
        s, axis = self.s, self.axes[worker]
        if self._has_reset[worker]:
            if (unconfirmed := self._confirm_start(axis)) is not None:
                return unconfirmed
            # back to the start with the candidate's own gains, so that the reset below is a
            # small jump and the controller's filters start nearly at rest
            axis.wait_for_rest(s['start_m'], timeout_s=s['settle_timeout_s'])
            # deterministic: a reset-flagged start, setpoints scheduled on the state stamps,
            # the bag cut to the episode's stamps (the same gains give the same bag)
            return axis.run_reset_step(
                s['start_m'], s['step_m'], s['hold_s'], s['episode_s'], bag,
                storage=s['storage'], limits=self.limits, wall_timeout_s=s['episode_timeout_s'])
        # no reset service (a real driver): back to the start under the incumbent's gains,
        # still there for rest_time_s, then the candidate's gains and the step
        self._restore_incumbent(axis, 'return to the start')
        if (unconfirmed := self._confirm_start(axis)) is not None:
            return unconfirmed
        if not axis.wait_still(s['start_m'], self.rest, s['settle_timeout_s']):
            return EpisodeResult(None, False, f'invalid: the axis did not rest at start_m = '
                                 f"{s['start_m']} m within settle_timeout_s = "
                                 f"{s['settle_timeout_s']} s ({self.rest})", 0, 0.0, False)
        ok, reason = axis.set_gains(candidate_params(x, self._base))
        if not ok:
            return EpisodeResult(None, False, f'invalid: the candidate gains were refused after '
                                 f'the return to the start: {reason}', 0, 0.0, False)
        return axis.run_episode(
            step_profile(s['start_m'], s['step_m'], s['hold_s']), s['hold_s'] + s['episode_s'],
            bag, storage=s['storage'], step_size_m=s['step_m'], limits=self.limits,
            wall_timeout_s=s['episode_timeout_s'], setpoint_timeout_s=s['setpoint_timeout_s'],
            after_change_s=s['episode_s'], confirm_timeout_s=None)  # confirmed above

    def _confirm_start(self, axis: Axis) -> EpisodeResult | None:
        """Send ``start_m`` until the controller reports it; None once it does, else an
        invalid episode (run again by the retry loop): a loaded machine was seen to delay the
        runner's view of the controller beyond the confirmation time, once, and a fatal error
        there ended a whole run."""
        try:
            axis.confirm_setpoint(self.s['start_m'])
        except TunerError as err:
            return EpisodeResult(None, False, f'invalid: {err}', 0, 0.0, False)
        return None


def _wall_stats(records: Sequence[EpisodeRecord]) -> dict[str, float | int | None]:
    """Count, mean, median and largest wall time [s] of the episodes that ran."""
    walls = sorted(r.wall_s for r in records if r.bag is not None)
    if not walls:
        return {'n': 0, 'mean': None, 'median': None, 'max': None}
    return {'n': len(walls), 'mean': statistics.fmean(walls),
            'median': statistics.median(walls), 'max': walls[-1]}
