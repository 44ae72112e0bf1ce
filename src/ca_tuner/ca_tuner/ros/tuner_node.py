"""``tuner``: tune the live controller node(s) with the cultural algorithm (or another method,
parameter ``method``), episode by episode.

``ros2 run ca_tuner tuner --ros-args -p namespaces:="['/a', '/b']" -p output_dir:=out/tuner``
(here: ``install/ca_tuner/lib/ca_tuner/tuner --ros-args ...``). A thin ROS shell: the parameters
become a :class:`~ca_tuner.tuning.online.OnlineTuning` run (the loop is
:func:`ca_tuner.optim.methods.optimize`), one
:class:`~ca_tuner.ros.episode_node.EpisodeRunner` per axis namespace runs the episodes in
parallel threads. Per candidate: one
``set_parameters_atomically`` call on ``<ns>/controller`` (a refusal is logged and costs
``2 failure_cost``), the start setpoint, a plant reset (``<ns>/plant_sim/reset``, else wait for
rest), a step of ``step_m`` after ``hold_s``, ``episode_s`` more recorded to
``output_dir/episodes/gen{g:03d}_cand{i:02d}/``; the bag is read back and scored
(:func:`ca_tuner.tuning.online.bag_cost`). At the end the best gains are set on every controller
and ``controller.yaml`` (``--params-file`` for the controller) and ``summary.json`` are written.

Restarted with the same ``output_dir`` it resumes from ``checkpoint.json`` (the other settings
must describe the same run). Exit codes: 0 done, 1 tuning failed (axis not answering, bag or
checkpoint trouble), 2 bad parameters, or a controller started with ``gains_locked`` (read at
start, before any episode: one error line naming the axis), or a warm-start incumbent that
fails the margin pre-check; Ctrl-C or SIGTERM stops it with
exit code 0 (the run resumes from its checkpoint).

Several axes in lockstep each publish their own sim clock: start each pair with
``-r /clock:=<ns>/clock`` so the controllers do not see each other's time; the tuner itself
times episodes by the state stamps and needs no clock.
"""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ca_tuner.bags.io import read_trace
from ca_tuner.errors import TunerError
from ca_tuner.jsonio import write_json_atomic
from ca_tuner.ros.episode_node import EpisodeResult, EpisodeRunner, step_profile
from ca_tuner.tuning.episode_monitor import state_gap_reason
from ca_tuner.tuning.offline import write_params_yaml
from ca_tuner.tuning.online import (
    EpisodeRecord,
    OnlineTuning,
    candidate_params,
    cost_weights,
    refused_cost,
    trace_cost,
)
from ca_tuner.tuning.settings import (
    DOUBLE_ARRAY,
    PARAMS,
    Invalid,
    candidate_values,
    check_settings,
    gains_locked_reason,
    plain_params,
    retry_invalid,
    safety_limits,
    solver_kwargs,
)
from ca_tuner.tuning.warm_start import online_checks
from it2flc_controller import ControllerConfig
from pneu_util.lifecycle import init


def _error_line(text: str) -> None:
    """The one line of a tuner that stops on an error: ``tuner: error: <text>``."""
    print(f'tuner: error: {text}', flush=True)


