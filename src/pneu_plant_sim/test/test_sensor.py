"""Tests of pneu_plant_sim.sensor: noise and quantization per measured quantity, each chamber
pressure with its own level and step over the shared one."""

import numpy as np
import pytest

from pneu_plant_sim.driver.config import SENSOR_FIELDS, SimConfig, parameter_table
from pneu_plant_sim.errors import PlantError
from pneu_plant_sim.model import N_STATE, P1, P2, PR, XV, V, X
from pneu_plant_sim.sensor import SensorModel

STATE = np.array([0.01234, 0.5, 3.7e5, 3.6e5, 1e-4])


def test_chamber_values_override_the_shared_pressure_values():
    """noise_p1/p2 and q_p1/q_p2 override noise_pressure/q_pressure where positive; 0 keeps
    the shared value (old parameter files keep their meaning)."""
    shared = SensorModel(noise_pressure=300.0, q_pressure=244.0)
    np.testing.assert_array_equal(shared.std, [0.0, 0.0, 300.0, 300.0, 0.0])
    np.testing.assert_array_equal(shared.steps, [0.0, 0.0, 244.0, 244.0, 0.0])
    own = SensorModel(noise_pressure=300.0, noise_p2=5000.0, q_pressure=244.0, q_p1=10.0)
    np.testing.assert_array_equal(own.std, [0.0, 0.0, 300.0, 5000.0, 0.0])
    np.testing.assert_array_equal(own.steps, [0.0, 0.0, 10.0, 244.0, 0.0])
    only_p2 = SensorModel(noise_p2=100.0)
    np.testing.assert_array_equal(only_p2.std, [0.0, 0.0, 0.0, 100.0, 0.0])
    assert only_p2.noisy and SensorModel(q_p1=1.0).noisy and not SensorModel().noisy
    # the shared value and two equal chamber values are the same model, draw for draw
    a = SensorModel(noise_pressure=250.0, q_pressure=100.0).apply(np.tile(STATE, (50, 1)), 4)
    b = SensorModel(noise_p1=250.0, noise_p2=250.0, q_p1=100.0, q_p2=100.0).apply(
        np.tile(STATE, (50, 1)), 4)
    np.testing.assert_array_equal(a, b)


def test_noise_statistics_per_channel():
    """Seeded, 40000 samples of one state: each channel's mean is the true value and its std
    the set one within 2 % (the sample std's own spread is 0.35 %), the chamber channels are
    uncorrelated, unset channels are exact."""
    sm = SensorModel(noise_position=2e-6, noise_pressure=300.0, noise_p2=1700.0)
    n = 40000
    meas = sm.apply(np.tile(STATE, (n, 1)), np.random.default_rng(7))
    err = meas - STATE
    want = np.array([2e-6, 0.0, 300.0, 1700.0, 0.0])
    for i in (X, P1, P2):
        assert np.std(err[:, i]) == pytest.approx(want[i], rel=0.02)
        assert abs(np.mean(err[:, i])) < 5.0 * want[i] / np.sqrt(n)
    assert np.all(err[:, V] == 0.0) and np.all(err[:, XV] == 0.0)
    assert abs(np.corrcoef(err[:, P1], err[:, P2])[0, 1]) < 0.02
    # the same seed gives the same draws; another seed others
    again = sm.apply(np.tile(STATE, (n, 1)), np.random.default_rng(7))
    np.testing.assert_array_equal(meas, again)
    assert not np.array_equal(meas, sm.apply(np.tile(STATE, (n, 1)), 8))


def test_quantization_is_exact_per_channel():
    """Each channel is rounded to the nearest multiple of its own step: an exact multiple,
    within half a step of the value."""
    rng = np.random.default_rng(3)
    x = np.column_stack([rng.uniform(-0.25, 0.25, 2000), rng.uniform(-1, 1, 2000),
                         rng.uniform(1e5, 5e5, 2000), rng.uniform(1e5, 5e5, 2000),
                         rng.uniform(-2e-3, 2e-3, 2000)])
    sm = SensorModel(q_position=1e-6, q_pressure=244.0, q_p2=61.0)
    out = sm.apply(x)
    for i, q in ((X, 1e-6), (P1, 244.0), (P2, 61.0)):
        np.testing.assert_array_equal(out[:, i], np.round(x[:, i] / q) * q)
        assert np.all(np.abs(out[:, i] - x[:, i]) <= 0.5 * q * (1 + 1e-12))
        assert np.allclose(out[:, i] / q, np.round(out[:, i] / q), rtol=0, atol=1e-6)
    np.testing.assert_array_equal(out[:, [V, XV]], x[:, [V, XV]])
    assert len(np.unique(out[:, P2])) > len(np.unique(out[:, P1]))  # the finer step


def test_a_reservoir_column_passes_through_and_draws_stay_the_same():
    """A sixth column (the supply reservoir pressure) is returned exactly, and the first five
    get the same draws as a 5-column state with the same seed."""
    sm = SensorModel(noise_position=1e-5, noise_pressure=300.0, q_pressure=244.0)
    x6 = np.tile(np.append(STATE, 4.9e5), (10, 1))
    out6 = sm.apply(x6, 11)
    out5 = sm.apply(x6[:, :N_STATE], 11)
    np.testing.assert_array_equal(out6[:, :N_STATE], out5)
    assert np.all(out6[:, PR] == 4.9e5)
    with pytest.raises(PlantError, match=r'shape \(\.\.\., 5\), got \(7,\)'):
        sm.apply(np.zeros(7))


def test_normals_drawn_ahead_give_the_same_measurement():
    """normals= uses the given standard normals: those a generator would draw give its
    result, bit for bit; a shape other than the states' is refused, naming both."""
    sm = SensorModel(noise_position=1e-5, noise_pressure=300.0, q_pressure=244.0)
    x = np.tile(STATE, (8, 1))
    drawn = sm.apply(x, np.random.default_rng(9))
    ahead = np.random.default_rng(9).standard_normal((3, 8, N_STATE))
    np.testing.assert_array_equal(sm.apply(x, normals=ahead[0]), drawn)
    assert not np.array_equal(sm.apply(x, normals=ahead[1]), drawn)
    np.testing.assert_array_equal(SensorModel(q_position=1e-3).apply(x, normals=ahead[0]),
                                  SensorModel(q_position=1e-3).apply(x))
    with pytest.raises(PlantError, match=r'normals must have the shape \(8, 5\).*\(8, 4\)'):
        sm.apply(x, normals=np.zeros((8, 4)))


def test_chamber_sensor_parameters_of_plant_sim():
    """noise.noise_p1, noise_p2, q_p1, q_p2 are plant_sim parameters, validated like the
    others; the old names keep their meaning."""
    for name in ('noise_p1', 'noise_p2', 'q_p1', 'q_p2'):
        assert name in SENSOR_FIELDS
    values = {name: default for name, default, _, _ in parameter_table()}
    cfg = SimConfig.from_values({**values, 'noise.noise_pressure': 300.0,
                                 'noise.noise_p1': 50.0, 'noise.q_p2': 61.0})
    np.testing.assert_array_equal(cfg.sensor.std[[P1, P2]], [50.0, 300.0])
    np.testing.assert_array_equal(cfg.sensor.steps[[P1, P2]], [0.0, 61.0])
    with pytest.raises(PlantError, match=r'SensorModel\.q_p2 = -1\.0 must be finite and >= 0'):
        SimConfig.from_values({**values, 'noise.q_p2': -1.0})
