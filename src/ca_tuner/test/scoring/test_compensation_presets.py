"""The shipped controller files for the realistic plant preset position without hunting.

``src/it2flc_controller/config/realistic_32mm_<type>.yaml`` (one per controller type) switch on
the friction and overlap compensation (doc/controller.md, 'Friction and overlap
compensation') for ``src/pneu_plant_sim/config/realistic_32mm.yaml``: Coulomb and static
friction with a Stribeck curve, valve overlap, null leakage, unequal flow gains, position and
pressure quantization and pressure noise. On that plant, with its sensor model (seeded), a
0.1 m step and a -0.1 m step (batch loop, 1 ms, 3 s) must end

* with a steady-state error of at most 0.1 mm (the largest ``|r - x|`` of the true position
  over the last second),
* without hunting (peak-to-peak of the true position over the last second <= 0.02 mm),
* with an overshoot of at most 2 %.

The plain defaults and the files' own gains with the compensation switched off do not: the
defaults stop millimetres short (the PD's command near the target stays inside the valve's dead
band); with the files' gains the piston sticks millimetres short of the target or beyond it
after an overshoot. The compensation is what meets the targets.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ca_tuner.scoring.closed_loop import simulate_closed_loop
from ca_tuner.scoring.presets import preset_for
from ca_tuner.scoring.profile import Profile
from ca_tuner.tuning.offline import load_params_yaml
from it2flc_controller import COMPENSATION_FIELDS, CONTROLLER_TYPES, ControllerConfig
from pneu_plant_sim.driver.preset import load_preset

_ROOT = Path(__file__).resolve().parents[4]
_PRESET = _ROOT / 'src' / 'pneu_plant_sim' / 'config' / 'realistic_32mm.yaml'
_FILES = sorted((_ROOT / 'src' / 'it2flc_controller' / 'config').glob('realistic_32mm_*.yaml'))
SIM = load_preset(_PRESET)
T_END_S = 3.0
STEPS_M = (0.1, -0.1)
SEEDS = (0, 1)
#: Targets (never loosened to pass).
SS_ERROR_MAX_M = 1.0e-4
HUNTING_PP_MAX_M = 2.0e-5
OVERSHOOT_MAX_PCT = 2.0


def _figures(config: ControllerConfig, step_m: float, seed: int) -> tuple[float, float, float]:
    """Steady-state error [m], hunting peak-to-peak [m] and overshoot [%] of one step."""
    res = simulate_closed_loop(config, SIM.params, Profile.step(step_m), T_END_S,
                               sensor=SIM.sensor, rng=seed)
    x = res.position_m[:, 0]  # the true position
    r = res.setpoint_m[:, 0]
    tail = res.t_s > T_END_S - 1.0
    ss_error = float(np.max(np.abs(r[tail] - x[tail])))
    hunting = float(np.ptp(x[tail]))
    overshoot = 100.0 * max(0.0, float(np.max((x - x[0]) / step_m)) - 1.0)
    return ss_error, hunting, overshoot


def _meets(figures: tuple[float, float, float]) -> bool:
    ss_error, hunting, overshoot = figures
    return (ss_error <= SS_ERROR_MAX_M and hunting <= HUNTING_PP_MAX_M
            and overshoot <= OVERSHOOT_MAX_PCT)


def _text(figures: tuple[float, float, float]) -> str:
    ss_error, hunting, overshoot = figures
    return (f'steady-state error {ss_error * 1e3:.4f} mm, hunting {hunting * 1e3:.4f} mm pp, '
            f'overshoot {overshoot:.2f} %')


def _configs() -> dict[str, ControllerConfig]:
    return {p.name: ControllerConfig.from_params(load_params_yaml(p)) for p in _FILES}


CONFIGS = _configs()


def test_one_realistic_file_per_controller_type() -> None:
    """Each type has a file for the preset, the file is found as made for it, and every file
    switches the compensation on."""
    assert sorted(c.controller_type for c in CONFIGS.values()) == sorted(CONTROLLER_TYPES)
    for path in _FILES:
        assert preset_for(path, _PRESET.parent) == _PRESET
        assert path.name == f'realistic_32mm_{CONFIGS[path.name].controller_type}.yaml'
    for config in CONFIGS.values():
        assert config.u_overlap > 0.0 and config.e_rest > 0.0


@pytest.mark.parametrize('seed', SEEDS)
@pytest.mark.parametrize('step_m', STEPS_M)
@pytest.mark.parametrize('name', sorted(CONFIGS))
def test_realistic_file_positions_without_hunting(name: str, step_m: float, seed: int) -> None:
    """Steady-state error <= 0.1 mm, hunting <= 0.02 mm pp, overshoot <= 2 %."""
    figures = _figures(CONFIGS[name], step_m, seed)
    assert _meets(figures), f'{name}, step {step_m} m, seed {seed}: {_text(figures)}'


@pytest.mark.parametrize('kind', CONTROLLER_TYPES)
def test_without_compensation_the_targets_are_missed(kind: str) -> None:
    """The plain default and the file's gains with every compensation field 0 miss the
    targets on the same runs: the piston sticks more than 0.1 mm from the target, short of it
    or beyond it."""
    tuned = next(c for c in CONFIGS.values() if c.controller_type == kind)
    plain = ControllerConfig(controller_type=kind)
    uncompensated = tuned.replace(**dict.fromkeys(COMPENSATION_FIELDS, 0.0))
    for config in (plain, uncompensated):
        for step_m in STEPS_M:
            figures = _figures(config, step_m, SEEDS[0])
            assert not _meets(figures), f'{kind} {config}: {_text(figures)}'
            assert figures[0] > SS_ERROR_MAX_M, _text(figures)