class TunerNode(Node):
    """The ``tuner`` node: parameters in, episodes out, best gains applied and saved."""

    def __init__(self) -> None:
        super().__init__('tuner')
        for name, (default, text) in PARAMS.items():
            if default is DOUBLE_ARRAY:  # empty by default: declared by its type
                default = Parameter.Type.DOUBLE_ARRAY
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        self.runners: list[EpisodeRunner] = []
        self._base: dict[str, Any] = {}

    def _p(self, name: str) -> Any:
        try:
            value = self.get_parameter(name).value
        except ParameterUninitializedException:  # an array left empty
            return []
        return [] if value is None else value

    def _settings(self) -> dict[str, Any]:
        """Parameters, checked (:func:`~ca_tuner.tuning.settings.check_settings`)."""
        return check_settings({name: self._p(name) for name in PARAMS})

    def run(self) -> int:
        """Tune, apply, save; returns the exit code."""
        s = self._settings()
        sim_time = bool(self.get_parameter('use_sim_time').value)
        self.runners = [EpisodeRunner(ns, use_sim_time=sim_time, name='tuner_episodes')
                        for ns in s['namespaces']]
        for runner in self.runners:
            runner.wait_for_axis(s['axis_timeout_s'])
        # a locked controller refuses every candidate: a configuration error, before any episode
        locked = gains_locked_reason({runner.ns: runner.get_params(['gains_locked'])
                                      ['gains_locked'] for runner in self.runners})
        if locked is not None:
            _error_line(locked)
            return 2
        self._has_reset = [runner.has_reset() for runner in self.runners]
        names = list(ControllerConfig().to_params())
        self._base = plain_params(self.runners[0].get_params(names))
        space = s['space']
        x0 = None
        current = candidate_values(space.names, self._base)
        if s['include_current'] and space.contains(current):
            x0 = [current]
        elif s['include_current']:
            self.get_logger().warn(f'current gains {current} lie outside the bounds '
                                   f'{space.bounds.tolist()}: not a candidate')
        weights = cost_weights(s['cost'], s['failure_cost'])
        limits = safety_limits(s)
        checks = online_checks(s, self._base)  # warm start and margin pre-check
        for line in checks.warnings:
            self.get_logger().warn(line)
        if checks.error is not None:
            _error_line(checks.error)
            return 2

        out = Path(s['output_dir'])
        self._s, self._weights, self._limits = s, weights, limits
        tuning = OnlineTuning(space, out, self._episode, len(self.runners),
                              log=self.get_logger().info, method=s['method'],
                              ca_kwargs=solver_kwargs(s, x0), precheck=checks.precheck,
                              refused=refused_cost(weights))
        wall = time.monotonic()
        n_before = len(tuning.records)
        result = tuning.run()
        wall = time.monotonic() - wall
        best = candidate_params(result.x_dict, self._base)
        for runner in self.runners:
            ok, reason = runner.set_gains(best)
            if not ok:
                raise TunerError(f'{runner.ns}/controller refused the best gains {best}: {reason}')
        final = plain_params(self.runners[0].get_params(names))
        config = ControllerConfig.from_params(final)
        write_params_yaml(out / 'controller.yaml', config,
                          f'tuned online by ca_tuner tuner ({s["method"]}): cost '
                          f'{result.fun!r} ({s["cost"]})\n'
                          f'variables {dict(result.x_dict)}')
        summary = tuning.summary(result)
        n_run = len(tuning.records) - n_before
        summary.update({
            'method': s['method'], 'cost': s['cost'], 'weights': weights.to_dict(),
            'applied': best,
            'namespaces': s['namespaces'], 'controller_yaml': str(out / 'controller.yaml'),
            'episodes_run': n_run, 'wall_s': wall,
            'episodes_per_min': 60.0 * n_run / wall if wall > 0 else None,
            'episode': {k: s[k] for k in ('start_m', 'step_m', 'hold_s', 'episode_s', 'storage')},
        })
        write_json_atomic(out / 'summary.json', summary)
        self.get_logger().info(f'best cost {result.fun:.6g} with {dict(result.x_dict)}, applied '
                               f'to {len(self.runners)} controller(s); {n_run} episodes in '
                               f'{wall:.1f} s; wrote {out}/controller.yaml, summary.json')
        return 0

    def _episode(self, worker: int, g: int, i: int, x: dict[str, float], bag: Path
                 ) -> EpisodeRecord:
        """Run candidate ``x`` on axis ``worker`` into ``bag``; score the bag."""
        s, weights = self._s, self._weights
        runner, t0 = self.runners[worker], time.monotonic()
        ok, reason = runner.set_gains(candidate_params(x, self._base))
        if not ok:
            self.get_logger().warn(f'gen {g} cand {i}: controller refused {x}: {reason}')
            return EpisodeRecord(g, i, x, refused_cost(weights), False, True,
                                 f'refused: {reason}', None, runner.ns, time.monotonic() - t0)

        def rerun(why: str, attempt: int) -> None:
            self.get_logger().warn(f'gen {g} cand {i} on {runner.ns or "/"}: {why}; '
                                   f'running it again ({attempt}/{s["max_retries"]})')
            shutil.rmtree(bag, ignore_errors=True)

        def attempt() -> EpisodeRecord | Invalid:
            res = self._run_step(worker, bag)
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
                                     runner.ns, time.monotonic() - t0)
            return EpisodeRecord.scored(g, i, x, score, completed=res.completed,
                                        message=res.message, bag=bag, namespace=runner.ns,
                                        wall_s=time.monotonic() - t0)
        return retry_invalid(attempt, s['max_retries'], where=runner.ns or '/', on_retry=rerun)

    def _run_step(self, worker: int, bag: Path) -> EpisodeResult:
        """One step episode on axis ``worker`` into ``bag``, from rest at ``start_m``."""
        s, runner = self._s, self.runners[worker]
        runner.confirm_setpoint(s['start_m'])
        # back to the start with the candidate's own gains, so that the reset below is a
        # small jump and the controller's filters start nearly at rest
        runner.wait_for_rest(s['start_m'], timeout_s=s['settle_timeout_s'])
        if self._has_reset[worker]:
            # deterministic: a reset-flagged start, setpoints scheduled on the state stamps,
            # the bag cut to the episode's stamps (the same gains give the same bag)
            return runner.run_reset_step(
                s['start_m'], s['step_m'], s['hold_s'], s['episode_s'], bag,
                storage=s['storage'], limits=self._limits, wall_timeout_s=s['episode_timeout_s'])
        runner.reset_axis()
        return runner.run_episode(
            step_profile(s['start_m'], s['step_m'], s['hold_s']), s['hold_s'] + s['episode_s'],
            bag, storage=s['storage'], step_size_m=s['step_m'], limits=self._limits,
            wall_timeout_s=s['episode_timeout_s'], setpoint_timeout_s=s['setpoint_timeout_s'],
            after_change_s=s['episode_s'])

    def close(self) -> None:
        """Stop the episode runners."""
        for runner in self.runners:
            runner.close()
        self.runners = []


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run ca_tuner tuner``."""
    # our signal handlers: Ctrl-C/SIGTERM unwind the main thread while the context is still
    # valid, so the episode runners stop in order (pneu_util.lifecycle)
    stop = init(argv, interrupt=True)
    node = None
    code = 1
    try:
        if stop.requested:  # Ctrl-C during start-up (pneu_util.early)
            raise KeyboardInterrupt
        node = TunerNode()
        code = node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
        print('tuner: interrupted; start it again with the same output_dir to resume',
              file=sys.stderr, flush=True)
    except InvalidParameterTypeException as err:  # e.g. alpha:=1 for a double
        code = 2
        _error_line(str(err))
    except TunerError as err:
        code = 1 if node is not None and node.runners else 2
        _error_line(str(err))
    finally:
        try:
            if node is not None:
                node.close()
                node.destroy_node()
        finally:
            rclpy.try_shutdown()
            stop.restore()
    return code


if __name__ == '__main__':
    raise SystemExit(main())
