"""Tests of the controller-independent settling floor (``ca_tuner.scoring.floor``)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ca_tuner.errors import TunerError
from ca_tuner.scoring.floor import _run_policy, settling_floor
from ca_tuner.scoring.metrics import step_metrics
from ca_tuner.scoring.moves import move_plants, run_moves, standard_moves
from ca_tuner.tuning.offline import load_params_yaml
from it2flc_controller import ControllerConfig
from pneu_plant_sim.driver.preset import load_preset
from pneu_plant_sim.integrate import choose_substeps, simulate
from pneu_plant_sim.model import X, initial_state
from pneu_plant_sim.params import PlantParams

_ROOT = Path(__file__).resolve().parents[4]
SIM = load_preset(_ROOT / 'src' / 'pneu_plant_sim' / 'config' / 'realistic_32mm.yaml')
PRESET = SIM.params
BAND = 0.002  # 2 % of 100 mm [m]
DT = 2.5e-4  # the floor's hold period [s]


def _force_bound(p: PlantParams, distance_m: float) -> float:
    """Shortest time [s] over ``distance_m`` from rest under the largest pressure force
    ``A (Ps - Patm)`` less the Coulomb friction (no viscous term): ``sqrt(2 d M / F)``."""
    force = p.A * (p.Ps - p.Patm) - p.Fc
    return math.sqrt(2.0 * distance_m * p.M / force)


def test_reach_floor_is_below_the_settling_of_closed_loop_runs() -> None:
    """The shipped PID file on two 100 mm moves (from an end and from mid-stroke) on the
    preset and its mass +30 %: its settling time is at least every floor of the same move
    and plant; the floors are ordered reach <= brake-limited entry <= bang-bang settling."""
    config = ControllerConfig.from_params(load_params_yaml(
        _ROOT / 'src' / 'it2flc_controller' / 'config' / 'realistic_32mm_pid.yaml'))
    plants = [(n, p) for n, p in move_plants(PRESET) if n in ('preset', 'M +30%')]
    moves = [m for m in standard_moves(PRESET)
             if m.name in ('step +100 mm from +125 mm', 'step -100 mm from +0 mm')]
    assert len(plants) == 2 and len(moves) == 2
    runs = run_moves(config, plants, moves, sensor=SIM.sensor, seed=0)
    by_plant = dict(plants)
    by_move = {m.name: m for m in moves}
    for m in runs:
        move = by_move[m.move]
        floor = settling_floor(by_plant[m.plant], move.start_m, move.size_m)
        assert floor.reach_time_s <= floor.brake_entry_s <= floor.settle_s < math.inf
        assert floor.reach_time_s < floor.brake_entry_s < m.settling_time_s, (m, floor)


def test_a_heavier_mass_gives_a_longer_floor() -> None:
    """Mass 1 kg against 4 kg, same move: the reach floor and the brake-limited entry grow."""
    light = settling_floor(replace(PRESET, M=1.0), 0.0, 0.1, search_rounds=0)
    heavy = settling_floor(replace(PRESET, M=4.0), 0.0, 0.1, search_rounds=0)
    assert heavy.reach_time_s > 1.2 * light.reach_time_s
    assert heavy.brake_entry_s > 1.2 * light.brake_entry_s
    assert heavy.peak_velocity_m_s < light.peak_velocity_m_s
    assert math.isinf(light.settle_s) and light.switch_times_s[0] != light.switch_times_s[0]


def test_reach_floor_respects_the_constant_force_bound_and_meets_it_for_a_heavy_mass() -> None:
    """No plant moves faster than the constant largest pressure force allows (the pressures
    stay within ``[Patm, Ps]``, sliding friction is at least ``Fc``); for a heavy mass
    without viscous damping the chambers reach ``Ps`` and ``Patm`` long before the band, so
    the reach floor comes within a few per cent of that analytic time."""
    for _, p in move_plants(PRESET):
        for start, step in ((-0.1245, 0.1), (0.1245, -0.1), (0.0, 0.1)):
            r = settling_floor(p, start, step, search_rounds=0)
            assert r.reach_time_s >= _force_bound(p, abs(step) - BAND)
    heavy = replace(PRESET, M=100.0, b=0.0)
    r = settling_floor(heavy, 0.0, 0.1, search_rounds=0)
    bound = _force_bound(heavy, 0.1 - BAND)
    assert bound <= r.reach_time_s <= 1.08 * bound, (r.reach_time_s, bound)


def test_no_other_input_reaches_the_band_earlier() -> None:
    """The full valve is the fastest way to the band: constant partial commands, an early
    reverse pulse, a late start and random piecewise-constant commands reach it later."""
    p = PRESET
    start, step = 0.1245, -0.1
    floor = settling_floor(p, start, step, search_rounds=0)
    n = 600  # 0.15 s
    rng = np.random.default_rng(1)
    inputs = [np.full(n, -u) for u in (9.9, 9.0, 7.0, 5.0)]
    pulse = np.full(n, -10.0)
    pulse[:8] = 10.0
    late = np.full(n, -10.0)
    late[:4] = 0.0
    inputs += [pulse, late]
    for _ in range(26):
        levels = np.clip(-10.0 + rng.exponential(3.0, 15) * rng.choice([-1.0, 1.0], 15),
                         -10.0, 10.0)
        inputs.append(np.repeat(levels, n // 15 + 1)[:n])
    u = np.array(inputs)
    _, states = simulate([p] * len(u), u, DT, x0=np.repeat(initial_state(p, start)[None, :],
                                                            len(u), axis=0))
    hit = -(states[:, :, X] - (start + step)) >= -BAND  # inside the band or beyond
    first = np.where(hit.any(axis=1), hit.argmax(axis=1) * DT, np.inf)
    assert np.all(first >= floor.reach_time_s)
    assert np.any(np.isfinite(first))


def test_the_bang_bang_input_settles_as_the_benchmark_measures() -> None:
    """The reported switch times, run again over the 3 s window, settle at the reported time
    by :func:`~ca_tuner.scoring.metrics.step_metrics` (the benchmark's definition), and the
    piston is at rest in the band at the end."""
    start, step = -0.1245, 0.1
    floor = settling_floor(PRESET, start, step)
    assert math.isfinite(floor.settle_s) and floor.band_m == BAND
    t1, t2, t3 = floor.switch_times_s
    assert 0.0 < t1 < t2 <= t3 and t1 < floor.settle_s
    n = int(round(3.0 / DT))
    k1, k2, k3 = (np.array([int(round(v / DT))]) for v in (t1, t2, t3))
    pos = _run_policy(PRESET, initial_state(PRESET, start)[None, :], k1, k2, k3, n, DT,
                      choose_substeps(PRESET, DT), 10.0)[0]
    t = np.arange(n + 1) * DT
    m = step_metrics(t, np.full(n + 1, start + step), pos, settle_band=0.02)
    assert m.settling_time_s == pytest.approx(floor.settle_s, abs=1e-9)
    assert abs(pos[-1] - (start + step)) <= BAND and np.ptp(pos[-400:]) < 1e-6


def test_bad_moves_are_refused() -> None:
    """A zero step, or a target beyond the end stops."""
    with pytest.raises(TunerError):
        settling_floor(PRESET, 0.0, 0.0)
    with pytest.raises(TunerError):
        settling_floor(PRESET, 0.2, 0.1)
