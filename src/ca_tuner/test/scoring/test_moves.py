"""Tests of the move benchmark (``ca_tuner.scoring.moves``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ca_tuner.errors import TunerError
from ca_tuner.scoring.moves import (
    METRICS,
    Move,
    MoveMetrics,
    MoveTargets,
    move_plants,
    run_moves,
    run_moves_batch,
    standard_moves,
    summarize,
)
from it2flc_controller import ControllerConfig
from pneu_plant_sim.driver.preset import load_preset
from pneu_plant_sim.params import PlantParams

NOM = PlantParams.nominal()
PID = ControllerConfig(controller_type='pid')


def test_standard_moves_cover_sizes_directions_starts_inside_the_stroke() -> None:
    """5 sizes x 2 directions x 3 starts, less the two 200 mm steps towards the near end
    stop; the hold's load is 15 % of A (Ps - Pa); the track is 200 mm."""
    moves = standard_moves(NOM)
    steps = [m for m in moves if m.kind == 'step']
    assert len(steps) == 28 and len(moves) == 30
    assert {round(m.start_m, 4) for m in steps} == {-0.1245, 0.0, 0.1245}
    assert {round(abs(m.size_m), 3) for m in steps} == {0.002, 0.01, 0.05, 0.1, 0.2}
    assert all(abs(m.start_m + m.size_m) <= NOM.x_stop - 0.025 for m in steps)
    assert sum(m.size_m > 0 for m in steps) == sum(m.size_m < 0 for m in steps) == 14
    (hold,) = [m for m in moves if m.kind == 'hold']
    assert hold.load_n == pytest.approx(0.15 * NOM.A * (NOM.Ps - 101_325.0))
    assert 60.0 < hold.load_n < 70.0
    (track,) = [m for m in moves if m.kind == 'track']
    assert track.size_m == 0.2 and track.duration_s == 0.6
    assert len({m.name for m in moves}) == len(moves)


def test_move_plants_are_the_base_its_mass_and_its_corners() -> None:
    plants = move_plants(NOM)
    assert len(plants) == 19 and plants[0] == ('preset', NOM)
    assert plants[1][1].M == pytest.approx(0.7 * NOM.M)
    assert plants[2][1].M == pytest.approx(1.3 * NOM.M)
    assert len({p for _, p in plants}) == 19
    with pytest.raises(TunerError, match='mass_share'):
        move_plants(NOM, mass_share=1.5)


def test_an_ideal_plant_settles_every_step_without_hunting() -> None:
    """PD default on the paper's plant: every move settles, no hunting, no final error; the
    100 mm step's settling is the step metrics' one; the band floor applies to 2 mm."""
    moves = [m for m in standard_moves(NOM) if m.start_m == 0.0
             and round(abs(m.size_m), 3) in (0.002, 0.1)]
    moves += [m for m in standard_moves(NOM) if m.kind != 'step']
    res = run_moves(PID, [('nominal', NOM)], moves)
    assert len(res) == len(moves) == 6
    for m in res:
        assert m.hunting_pp_m < 1e-7, m
        assert m.steady_state_error_m < 1e-6, m
        if m.kind == 'step':
            assert 0.1 < m.settling_time_s < 1.0, m
            assert m.overshoot_pct < 1.0, m
    hold = next(m for m in res if m.kind == 'hold')
    assert 1e-3 < hold.peak_error_m < 0.05  # the load pushes, the loop recovers
    track = next(m for m in res if m.kind == 'track')
    # a PD without feed-forward lags a 0.625 m/s peak-speed move by some 55 mm (measured)
    assert 0.0 < track.tracking_rms_m <= track.peak_error_m < 0.1
    # the band floor: a wider band settles no later
    small = next(m for m in moves if m.kind == 'step' and abs(m.size_m) < 0.005)
    (wide,) = run_moves(PID, [('nominal', NOM)], [small], band_floor_m=5e-4)
    (narrow,) = run_moves(PID, [('nominal', NOM)], [small], band_floor_m=1e-6)
    assert wide.settling_time_s <= narrow.settling_time_s


def test_the_realistic_preset_shows_the_stuck_defaults() -> None:
    """With stiction and valve overlap the plain PD stops short of a 10 mm step (the command
    near the target stays inside the valve's dead band): the benchmark sees it."""
    cfg = load_preset('realistic_32mm')
    move = next(m for m in standard_moves(cfg.params)
                if m.kind == 'step' and m.start_m == 0.0 and m.size_m == pytest.approx(0.01))
    (m,) = run_moves(PID, [('preset', cfg.params)], [move], sensor=cfg.sensor)
    assert m.steady_state_error_m > 1e-3 and math.isinf(m.settling_time_s)
    assert not MoveTargets().check([m])[1].met
    # seeded: the same run twice is the same
    assert run_moves(PID, [('preset', cfg.params)], [move], sensor=cfg.sensor) == [m]


def test_summarize_and_targets() -> None:
    def mm(kind: str, **kw: float) -> MoveMetrics:
        base = dict.fromkeys(METRICS, 0.0)
        base.update(kw)
        return MoveMetrics(move=f'{kind} 100 mm', plant='p', kind=kind, **base)

    rows = [mm('step', overshoot_pct=1.0, settling_time_s=0.2, hunting_pp_m=1e-5),
            mm('step', overshoot_pct=3.0, settling_time_s=0.3, steady_state_error_m=2e-4),
            mm('hold', overshoot_pct=math.nan, settling_time_s=math.nan)]
    s = summarize(rows)
    assert s['overshoot_pct'] == (3.0, 2.0)
    assert s['settling_time_s'] == (0.3, 0.25)
    assert s['hunting_pp_m'][0] == 1e-5
    checks = {r.name: r for r in MoveTargets().check(rows)}
    assert checks['hunting_pp_m'].met
    assert not checks['steady_state_error_m'].met and checks['steady_state_error_m'].worst == 2e-4
    assert not checks['overshoot_pct'].met
    assert not checks['settling_time_s (100 mm)'].met
    assert all(np.isfinite([r.worst for r in checks.values()]))


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(TunerError, match='at least one plant'):
        run_moves(PID, [])
    short = Move('short', 'step', 0.0, 0.01, 0.5)
    with pytest.raises(TunerError, match='must exceed window_s'):
        run_moves(PID, [('n', NOM)], [short])


def test_run_moves_batch_is_run_moves_per_config() -> None:
    """Several configs in one batch: without a sensor model each config's metrics equal
    run_moves of it alone; one config alone equals run_moves also with the sensor model."""
    moves = [m for m in standard_moves(NOM) if m.kind == 'hold'
             or (m.kind == 'step' and m.start_m == 0.0 and m.size_m == pytest.approx(0.01))]
    plants = move_plants(NOM)[:2]
    configs = [PID, PID.replace(kp=12.0), ControllerConfig(controller_type='t1')]
    batch = run_moves_batch(configs, plants, moves)
    assert len(batch) == 3
    for config, metrics in zip(configs, batch, strict=True):
        assert metrics == run_moves(config, plants, moves)
    cfg = load_preset('realistic_32mm')
    (alone,) = run_moves_batch([PID], [('preset', cfg.params)], moves[:1], sensor=cfg.sensor)
    assert alone == run_moves(PID, [('preset', cfg.params)], moves[:1], sensor=cfg.sensor)
    with pytest.raises(TunerError, match='at least one config'):
        run_moves_batch([], plants, moves)
