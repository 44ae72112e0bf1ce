"""Tests of the noisy-episode mode (driver/episodes.py, and its use in SimConfig and SimAxis)."""

from __future__ import annotations

import doctest

import numpy as np
import pytest

from pneu_plant_sim.driver import episodes, reports
from pneu_plant_sim.driver.axis import SimAxis
from pneu_plant_sim.driver.config import SimConfig, parameter_table
from pneu_plant_sim.driver.episodes import EpisodeVariation, ResetDraw
from pneu_plant_sim.driver.preset import load_preset
from pneu_plant_sim.errors import PlantError
from pneu_plant_sim.integrate import PlantStepper
from pneu_plant_sim.model import X, initial_state

MS = 1_000_000
RIG = {'episode_load_force_n': 15.0, 'episode_load_window_s': 1.2,
       'episode_start_jitter_m': 5e-3}


def _values(**changes: object) -> dict[str, object]:
    values = {name: default for name, default, _, _ in parameter_table()}
    values.update(changes)
    return values


def _cfg(**changes: object) -> SimConfig:
    return SimConfig.from_values(_values(**changes))


def test_doctests() -> None:
    assert doctest.testmod(episodes, raise_on_error=True).attempted > 0


def test_draws_are_reproducible_from_the_seed_and_differ_per_reset() -> None:
    """The same (seed, reset) draws the same values; another reset or seed draws others."""
    v = EpisodeVariation(15.0, 1.2, 5e-3)
    assert v.draw(7, 3, 0.01) == v.draw(7, 3, 0.01)
    draws = {v.draw(7, r, 0.01) for r in range(20)}
    assert len({d.start_m for d in draws}) == 20 and len({d.load_force_n for d in draws}) == 20
    assert v.draw(8, 3, 0.01).load_force_n != v.draw(7, 3, 0.01).load_force_n
    assert v.draw(7, 3, 0.01).index == 3


def test_draws_lie_within_the_bounds_and_cover_them() -> None:
    """Start in x0 +- jitter, force in +-F, time in [0, window), spread over those ranges."""
    v = EpisodeVariation(15.0, 1.2, 5e-3)
    d = [v.draw(0, r, -0.02) for r in range(2000)]
    start = np.array([x.start_m for x in d]) + 0.02
    force = np.array([x.load_force_n for x in d])
    when = np.array([x.load_time_s for x in d])
    assert np.all(np.abs(start) <= 5e-3) and np.all(np.abs(force) <= 15.0)
    assert np.all((when >= 0.0) & (when < 1.2))
    assert start.min() < -4.9e-3 and start.max() > 4.9e-3
    assert force.min() < -14.9 and force.max() > 14.9 and when.max() > 1.19
    assert abs(np.mean(force)) < 0.5 and abs(np.mean(when) - 0.6) < 0.03


def test_a_window_of_zero_switches_the_load_on_at_the_reset() -> None:
    """load_window_s = 0: the load time is 0; only the load is drawn when the jitter is 0."""
    d = EpisodeVariation(load_force_n=10.0).draw(0, 0, 0.05)
    assert d.load_time_s == 0.0 and d.start_m == 0.05 and 0.0 < abs(d.load_force_n) <= 10.0
    assert EpisodeVariation(load_window_s=1.0).active and not EpisodeVariation().active


@pytest.mark.parametrize(('kwargs', 'match'), [
    ({'load_force_n': -1.0}, r'load_force_n = -1.0 \[N\] must be a finite number >= 0'),
    ({'load_window_s': float('nan')}, r'load_window_s = nan \[s\]'),
    ({'start_jitter_m': True}, r'start_jitter_m = True \[m\]'),
])
def test_bad_settings_are_refused_naming_the_value(kwargs: dict, match: str) -> None:
    with pytest.raises(PlantError, match=match):
        EpisodeVariation(**kwargs)


@pytest.mark.parametrize(('seed', 'index', 'match'), [
    (-1, 0, r'seed = -1 must be an integer >= 0'), (0, 1.5, r'index = 1.5 must be')])
def test_bad_seed_or_index_is_refused(seed: object, index: object, match: str) -> None:
    with pytest.raises(PlantError, match=match):
        EpisodeVariation(1.0).draw(seed, index, 0.0)  # type: ignore[arg-type]


@pytest.mark.parametrize(('changes', 'match'), [
    ({'episode_load_force_n': -1.0}, r'episode_load_force_n = -1.0 is outside'),
    ({'episode_start_jitter_m': 0.1}, r'episode_start_jitter_m = 0.1 is outside'),
    ({'initial_position': 0.24, 'episode_start_jitter_m': 0.02},
     r'episode_start_jitter_m = 0.02 m around initial_position = 0.24 m reaches beyond'),
])
def test_config_refuses_bad_episode_values(changes: dict, match: str) -> None:
    with pytest.raises(PlantError, match=match):
        _cfg(**changes)


def test_config_defaults_are_off_and_the_preset_is_on() -> None:
    """The defaults leave the mode off; the shipped noisy_episodes preset turns it on."""
    assert not _cfg().episodes.active
    cfg = load_preset('noisy_episodes')
    assert cfg.episodes == EpisodeVariation(15.0, 1.2, 5e-3)
    assert cfg.sensor.q_position == 1e-6 and cfg.sensor.noise_pressure == 300.0


