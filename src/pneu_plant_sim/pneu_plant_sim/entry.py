"""Console entry point of ``plant_sim``: signal handling before the heavy imports
(:mod:`pneu_util.early`), then :func:`pneu_plant_sim.node.main`."""

from typing import NoReturn

from pneu_util.early import run_main


def plant_sim() -> NoReturn:
    """``ros2 run pneu_plant_sim plant_sim``."""
    run_main('pneu_plant_sim.node')
