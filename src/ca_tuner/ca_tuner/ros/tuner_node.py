"""``tuner``: tune the live controller node(s) with the cultural algorithm, episode by episode.

``ros2 run ca_tuner tuner --ros-args -p namespaces:="['/a', '/b']" -p output_dir:=out/tuner``
(here: ``install/ca_tuner/lib/ca_tuner/tuner --ros-args ...``). A thin ROS shell: the parameters
become a :class:`~ca_tuner.tuning.online.OnlineTuning` run (the CA loop is
:func:`ca_tuner.optim.ca.optimize`), one :class:`~ca_tuner.ros.episode_node.EpisodeRunner` per axis
namespace runs the episodes in parallel threads. Per candidate: one
``set_parameters_atomically`` call on ``<ns>/controller`` (a refusal is logged and costs
``2 failure_cost``), the start setpoint, a plant reset (``<ns>/plant_sim/reset``, else wait for
rest), a step of ``step_m`` after ``hold_s``, ``episode_s`` more recorded to
``output_dir/episodes/gen{g:03d}_cand{i:02d}/``; the bag is read back and scored
(:func:`ca_tuner.tuning.online.bag_cost`). At the end the best gains are set on every controller
and ``controller.yaml`` (``--params-file`` for the controller) and ``summary.json`` are written.

Restarted with the same ``output_dir`` it resumes from ``checkpoint.json`` (the other settings
must describe the same run). Exit codes: 0 done, 1 tuning failed (axis not answering, bag or
checkpoint trouble), 2 bad parameters; Ctrl-C or SIGTERM stops it with exit code 0 (the run
resumes from its checkpoint).

Several axes in lockstep each publish their own sim clock: start each pair with
``-r /clock:=<ns>/clock`` so the controllers do not see each other's time; the tuner itself
times episodes by the state stamps and needs no clock.
"""

from __future__ import annotations

import array
import math
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from pneu_util.lifecycle import init

from it2flc_controller import ControllerConfig

from ca_tuner.bags.io import STORAGES, read_trace
from ca_tuner.errors import TunerError
from ca_tuner.jsonio import write_json_atomic
from ca_tuner.ros.episode_node import EpisodeRunner, SafetyLimits, step_profile
from ca_tuner.scoring.cost import resolve_variable
from ca_tuner.tuning.offline import offline_space, write_params_yaml
from ca_tuner.tuning.online import (COSTS, EpisodeRecord, OnlineTuning, candidate_params,
                                    cost_weights, refused_cost, trace_cost)

_D = Parameter.Type.DOUBLE_ARRAY
#: name -> (default, description with unit)
PARAMS: dict[str, tuple[Any, str]] = {
    'namespaces': ([''], "axes used in parallel, each with plant_sim + controller ('' = root)"),
    'output_dir': ('out/tuner', 'run folder: bags, checkpoint, controller.yaml, summary.json'),
    'population': (20, 'CA population size p [-] (Table 3: 20)'),
    'iterations': (50, 'CA generations after the initial population [-] (Table 3: 50)'),
    'alpha': (0.3, 'CA step scale relative to the normative interval [-] (Table 3: 0.3)'),
    'beta': (0.5, 'CA probability of situational influence per variable [-] (Table 3: 0.5)'),
    'acceptance': (0.35, 'CA accepted fraction of the population [-] (Table 3: 0.35)'),
    'seed': (0, 'CA random seed [-]'),
    'variables': (['kp', 'kd', 'ka'], 'controller parameters to tune (e.g. e_sigma_upper[1])'),
    'lower_bounds': (_D, 'lower bounds per variable, unit of each parameter (empty: defaults)'),
    'upper_bounds': (_D, 'upper bounds per variable, unit of each parameter (empty: defaults)'),
    'include_current': (True, "the controllers' current values are candidate 0 of generation 0"),
    'start_m': (0.0, 'position held before the step (the plant reset position) [m]'),
    'step_m': (0.1, 'step size [m]'),
    'hold_s': (0.2, 'hold before the step, not scored [s, state time]'),
    'episode_s': (1.0, 'recorded and scored time after the step [s, state time]'),
    'storage': ('mcap', "bag storage: 'mcap' or 'sqlite3'"),
    'cost': ('ise', "'ise' (paper eq 20) or 'penalized' (tune_offline's default weights)"),
    'failure_cost': (1.0e3, 'cost of a failed episode, x1..x2 graded [m^2 s]'),
    'end_stop_m': (0.25, 'end stops at +-end_stop_m; reaching one fails the episode [m]'),
    'max_error_m': (0.05, 'safety: abort if |r - y| exceeds |step_m| + this [m]'),
    'min_pressure_pa': (0.9e5, 'safety: abort below this chamber pressure [Pa abs]'),
    'max_pressure_pa': (8.0e5, 'safety: abort above this chamber pressure [Pa abs]'),
    'max_saturated_s': (0.5, 'safety: abort after this long saturated without a break [s]'),
    'episode_timeout_s': (60.0, 'abort an episode after this wall time [s]'),
    'setpoint_timeout_s': (0.5, 'rerun an episode if the controller takes a setpoint change '
                                'later than this [s, state time]'),
    'settle_timeout_s': (2.0, 'before the reset, wait this long at most for the axis to rest '
                              'at start_m [s, wall]'),
    'max_gap_s': (0.02, 'rerun an episode whose recorded states have a longer gap [s]'),
    'max_retries': (3, 'reruns of an invalid episode before the tuner gives up [-]'),
    'axis_timeout_s': (30.0, 'wait this long for each axis to come up [s, wall]'),
}


