"""Tests of the noisy-episode mode of the cost (ca_tuner.scoring.noise, make_cost(noise=))."""

from __future__ import annotations

import numpy as np
import pytest

from ca_tuner.errors import TunerError
from ca_tuner.scoring.closed_loop import simulate_closed_loop
from ca_tuner.scoring.cost import CostWeights, make_cost, trajectory_cost
from ca_tuner.scoring.metrics import step_metrics
from ca_tuner.scoring.noise import EpisodeNoise, rig_sensor
from ca_tuner.scoring.profile import Profile
from ca_tuner.tuning.offline import offline_space
from it2flc_controller import ControllerConfig
from pneu_plant_sim.params import PlantParams, corners
from pneu_plant_sim.sensor import SensorModel

SPACE = offline_space(['Kp', 'Kd', 'Ka'])
#: the default IT2 gains (kp 5.5, kd 0.04, ka 8)
X_DEFAULT = np.array([[ControllerConfig().kp, ControllerConfig().kd, ControllerConfig().ka]])
#: the spread stated in ca_tuner.scoring.noise and doc/tuning.md: std / mean of the cost of the
#: default gains with the default noise (3 s run), 3.2 % over 4000 evaluations (estimates from 50
#: evaluations: 1.9-3.9 % for 80 % of 40 seeds)
STATED_SPREAD = 0.032


def _batch(x: np.ndarray, k: int) -> np.ndarray:
    return np.repeat(np.atleast_2d(x), k, axis=0)


def test_off_by_default_and_the_noise_free_cost_is_what_it_was() -> None:
    """Without noise the cost is the closed loop + metrics + trajectory cost of the true
    position, bit for bit, and repeats exactly; without_noise() of a noisy cost is that cost."""
    x = np.array([[5.5, 0.04, 8.0], [12.0, 0.1, 20.0]])
    cost = make_cost(SPACE, t_end_s=1.0)
    assert cost.noise is None
    c1, c2 = cost(x), cost(x)
    assert np.array_equal(c1, c2) and cost.noise_calls == 0
    cfgs = [ControllerConfig(kp=r[0], kd=r[1], ka=r[2]) for r in x]
    res = simulate_closed_loop(cfgs, PlantParams.nominal(), Profile.step(0.1), 1.0,
                               record='minimal')
    run_s = float(res.t_s[-1] - res.t_s[0])
    for b in range(2):
        m = step_metrics(res.t_s, res.setpoint_m[:, b], res.position_m[:, b],
                         res.command_v[:, b], saturated=res.saturated[:, b])
        assert c1[b] == trajectory_cost(m, CostWeights(), run_s=run_s,
                                        hit_stop=bool(res.hit_stop[b]))[0]
    noisy = make_cost(SPACE, t_end_s=1.0, noise=EpisodeNoise(seed=2))
    assert not np.array_equal(noisy(x), c1)
    quiet = noisy.without_noise()
    assert quiet.noise is None and quiet.nfev == 0 and np.array_equal(quiet(x), c1)


def test_zero_noise_gives_the_noise_free_cost_exactly() -> None:
    """The noisy path with every amplitude 0 is the noise-free cost, bit for bit (so the noisy
    cost differs by its noise only), on the nominal plant and on corners."""
    zero = EpisodeNoise(sensor=SensorModel(), load_force_n=0.0, start_jitter_m=0.0, seed=5)
    x = np.array([[5.5, 0.04, 8.0], [3.0, 0.2, 15.0]])
    for kw in ({}, {'mode': 'worst', 'plants': [p for _, p in corners()[:3]]}):
        quiet = make_cost(SPACE, t_end_s=0.6, **kw)  # type: ignore[arg-type]
        noisy = make_cost(SPACE, t_end_s=0.6, noise=zero, **kw)  # type: ignore[arg-type]
        assert np.array_equal(noisy(x), quiet(x)) and noisy.noise_calls == 1