def _run(axis: SimAxis, n: int, u: float = 1.0) -> list:
    out = []
    for _ in range(n):
        axis.watchdog.offer(u, axis.t_ns)
        axis.step(axis.t_ns)
        out.append(axis.sample())
    return out


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_off_the_axis_is_what_it_was(mode: str) -> None:
    """Mode off (the defaults), with a disturbance step and sensor noise: every reset goes to
    initial_position exactly and the states equal a PlantStepper fed the same commands and
    forces, measured with the sensor noise of default_rng(noise_seed), bit for bit."""
    cfg = _cfg(clock_mode=mode, initial_position=0.03, disturbance_time_s=0.01,
               disturbance_force_n=20.0, noise_seed=4, **{'noise.noise_position': 1e-5})
    axis = SimAxis(cfg)
    ref = PlantStepper(cfg.params)
    ref.reset(initial_state(cfg.params, 0.03))
    rng = np.random.default_rng(4)
    t_ns = 0
    for _ in range(3):
        for s in _run(axis, 30):
            fd = 20.0 if t_ns >= 10 * MS else 0.0
            ref.step(1.0, fd)
            t_ns += MS
            assert np.array_equal(s.state, cfg.sensor.apply(ref.state, rng))
            assert s.disturbance_force == (20.0 if t_ns >= 10 * MS else 0.0)
        axis.reset(axis.t_ns)
        assert axis.episode is None
        ref.reset(initial_state(cfg.params, 0.03))
        if mode == 'lockstep':
            t_ns += MS
            assert np.array_equal(axis.sample().state, cfg.sensor.apply(ref.state, rng))
    assert axis.resets == 3


def test_on_each_reset_draws_its_start_and_load_from_the_seed() -> None:
    """Mode on: reset r goes to draw(noise_seed, r).start_m and switches that draw's load on at
    its time after the reset state, added to the disturbance step; the stepper gets that sum."""
    cfg = _cfg(clock_mode='lockstep', initial_position=0.02, noise_seed=11,
               disturbance_force_n=5.0, **{**RIG, 'episode_load_window_s': 0.05})
    axis, twin = SimAxis(cfg), SimAxis(cfg)
    _run(axis, 10)
    _run(twin, 10)
    for r in range(3):
        first_ns = axis.reset(axis.t_ns)
        twin.reset(twin.t_ns)
        draw = cfg.episodes.draw(11, r, 0.02)
        assert axis.episode == twin.episode == draw and axis.resets == r + 1
        s0 = axis.sample()
        assert s0.reset and s0.state[X] == draw.start_m and first_ns == axis.t_ns
        ref = PlantStepper(cfg.params)
        ref.reset(initial_state(cfg.params, draw.start_m))
        twin.sample()
        for s, t in zip(_run(axis, 60), _run(twin, 60), strict=True):
            assert np.array_equal(s.state, t.state)
        # the same steps again on a plain stepper, with the force switched on at the draw
        t0 = first_ns
        for k in range(60):
            on = (t0 + k * MS) * 1e-9 >= t0 * 1e-9 + draw.load_time_s - 1e-12
            ref.step(1.0, 5.0 + (draw.load_force_n if on else 0.0))
        assert np.array_equal(axis.stepper.state, ref.state)
        forces = {s.disturbance_force for s in _run(axis, 1)}
        assert forces == {5.0 + draw.load_force_n}


def test_on_the_sensor_noise_sequence_is_unchanged() -> None:
    """The draws have a stream of their own: the sensor noise (measured - true) is the same
    sequence with the mode on and off."""
    noise = {'noise.noise_position': 1e-5}

    def errors(**changes: object) -> list[float]:
        axis = SimAxis(_cfg(clock_mode='lockstep', noise_seed=3, **noise, **changes))
        out = []
        for _ in range(3):
            for _ in range(20):
                s = _run(axis, 1)[0]
                out.append(s.state[X] - axis.stepper.state[X])
            axis.reset(axis.t_ns)
        return out

    off, on = errors(), errors(**RIG)
    assert np.allclose(off, on, rtol=0.0, atol=1e-15) and np.std(off) > 5e-6


def test_reset_message_states_the_draw() -> None:
    """The reset answer names the reset position and the drawn load; off, what it was."""
    cfg = _cfg(**RIG, initial_position=0.01)
    draw = ResetDraw(2, 0.0123456, -7.25, 0.5)
    msg = reports.reset_message(cfg, 42, draw)
    assert msg.startswith('reset to x = 0.0123456 m at rest')
    assert 'episode 2: start 0.012346 m (jitter +0.002346 m), load -7.250 N from 0.5000 s' in msg
    assert msg.endswith('first state t_ns=42')
    assert reports.reset_message(cfg, 42) == reports.reset_message(_cfg(initial_position=0.01), 42)
    assert 'noisy episodes' in reports.startup_line(cfg)
    assert 'noisy episodes' not in reports.startup_line(_cfg())
