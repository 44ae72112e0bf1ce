"""Console entry points of ``controller`` and ``sim_axis``: signal handling before the heavy
imports (:mod:`pneu_util.early`), then the programs' ``main``."""

from typing import NoReturn

from pneu_util.early import run_main


def controller() -> NoReturn:
    """``ros2 run it2flc_controller controller``."""
    run_main('it2flc_controller.node')


def sim_axis() -> NoReturn:
    """``ros2 run it2flc_controller sim_axis``."""
    run_main('it2flc_controller.bringup')
