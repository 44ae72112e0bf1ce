"""Every shipped controller default is stable, with margins, on every plant we claim.

"Shipped" = ``ControllerConfig(controller_type=t)`` for every controller type (what the tuner
and ``from_params`` start from when no gains are given) and every controller parameter file
under ``src/*/config/`` (a new one is picked up here). Files there that are not controller
parameter files (the plant presets of ``pneu_plant_sim``, e.g. ``realistic_32mm.yaml``) are
skipped explicitly: each must be a plant preset that loads (tested), so nothing is skipped by
mistake.

Each runs a 0.1 m step (scalar loop, 1 ms, 3 s) on the plant it is made for:
``PlantParams.nominal()``, or for a file named ``<preset>_<type>.yaml`` the plant preset
``src/pneu_plant_sim/config/<preset>.yaml`` with its sensor model (seeded); its linearization
(``ca_tuner.scoring.margins.loop_tf``: surface slopes at the origin, plant at the operating
point, half-period ZOH delay) must have the classical margins; at the nominal plant and at
every one of the 32 Table 1 corners the loop must meet the margin limits of the robust cost
(``MarginLimits()``: PM >= 35 deg, GM >= 6 dB, delay margin >= 3 ms everywhere, PM >= 45 deg
nominal), and the 0.1 m step must settle on every corner (of that plant) too.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

from ca_tuner.scoring.closed_loop import simulate_closed_loop, simulate_scalar
from ca_tuner.scoring.margins import MarginLimits, loop_tf, margins_at_plants
from ca_tuner.scoring.metrics import step_metrics
from ca_tuner.scoring.presets import is_controller_params_file, preset_for
from ca_tuner.scoring.profile import Profile
from ca_tuner.tuning.offline import load_params_yaml
from it2flc_controller import CONTROLLER_TYPES, ControllerConfig
from pneu_plant_sim.driver.preset import load_preset
from pneu_plant_sim.linear import margins
from pneu_plant_sim.params import PlantParams, corners
from pneu_plant_sim.sensor import SensorModel

NOMINAL = PlantParams.nominal()
STEP_M, T_END_S = 0.1, 3.0
#: Bounds every shipped default must meet on the 0.1 m nominal step.
SETTLE_MAX_S = 0.5          # 2 % band (the defaults measure 0.31-0.40 s)
OVERSHOOT_MAX_PCT = 5.0     # (0-4.6 %)
SS_ERROR_MAX_M = 1.0e-4     # 0.1 % of the step, over the last 10 % of the run
#: Classical margins on the nominal linearization.
GAIN_MARGIN_MIN_DB = 6.0
PHASE_MARGIN_MIN_DEG = 45.0
#: 2 % settling bound of the 0.1 m step on every Table 1 corner (the defaults: 0.50-0.57 s)
CORNER_SETTLE_MAX_S = 1.0

_ROOT = Path(__file__).resolve().parents[4]  # the repository (test/scoring -> ca_tuner -> src)
_PRESETS = _ROOT / 'src' / 'pneu_plant_sim' / 'config'
#: Seed of the sensor noise of the preset runs.
NOISE_SEED = 0


class Shipped(NamedTuple):
    """A shipped config and the plant (and sensor model) it is made for."""

    name: str
    config: ControllerConfig
    plant: PlantParams
    sensor: SensorModel | None


def _shipped() -> tuple[list[Shipped], list[Path]]:
    """The shipped configs, and the YAML files under ``src/*/config`` that are skipped."""
    cases = [Shipped(f'default-{t}', ControllerConfig(controller_type=t), NOMINAL, None)
             for t in CONTROLLER_TYPES]
    skipped = []
    for path in sorted(_ROOT.glob('src/*/config/**/*.yaml')):
        if not is_controller_params_file(path):
            skipped.append(path)  # a plant preset (checked below), not a controller file
            continue
        config = ControllerConfig.from_params(load_params_yaml(path))
        preset = preset_for(path, _PRESETS)
        if preset is None:
            cases.append(Shipped(str(path.relative_to(_ROOT)), config, NOMINAL, None))
        else:
            sim = load_preset(preset)
            cases.append(Shipped(str(path.relative_to(_ROOT)), config, sim.params, sim.sensor))
    return cases, skipped


SHIPPED, SKIPPED = _shipped()


def test_every_controller_type_has_a_shipped_default() -> None:
    """The list above covers each type (so a new type cannot slip past this file)."""
    assert {c.config.controller_type for c in SHIPPED} >= set(CONTROLLER_TYPES)


