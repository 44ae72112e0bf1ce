"""Console entry points of the ROS programs ``tuner`` and ``replay_bag``: signal handling before
the heavy imports (:mod:`pneu_util.early`), then the programs' ``main``.

The offline commands (``tune_offline``, ``score_bag``, ``evaluate``) keep Python's own Ctrl-C.
"""

from typing import NoReturn

from pneu_util.early import run_main


def tuner() -> NoReturn:
    """``ros2 run ca_tuner tuner``."""
    run_main('ca_tuner.ros.tuner_node')


def replay_bag() -> NoReturn:
    """``ros2 run ca_tuner replay_bag``."""
    run_main('ca_tuner.ros.replay_node')