def test_noisy_cost_is_the_closed_loop_of_its_draw() -> None:
    """A noisy call is the closed loop with the draw of EpisodeNoise.draw(call): its start
    positions, one load step per member and the sensor noise of each candidate's own stream,
    scored on the measured position."""
    noise = EpisodeNoise(seed=11)
    cost = make_cost(SPACE, t_end_s=0.8, noise=noise)
    x = np.array([[5.5, 0.04, 8.0], [5.5, 0.04, 8.0], [9.0, 0.05, 12.0]])
    cost(x[:1])  # call 0
    ev = cost.evaluate(x, keep_result=True)  # call 1
    draw = noise.draw(1, np.zeros((3, 1)), 0.8)
    assert len(draw.rngs) == 3
    assert ev.result is not None
    np.testing.assert_array_equal(ev.result.initial_position_m, draw.start_m)
    assert np.all(np.abs(draw.start_m) <= noise.start_jitter_m) and len(set(draw.start_m)) == 3
    forces = [d.force for d in draw.disturbances]
    assert all(abs(f) <= noise.load_force_n for f in forces) and len(set(forces)) == 3
    assert all(0.0 <= d.step_time < 0.8 for d in draw.disturbances)
    cfgs = [ControllerConfig(kp=r[0], kd=r[1], ka=r[2]) for r in x]
    res = simulate_closed_loop(cfgs, PlantParams.nominal(), Profile.step(0.1), 0.8,
                               initial_position=draw.start_m, disturbance=draw.disturbances,
                               sensor=noise.sensor, rng=draw.rngs, record='minimal')
    assert not np.array_equal(res.measured_m, res.position_m)
    np.testing.assert_array_equal(res.measured_m, ev.result.measured_m)
    run_s = float(res.t_s[-1] - res.t_s[0])
    for b in range(3):
        m = step_metrics(res.t_s, res.setpoint_m[:, b], res.measured_m[:, b],
                         res.command_v[:, b], saturated=res.saturated[:, b])
        assert ev.cost[b] == trajectory_cost(m, CostWeights(), run_s=run_s,
                                             hit_stop=bool(res.hit_stop[b]))[0]


def test_reproducible_for_a_seed_and_fresh_for_every_evaluation() -> None:
    """Same seed, same calls: the same costs; the same x twice (in a batch or in two calls)
    and another seed differ; a cost resumed at call 2 continues the stream."""
    x = np.array([[5.5, 0.04, 8.0], [5.5, 0.04, 8.0], [7.0, 0.06, 9.0]])
    a = make_cost(SPACE, t_end_s=1.0, noise=EpisodeNoise(seed=3))
    b = make_cost(SPACE, t_end_s=1.0, noise=EpisodeNoise(seed=3))
    ca = [a(x) for _ in range(3)]
    cb = [b(x) for _ in range(3)]
    for u, v in zip(ca, cb):
        assert np.array_equal(u, v)
    assert ca[0][0] != ca[0][1]          # the same gains twice in one batch
    assert ca[0][0] != ca[1][0]          # ... and in two calls
    assert a.noise_calls == 3
    other = make_cost(SPACE, t_end_s=1.0, noise=EpisodeNoise(seed=4))(x)
    assert not np.array_equal(other, ca[0])
    resumed = make_cost(SPACE, t_end_s=1.0, noise=EpisodeNoise(seed=3))
    resumed.noise_calls = 2
    assert np.array_equal(resumed(x), ca[2])


def test_a_candidates_noise_is_its_own_stream() -> None:
    """Row r of call c draws from stream (c, r): its start offsets, loads and times for its P
    plants, in that order; a chunk given first_row draws the rows of the whole population, and
    the streams of two rows or two calls differ."""
    noise = EpisodeNoise(seed=6)
    x_init = np.array([[0.0, 0.1, -0.1]] * 4)
    whole = noise.draw(2, x_init, 1.5)
    chunk = noise.draw(2, x_init[1:3], 1.5, first_row=1)
    np.testing.assert_array_equal(chunk.start_m, whole.start_m[3:9])
    assert chunk.disturbances == whole.disturbances[3:9]
    gen = noise.stream(2, 1)
    np.testing.assert_array_equal(chunk.start_m[:3],
                                  x_init[1] + noise.start_jitter_m * gen.uniform(-1, 1, 3))
    forces = noise.load_force_n * gen.uniform(-1, 1, 3)
    times = gen.uniform(0.0, 1.5, 3)
    assert [(d.step_time, d.force) for d in chunk.disturbances[:3]] == list(zip(times, forces))
    # the generator handed on continues that stream (the sensor noise of the row's members)
    assert chunk.rngs[0].standard_normal() == gen.standard_normal()
    assert noise.stream(2, 0).random() != noise.stream(2, 1).random() != \
        noise.stream(3, 1).random()


def test_spread_of_the_default_gains_is_the_stated_one() -> None:
    """The std / mean of 50 evaluations of the default gains (3 s run, default noise) is in
    a band around the value stated in the docs for each of 4 seeds, and that of the 200 within
    25 % of it; without the load step the spread is a small fraction of it (the load step is
    most of the noise)."""
    pooled = []
    for seed in range(4):
        v = make_cost(SPACE, noise=EpisodeNoise(seed=seed))(_batch(X_DEFAULT, 50))
        spread = float(np.std(v, ddof=1) / np.mean(v))
        assert 0.6 * STATED_SPREAD <= spread <= 1.5 * STATED_SPREAD, (seed, spread)
        pooled.append(v)
    v = np.concatenate(pooled)
    assert float(np.std(v, ddof=1) / np.mean(v)) == pytest.approx(STATED_SPREAD, rel=0.25)
    v = make_cost(SPACE, noise=EpisodeNoise(seed=0, load_force_n=0.0))(_batch(X_DEFAULT, 50))
    assert 0.0 < float(np.std(v, ddof=1) / np.mean(v)) < 0.1 * STATED_SPREAD