class TunerNode(Node):
    """The ``tuner`` node: parameters in, episodes out, best gains applied and saved."""

    def __init__(self) -> None:
        super().__init__('tuner')
        for name, (default, text) in PARAMS.items():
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
        """Parameters, checked (:class:`TunerError` naming the bad one)."""
        s = {name: self._p(name) for name in PARAMS}
        s['namespaces'] = ['/' + n.strip('/') if n.strip('/') else '' for n in s['namespaces']]
        if not s['namespaces'] or len(set(s['namespaces'])) != len(s['namespaces']):
            raise TunerError(f"namespaces must be distinct and not empty, got {s['namespaces']!r}")
        if s['storage'] not in STORAGES or s['cost'] not in COSTS:
            raise TunerError(f"storage {s['storage']!r} (one of {sorted(STORAGES)}) or cost "
                             f"{s['cost']!r} (one of {sorted(COSTS)}) unknown")
        for name in ('hold_s', 'episode_s', 'episode_timeout_s', 'axis_timeout_s',
                     'failure_cost', 'end_stop_m', 'max_error_m', 'max_saturated_s',
                     'setpoint_timeout_s', 'settle_timeout_s', 'max_gap_s'):
            if not (math.isfinite(s[name]) and s[name] > 0.0):
                raise TunerError(f'{name} = {s[name]!r} must be positive')
        if s['max_retries'] < 0 or s['population'] < 2 or s['iterations'] < 0:
            raise TunerError(f"max_retries {s['max_retries']!r} and iterations "
                             f"{s['iterations']!r} must be >= 0, population "
                             f"{s['population']!r} >= 2")
        lo, hi, names = list(s['lower_bounds']), list(s['upper_bounds']), list(s['variables'])
        if len(lo) != len(hi) or (lo and len(lo) != len(names)):
            raise TunerError(f'lower_bounds {lo!r} and upper_bounds {hi!r} need one value per '
                             f'variable {names!r} (or both empty for the defaults)')
        s['space'] = offline_space(names, dict(zip(names, zip(lo, hi))) if lo else None)
        return s

    def run(self) -> int:
        """Tune, apply, save; returns the exit code."""
        s = self._settings()
        sim_time = bool(self.get_parameter('use_sim_time').value)
        self.runners = [EpisodeRunner(ns, use_sim_time=sim_time, name='tuner_episodes')
                        for ns in s['namespaces']]
        for runner in self.runners:
            runner.wait_for_axis(s['axis_timeout_s'])
        self._has_reset = [runner.has_reset() for runner in self.runners]
        names = list(ControllerConfig().to_params())
        self._base = _plain(self.runners[0].get_params(names))
        space = s['space']
        x0 = None
        current = candidate_values(space.names, self._base)
        if s['include_current'] and space.contains(current):
            x0 = [current]
        elif s['include_current']:
            self.get_logger().warn(f'current gains {current} lie outside the bounds '
                                   f'{space.bounds.tolist()}: not a candidate')
        weights = cost_weights(s['cost'], s['failure_cost'])
        limits = SafetyLimits(s['max_error_m'], s['min_pressure_pa'], s['max_pressure_pa'],
                              s['max_saturated_s'])

        out = Path(s['output_dir'])
        self._s, self._weights, self._limits = s, weights, limits
        tuning = OnlineTuning(space, out, self._episode, len(self.runners),
                              log=self.get_logger().info,
                              ca_kwargs={'population': s['population'],
                                         'iterations': s['iterations'], 'alpha': s['alpha'],
                                         'beta': s['beta'], 'acceptance': s['acceptance'],
                                         'rng': s['seed'], 'x0': x0})
        wall = time.monotonic()
        n_before = len(tuning.records)
        result = tuning.run()
        wall = time.monotonic() - wall
        best = candidate_params(result.x_dict, self._base)
        for runner in self.runners:
            ok, reason = runner.set_gains(best)
            if not ok:
                raise TunerError(f'{runner.ns}/controller refused the best gains {best}: {reason}')
        final = _plain(self.runners[0].get_params(names))
        config = ControllerConfig.from_params(final)
        write_params_yaml(out / 'controller.yaml', config,
                          f'tuned online by ca_tuner tuner: cost {result.fun!r} ({s["cost"]})\n'
                          f'variables {dict(result.x_dict)}')
        summary = tuning.summary(result)
        n_run = len(tuning.records) - n_before
        summary.update({
            'cost': s['cost'], 'weights': weights.to_dict(), 'applied': best,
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
        why = ''
        for attempt in range(1 + s['max_retries']):
            if why:
                self.get_logger().warn(f'gen {g} cand {i} on {runner.ns or "/"}: {why}; '
                                       f'running it again ({attempt}/{s["max_retries"]})')
                shutil.rmtree(bag, ignore_errors=True)
            runner.confirm_setpoint(s['start_m'])
            # back to the start with the candidate's own gains, so that the reset below is a
            # small jump and the controller's filters start nearly at rest
            runner.wait_for_rest(s['start_m'], timeout_s=s['settle_timeout_s'])
            if self._has_reset[worker]:
                # deterministic: a reset-flagged start, setpoints scheduled on the state stamps,
                # the bag cut to the episode's stamps (the same gains give the same bag)
                res = runner.run_reset_step(
                    s['start_m'], s['step_m'], s['hold_s'], s['episode_s'], bag,
                    storage=s['storage'], limits=self._limits,
                    wall_timeout_s=s['episode_timeout_s'])
            else:
                runner.reset_axis()
                res = runner.run_episode(
                    step_profile(s['start_m'], s['step_m'], s['hold_s']),
                    s['hold_s'] + s['episode_s'], bag, storage=s['storage'],
                    step_size_m=s['step_m'], limits=self._limits,
                    wall_timeout_s=s['episode_timeout_s'],
                    setpoint_timeout_s=s['setpoint_timeout_s'], after_change_s=s['episode_s'])
            if not res.valid:
                why = res.message
                continue
            try:
                trace = read_trace(bag)
                gap = float(np.max(np.diff(trace.t_s)))
                if gap > s['max_gap_s']:
                    why = f'invalid: {gap:.4f} s without states (the runner lost them)'
                    continue
                score = trace_cost(trace, weights, completed=res.completed,
                                   end_stop_m=s['end_stop_m'])
            except TunerError as err:  # e.g. aborted right at the step: nothing to score
                return EpisodeRecord(g, i, x, refused_cost(weights), False, True,
                                     f'{res.message}; unscorable bag: {err}', str(bag),
                                     runner.ns, time.monotonic() - t0)
            return EpisodeRecord.scored(g, i, x, score, completed=res.completed,
                                        message=res.message, bag=bag, namespace=runner.ns,
                                        wall_s=time.monotonic() - t0)
        raise TunerError(f'{runner.ns or "/"}: {1 + s["max_retries"]} invalid episodes in a '
                         f'row, last: {why}')

    def close(self) -> None:
        """Stop the episode runners."""
        for runner in self.runners:
            runner.close()
        self.runners = []


def _plain(params: dict[str, Any]) -> dict[str, Any]:
    """Parameter values with arrays (rclpy gives ``array.array``) as lists."""
    return {k: list(v) if isinstance(v, (array.array, tuple)) else v for k, v in params.items()}


def candidate_values(names: tuple[str, ...], params: dict[str, Any]) -> list[float]:
    """Current values of the decision variables ``names`` from controller ``params``."""
    out = []
    for name in names:
        field_name, index = resolve_variable(name)
        value = params[field_name]
        out.append(float(value[0 if index is None else index]
                         if isinstance(value, (list, tuple)) else value))
    return out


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
        print(f'tuner: error: {err}', flush=True)
    except TunerError as err:
        code = 1 if node is not None and node.runners else 2
        print(f'tuner: error: {err}', flush=True)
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
