"""Console entry point of ``controller``: signal handling before the heavy
imports (:mod:`pneu_util.early`), then the programs' ``main``."""

from typing import NoReturn

from pneu_util.early import run_main


def controller() -> NoReturn:
    """``ros2 run it2flc_controller controller``."""
    run_main('it2flc_controller.node')