def test_load_at_start_and_sensor_defaults() -> None:
    """load_time='start' switches every load on at t = 0; the default sensor is the rig's."""
    noise = EpisodeNoise(load_time='start', seed=1)
    draw = noise.draw(0, np.zeros((2, 2)), 2.0)
    assert [d.step_time for d in draw.disturbances] == [0.0] * 4
    assert noise.sensor == rig_sensor() == SensorModel(q_position=1e-6, noise_pressure=300.0)
    d = noise.to_dict()
    assert d['load_time'] == 'start' and d['sensor']['q_position'] == 1e-6  # type: ignore[index]


@pytest.mark.parametrize(('kw', 'word'), [
    ({'load_force_n': -1.0}, 'load_force_n=-1.0'),
    ({'start_jitter_m': float('nan')}, 'start_jitter_m=nan'),
    ({'load_time': 'later'}, "load_time='later'"),
    ({'seed': -2}, 'seed=-2'),
    ({'seed': 1.5}, 'seed=1.5'),
    ({'sensor': 'rig'}, "sensor='rig'"),
])
def test_bad_noise_settings_name_the_value(kw: dict[str, object], word: str) -> None:
    with pytest.raises(TunerError, match=word.replace('[', r'\[').replace('.', r'\.')):
        EpisodeNoise(**kw)  # type: ignore[arg-type]


def test_bad_noise_arguments() -> None:
    with pytest.raises(TunerError, match='noise must be EpisodeNoise'):
        make_cost(SPACE, noise='rig')  # type: ignore[arg-type]
    with pytest.raises(TunerError, match='call index -1'):
        EpisodeNoise().stream(-1)
    with pytest.raises(TunerError, match='row index -2'):
        EpisodeNoise().stream(0, -2)
    with pytest.raises(TunerError, match=r'shape \(candidates, plants\), got \(4,\)'):
        EpisodeNoise().draw(0, np.zeros(4), 1.0)
    with pytest.raises(TunerError, match='first_row=-1'):
        EpisodeNoise().draw(0, np.zeros((1, 1)), 1.0, first_row=-1)
    with pytest.raises(TunerError, match='noise_call=-3'):
        make_cost(SPACE, t_end_s=0.1, noise=EpisodeNoise()).evaluate(X_DEFAULT, noise_call=-3)
    # a jitter that leaves the stroke is refused by the closed loop, naming the position
    cost = make_cost(SPACE, t_end_s=0.1, noise=EpisodeNoise(start_jitter_m=1.0, seed=0))
    with pytest.raises(TunerError, match='end stops'):
        cost(_batch(X_DEFAULT, 8))


def test_the_sims_noisy_episodes_draw_what_episode_noise_draws() -> None:
    """plant_sim's noisy-episode mode (pneu_plant_sim.driver.episodes) draws at reset r what
    EpisodeNoise(seed).draw(r, [[x0]], window) draws for its one member (row 0), value for
    value (load time 'random' over the window; a window of 0 is 'start'), and the preset is
    EpisodeNoise's defaults on the tuner's default episode (hold 0.2 s + 1.0 s)."""
    from pneu_plant_sim.driver.episodes import EpisodeVariation
    from pneu_plant_sim.driver.preset import load_preset

    for window, load_time in ((1.2, 'random'), (0.0, 'start')):
        sim = EpisodeVariation(load_force_n=15.0, load_window_s=window, start_jitter_m=5e-3)
        noise = EpisodeNoise(seed=9, load_time=load_time)  # type: ignore[arg-type]
        for r in range(5):
            d = sim.draw(9, r, 0.02)
            off = noise.draw(r, [[0.02]], window)
            assert d.start_m == off.start_m[0]
            assert d.load_force_n == off.disturbances[0].force
            assert d.load_time_s == off.disturbances[0].step_time
    cfg = load_preset('noisy_episodes')
    defaults = EpisodeNoise()
    assert cfg.sensor == defaults.sensor == rig_sensor()
    assert cfg.episodes.load_force_n == defaults.load_force_n
    assert cfg.episodes.start_jitter_m == defaults.start_jitter_m
    assert cfg.episodes.load_window_s == 1.2 and defaults.load_time == 'random'
