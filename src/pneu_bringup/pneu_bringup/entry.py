"""Console entry point of ``sim_axis``: signal handling before the heavy imports
(:mod:`pneu_util.early`), then :func:`pneu_bringup.bringup.main`."""

from typing import NoReturn

from pneu_util.early import run_main


def sim_axis() -> NoReturn:
    """``ros2 run pneu_bringup sim_axis``."""
    run_main('pneu_bringup.bringup')