def test_skipped_config_files_are_plant_presets() -> None:
    """Every YAML file under src/*/config that is not a controller file is a plant preset of
    plant_sim that loads; the controller files are found (the glob sees the repository)."""
    assert (_PRESETS / 'realistic_32mm.yaml') in SKIPPED
    for path in SKIPPED:
        load_preset(path)  # raises on anything else
    assert len(SHIPPED) > len(CONTROLLER_TYPES)


IDS = [c.name for c in SHIPPED]


@pytest.mark.parametrize('case', SHIPPED, ids=IDS)
def test_shipped_default_settles_a_nominal_step(case: Shipped) -> None:
    """0.1 m step: no NaN, no end stop, 2 % settling, overshoot and final error bounded."""
    config, plant = case.config, case.plant
    tr = simulate_scalar(config, plant, Profile.step(STEP_M), T_END_S, sensor=case.sensor,
                         rng=NOISE_SEED)
    assert np.all(np.isfinite(tr.position_m)) and np.all(np.isfinite(tr.command_v))
    assert np.max(np.abs(tr.position_m)) < plant.x_stop
    m = step_metrics(tr.t_s, tr.setpoint_m, tr.position_m, tr.command_v,
                     saturated=tr.saturated)
    figures = (f'settling {m.settling_time_s:.3f} s, overshoot {m.overshoot_pct:.2f} %, '
               f'steady-state error {m.steady_state_error_m:.3g} m, final error '
               f'{tr.setpoint_m[-1] - tr.position_m[-1]:.3g} m')
    assert m.settling_time_s <= SETTLE_MAX_S, figures
    assert m.overshoot_pct <= OVERSHOOT_MAX_PCT, figures
    assert m.steady_state_error_m <= SS_ERROR_MAX_M, figures
    assert abs(tr.setpoint_m[-1] - tr.position_m[-1]) <= SS_ERROR_MAX_M, figures


@pytest.mark.parametrize('config', [c.config for c in SHIPPED], ids=IDS)
def test_shipped_default_has_margins_on_the_nominal_linearization(
        config: ControllerConfig) -> None:
    """Closed-loop poles in the left half plane, GM >= 6 dB, PM >= 45 deg."""
    num, den, _ = loop_tf(config, NOMINAL)
    poles = np.roots(np.polyadd(den, num))
    assert np.all(poles.real < 0.0), poles
    gm, pm, _, _ = margins(num, den)
    gm_db = 20.0 * math.log10(gm) if math.isfinite(gm) else math.inf
    assert gm_db >= GAIN_MARGIN_MIN_DB, (gm_db, pm)
    assert pm >= PHASE_MARGIN_MIN_DEG, (gm_db, pm)


@pytest.mark.parametrize('config', [c.config for c in SHIPPED], ids=IDS)
def test_shipped_default_meets_the_margin_limits_at_every_corner(
        config: ControllerConfig) -> None:
    """Nominal plant and the 32 corners: stable, and no margin below ``MarginLimits()``."""
    limits = MarginLimits()
    named = margins_at_plants(config)
    nominal = named[0][1]
    every = [m for _, m in named]
    worst = {
        'GM [dB]': min(every, key=lambda m: m.gain_margin_db),
        'PM [deg]': min(every, key=lambda m: m.phase_margin_deg),
        'DM [s]': min(every, key=lambda m: m.delay_margin_s),
    }
    figures = ', '.join(f'{k} {getattr(m, a):.4g} at {named[every.index(m)][0]}'
                        for (k, m), a in zip(worst.items(), ('gain_margin_db',
                                                             'phase_margin_deg',
                                                             'delay_margin_s'), strict=True))
    assert len(named) == 33
    assert all(m.closed_loop_stable for m in every), figures
    assert limits.violation(nominal, every) == 0.0, figures


@pytest.mark.parametrize('case', SHIPPED, ids=IDS)
def test_shipped_default_settles_a_step_on_every_corner(case: Shipped) -> None:
    """0.1 m step on each of the 32 corners (batch loop): settles within 1 s, overshoot <= 5 %."""
    named = corners(case.plant)
    plants = [p for _, p in named]
    res = simulate_closed_loop([case.config] * len(plants), plants, Profile.step(STEP_M),
                               T_END_S, sensor=case.sensor, rng=NOISE_SEED)
    for (name, _), tr in zip(named, res.traces(), strict=True):
        m = step_metrics(tr.t_s, tr.setpoint_m, tr.position_m, tr.command_v,
                         saturated=tr.saturated)
        figures = f'{name}: settling {m.settling_time_s:.3f} s, overshoot {m.overshoot_pct:.2f} %'
        assert m.settling_time_s <= CORNER_SETTLE_MAX_S, figures
        assert m.overshoot_pct <= OVERSHOOT_MAX_PCT, figures
