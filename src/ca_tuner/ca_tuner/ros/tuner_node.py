"""``tuner``: tune the live controller node(s) with the cultural algorithm (or another method,
parameter ``method``), episode by episode.

``ros2 run ca_tuner tuner --ros-args -p namespaces:="['/a', '/b']" -p output_dir:=out/tuner``
(here: ``install/ca_tuner/lib/ca_tuner/tuner --ros-args ...``). A thin ROS shell: the parameters
(:data:`~ca_tuner.tuning.settings.PARAMS`) become a :class:`~ca_tuner.tuning.tuner_run.TunerRun`
(around :class:`~ca_tuner.tuning.online.OnlineTuning`; the loop is
:func:`ca_tuner.optim.methods.optimize`) over one
:class:`~ca_tuner.ros.episode_node.EpisodeRunner` per axis namespace, which run the episodes in
parallel threads. Per candidate: one ``set_parameters_atomically`` call on ``<ns>/controller``
(a refusal is logged and costs ``2 failure_cost``), the start setpoint, a plant reset
(``<ns>/plant_sim/reset``, else wait for rest), a step of ``step_m`` after ``hold_s``,
``episode_s`` more recorded to ``output_dir/episodes/gen{g:03d}_cand{i:02d}/``; the bag is
read back and scored
(:func:`ca_tuner.tuning.online.bag_cost`). At the end the best gains are set on every controller
and ``controller.yaml`` (``--params-file`` for the controller) and ``summary.json`` are written.

Restarted with the same ``output_dir`` it resumes from ``checkpoint.json`` (the other settings
must describe the same run). Exit codes: 0 done, 1 tuning failed (axis not answering, bag or
checkpoint trouble), 2 bad parameters, or a controller started with ``gains_locked`` (read at
start, before any episode: one error line naming the axis), or a warm-start incumbent that
fails the margin pre-check; Ctrl-C or SIGTERM stops it with exit code 0 (the run resumes from
its checkpoint).

Several axes in lockstep each publish their own sim clock: start each pair with
``-r /clock:=<ns>/clock`` so the controllers do not see each other's time; the tuner itself
times episodes by the state stamps and needs no clock.
"""

from __future__ import annotations

import sys
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ca_tuner.errors import TunerError
from ca_tuner.ros.episode_node import EpisodeRunner
from ca_tuner.tuning.settings import DOUBLE_ARRAY, PARAMS, check_settings
from ca_tuner.tuning.tuner_run import TunerRun
from pneu_util.lifecycle import TeardownGuard, init


def _error_line(text: str) -> None:
    """The one line of a tuner that stops on an error: ``tuner: error: <text>``."""
    print(f'tuner: error: {text}', file=sys.stderr, flush=True)


class TunerNode(Node):
    """The ``tuner`` node: parameters in, episodes out, best gains applied and saved."""

    def __init__(self) -> None:
        super().__init__('tuner')
        for name, (default, text) in PARAMS.items():
            if default is DOUBLE_ARRAY:  # empty by default: declared by its type
                default = Parameter.Type.DOUBLE_ARRAY
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        self.runners: list[EpisodeRunner] = []

    def _p(self, name: str) -> Any:
        try:
            value = self.get_parameter(name).value
        except ParameterUninitializedException:  # an array left empty
            return []
        return [] if value is None else value

    def run(self) -> int:
        """Tune, apply, save; returns the exit code."""
        s = check_settings({name: self._p(name) for name in PARAMS})
        sim_time = bool(self.get_parameter('use_sim_time').value)
        self.runners = [EpisodeRunner(ns, use_sim_time=sim_time, name='tuner_episodes')
                        for ns in s['namespaces']]
        log = self.get_logger()
        tuner = TunerRun(s, self.runners, log=log.info, warn=log.warn)
        # a locked controller refuses every candidate, a warm-start incumbent without margins
        # would be the first episode: configuration errors, found before any episode
        error = tuner.check_axes()
        if error is not None:
            _error_line(error)
            return 2
        tuner.run()
        return 0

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
        with TeardownGuard('tuner', code):  # bounded (pneu_util.lifecycle)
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
