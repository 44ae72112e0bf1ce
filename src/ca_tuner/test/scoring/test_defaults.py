"""Every shipped controller default is stable, with margins, on every plant we claim.

"Shipped" = ``ControllerConfig(controller_type=t)`` for every controller type (what the tuner
and ``from_params`` start from when no gains are given) and every controller parameter file
under ``src/*/config/`` (none at the time of writing; a new one is picked up here).

Each runs a 0.1 m step on ``PlantParams.nominal()`` (scalar loop, 1 ms, 3 s) and its
linearization (``ca_tuner.scoring.margins.loop_tf``: surface slopes at the origin, plant at the
operating point, half-period ZOH delay) must have the classical margins; at the nominal plant
and at every one of the 32 Table 1 corners the loop must meet the margin limits of the robust
cost (``MarginLimits()``: PM >= 35 deg, GM >= 6 dB, delay margin >= 3 ms everywhere, PM >= 45
deg nominal), and the 0.1 m step must settle on every corner too.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ca_tuner.scoring.closed_loop import simulate_closed_loop, simulate_scalar
from ca_tuner.scoring.margins import MarginLimits, loop_tf, margins_at_plants
from ca_tuner.scoring.metrics import step_metrics
from ca_tuner.scoring.profile import Profile
from ca_tuner.tuning.offline import load_params_yaml
from it2flc_controller import CONTROLLER_TYPES, ControllerConfig
from pneu_plant_sim.linear import margins
from pneu_plant_sim.params import PlantParams, corners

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

_ROOT = Path(__file__).resolve().parents[3]


def _shipped() -> list[tuple[str, ControllerConfig]]:
    cases = [(f'default-{t}', ControllerConfig(controller_type=t)) for t in CONTROLLER_TYPES]
    for path in sorted(_ROOT.glob('src/*/config/**/*.yaml')):
        cases.append((str(path.relative_to(_ROOT)),
                      ControllerConfig.from_params(load_params_yaml(path))))
    return cases


SHIPPED = _shipped()


def test_every_controller_type_has_a_shipped_default() -> None:
    """The list above covers each type (so a new type cannot slip past this file)."""
    assert {c.controller_type for _, c in SHIPPED} >= set(CONTROLLER_TYPES)


@pytest.mark.parametrize('config', [c for _, c in SHIPPED], ids=[n for n, _ in SHIPPED])
def test_shipped_default_settles_a_nominal_step(config: ControllerConfig) -> None:
    """0.1 m step: no NaN, no end stop, 2 % settling, overshoot and final error bounded."""
    tr = simulate_scalar(config, NOMINAL, Profile.step(STEP_M), T_END_S)
    assert np.all(np.isfinite(tr.position_m)) and np.all(np.isfinite(tr.command_v))
    assert np.max(np.abs(tr.position_m)) < NOMINAL.x_stop
    m = step_metrics(tr.t_s, tr.setpoint_m, tr.position_m, tr.command_v,
                     saturated=tr.saturated)
    figures = (f'settling {m.settling_time_s:.3f} s, overshoot {m.overshoot_pct:.2f} %, '
               f'steady-state error {m.steady_state_error_m:.3g} m, final error '
               f'{tr.setpoint_m[-1] - tr.position_m[-1]:.3g} m')
    assert m.settling_time_s <= SETTLE_MAX_S, figures
    assert m.overshoot_pct <= OVERSHOOT_MAX_PCT, figures
    assert m.steady_state_error_m <= SS_ERROR_MAX_M, figures
    assert abs(tr.setpoint_m[-1] - tr.position_m[-1]) <= SS_ERROR_MAX_M, figures


@pytest.mark.parametrize('config', [c for _, c in SHIPPED], ids=[n for n, _ in SHIPPED])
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


@pytest.mark.parametrize('config', [c for _, c in SHIPPED], ids=[n for n, _ in SHIPPED])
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


@pytest.mark.parametrize('config', [c for _, c in SHIPPED], ids=[n for n, _ in SHIPPED])
def test_shipped_default_settles_a_step_on_every_corner(config: ControllerConfig) -> None:
    """0.1 m step on each of the 32 corners (batch loop): settles within 1 s, overshoot <= 5 %."""
    plants = [p for _, p in corners()]
    res = simulate_closed_loop([config] * len(plants), plants, Profile.step(STEP_M), T_END_S)
    for (name, _), tr in zip(corners(), res.traces(), strict=True):
        m = step_metrics(tr.t_s, tr.setpoint_m, tr.position_m, tr.command_v,
                         saturated=tr.saturated)
        figures = f'{name}: settling {m.settling_time_s:.3f} s, overshoot {m.overshoot_pct:.2f} %'
        assert m.settling_time_s <= CORNER_SETTLE_MAX_S, figures
        assert m.overshoot_pct <= OVERSHOOT_MAX_PCT, figures
