"""Compile the numba kernels once after a build, so that numba's cache holds them.

numba caches a compiled kernel next to its source (``__pycache__``) and recompiles when the
source changes, as after every build. A cold compile of the plant's kernels took 19 s on a
loaded 2-core machine (2.7 s for the same process with a warm cache); without this step the
first ``plant_sim`` of a fresh workspace spent that long in its first tick, deaf to Ctrl-C and
to its timers, and every test that started one paid it until some process finished a compile.
``scripts/setup.sh`` runs this after ``colcon build``; it changes no file but the caches.
"""

from __future__ import annotations

import sys
import time


def main() -> int:
    start = time.monotonic()
    from ca_tuner.scoring.closed_loop import simulate_closed_loop
    from ca_tuner.scoring.profile import Profile
    from it2flc_controller import ControllerConfig
    from pneu_plant_sim.integrate import PlantStepper, simulate
    from pneu_plant_sim.params import PlantParams

    plant = PlantParams.nominal()
    PlantStepper(plant, dt=1e-3).step(0.5)  # the plant_sim node's path
    simulate(plant, 0.5, t_end=0.01)  # one trajectory
    simulate([plant, plant], 0.5, t_end=0.01)  # a batch
    for kind in ('it2', 't1', 'pid'):  # the tuner's closed loop, batched
        cfg = ControllerConfig(controller_type=kind)
        simulate_closed_loop([cfg, cfg], [plant, plant], Profile.step(0.01, 0.0), 0.01)
    print(f'[setup] numba kernels compiled and cached in {time.monotonic() - start:.1f} s',
          file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
