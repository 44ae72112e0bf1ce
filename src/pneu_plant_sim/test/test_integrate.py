"""Tests of pneu_plant_sim.integrate (fast vs numpy paths, step accuracy, physics in time)."""

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm
from scipy.optimize import curve_fit

from pneu_plant_sim.disturbance import Disturbance
from pneu_plant_sim.errors import PlantError
from pneu_plant_sim.flow import null_pressure
from pneu_plant_sim.integrate import (
    PlantStepper,
    choose_substeps,
    simulate,
    step_batch,
    step_batch_numpy,
)
from pneu_plant_sim.linear import jacobian, operating_point, spring_mode
from pneu_plant_sim.model import P1, P2, XV, V, X, initial_state
from pneu_plant_sim.params import PlantParams, corners, sample, stack
from pneu_plant_sim.sensor import SensorModel

NOM = PlantParams.nominal()
SCALE = np.array([1e-3, 1e-2, 1e2, 1e2, 1e-9])   # [m, m/s, Pa, Pa, m] comparison scale


def _random_states(rng, n):
    return np.column_stack([rng.uniform(-0.26, 0.26, n), rng.uniform(-3, 3, n),
                            rng.uniform(1.0e5, 5.0e5, n), rng.uniform(1.0e5, 5.0e5, n),
                            rng.uniform(-2.6e-3, 2.6e-3, n)])


def _closed_loop(batch, n_sub, periods=1500, kp=200.0):
    """P position control 0 -> 0.1 m -> -0.1 m through step_batch (the tuner's path)."""
    x = initial_state(batch)
    out = [x.copy()]
    fd = np.zeros(len(batch))
    for k in range(periods):
        r = 0.1 if k < periods // 2 else -0.1
        u = np.clip(kp * (r - x[:, X]), -10.0, 10.0)
        x = step_batch(x, u, fd, batch, 1e-3, n_sub)
        out.append(x.copy())
    return np.array(out)


def test_choose_substeps_nominal_and_corners():
    """The chosen step is 14 substeps per 1 ms at nominal and at most 14 at the corners."""
    assert choose_substeps(NOM, 1e-3) == 14
    assert max(choose_substeps(p) for _, p in corners()) == 14
    assert choose_substeps(NOM, 1e-4) == 2
    with pytest.raises(PlantError, match=r'dt = -0\.001 \[s\]'):
        choose_substeps(NOM, -1e-3)


def test_step_batch_fast_equals_numpy_path():
    """One period of the numba batch kernel equals the numpy reference to rounding."""
    rng = np.random.default_rng(4)
    batch = stack(sample(40, rng))
    x = _random_states(rng, 40)
    u = rng.uniform(-12, 12, 40)
    fd = rng.uniform(-300, 300, 40)
    fast = step_batch(x.copy(), u, fd, batch, 1e-3, 14)
    ref = step_batch_numpy(x, u, fd, batch, 1e-3, 14)
    np.testing.assert_allclose(fast / SCALE, ref / SCALE, rtol=1e-12, atol=1e-9)


def test_step_batch_in_place_output():
    """out=x updates the state buffer in place."""
    batch = stack(sample(3, 0))
    x = initial_state(batch)
    res = step_batch(x, np.ones(3), np.zeros(3), batch, 1e-3, 14, out=x)
    assert res is x and np.all(x[:, XV] > 0.0)


def test_simulate_fast_equals_numpy_path():
    """The whole-run numba path, the stepper and the numpy path agree over 0.3 s."""
    rng = np.random.default_rng(5)
    ps = sample(4, rng)
    u = np.repeat(rng.uniform(-10, 10, 30), 10)
    dist = Disturbance(0.1, 40.0)
    t, fast = simulate(ps, u, disturbance=dist, fast=True)
    _, ref = simulate(ps, u, disturbance=dist, fast=False)
    np.testing.assert_allclose(fast / SCALE, ref / SCALE, rtol=1e-10, atol=1e-7)
    st_ = PlantStepper(ps[2])
    traj = [st_.state] + [st_.step(ui, dist.force_at(st_.t)) for ui in u]
    np.testing.assert_allclose(np.array(traj) / SCALE, fast[2] / SCALE, rtol=1e-10, atol=1e-7)
    assert t.shape == (301,) and fast.shape == (4, 301, 5)


def test_chosen_step_against_10x_finer_reference():
    """14 substeps per period vs 140: closed loop at nominal and all corners within tolerance."""
    batch = stack([NOM] + [p for _, p in corners()])
    coarse = _closed_loop(batch, 14)
    fine = _closed_loop(batch, 140)
    err = np.abs(coarse - fine).max(axis=(0, 1))
    assert np.ptp(coarse[:, :, X]) > 0.3          # the loop really moves (fast, saturating)
    assert err[X] < 5e-5                           # [m]
    assert err[V] < 5e-3                           # [m/s]
    assert max(err[P1], err[P2]) < 1e3             # [Pa]


def test_valve_centred_keeps_any_equilibrium_without_leak():
    """Critical centre, no leak: at rest with u = 0 nothing changes (P0 or other pressures)."""
    x0 = np.array([[0.0, 0.0, NOM.P0, NOM.P0, 0.0], [0.1, 0.0, 2.5e5, 2.5e5, 0.0]])
    _, traj = simulate([NOM, NOM], np.zeros(1000), x0=x0)
    np.testing.assert_array_equal(traj[:, -1], x0)


def test_valve_centred_with_leak_settles_at_null_pressure():
    """With leaking edges and u = 0 both chambers settle at the null pressure from anywhere."""
    p = NOM.replace(x_leak=1e-4)
    x0 = np.array([0.0, 0.0, 1.5e5, 4.8e5, 0.0])
    _, traj = simulate(p, np.zeros(6000), x0=x0)
    p0 = null_pressure(p.Ps, p.Patm, p.Pcr, p.lin_width)
    assert traj[-1, P1] == pytest.approx(p0, rel=1e-4)
    assert traj[-1, P2] == pytest.approx(p0, rel=1e-4)
    assert abs(traj[-1, V]) < 1e-6


def test_end_stops_hold_against_full_voltage():
    """Full voltage drives the piston onto a stop where it stays at rest; reversing frees it."""
    st_ = PlantStepper(NOM)
    for _ in range(600):
        s = st_.step(10.0)
    assert s[X] == NOM.x_stop and s[V] == 0.0
    assert s[P1] == pytest.approx(NOM.Ps, rel=1e-3) and s[P2] == pytest.approx(NOM.Patm, rel=1e-3)
    for _ in range(600):
        s = st_.step(-10.0)
    assert s[X] == -NOM.x_stop and s[V] == 0.0
    s = st_.step(10.0)
    assert s[X] == -NOM.x_stop     # valve and pressures need time before it pulls away


def _pulse_batch(amplitude=0.1):
    ps = [NOM] + [p for _, p in corners()]
    u = np.zeros(400)
    u[:10] = amplitude
    return ps, u


def _linear_velocity(p, u):
    """Velocity response of the Jacobian model, ZOH-discretized at 1 ms."""
    A, B = jacobian(p, operating_point(p))
    big = np.zeros((6, 6))
    big[:5, :5] = A * 1e-3
    big[:5, 5] = B[:, 0] * 1e-3
    ed = expm(big)
    ad, bd = ed[:5, :5], ed[:5, 5]
    dx = np.zeros(5)
    lin = [dx]
    for uk in u:
        dx = ad @ dx + bd * uk
        lin.append(dx)
    return np.array(lin)[:, V]


def _damped(t, a, sigma, wd, phi):
    return a * np.exp(-sigma * t) * np.cos(wd * t + phi)


def test_pulse_response_matches_linear_model_across_corners():
    """A 0.1 V, 10 ms pulse: nonlinear velocity follows the Jacobian model; spring mode fits."""
    ps, u = _pulse_batch(0.1)
    t, traj = simulate(ps, u)
    for i, p in enumerate(ps):
        v_lin = _linear_velocity(p, u)
        v_nl = traj[i, :, V]
        assert np.max(np.abs(v_nl - v_lin)) < 0.01 * np.max(np.abs(v_lin))
        f_lin, z_lin = spring_mode(p, operating_point(p))
        sel = t >= 0.04
        wd0 = 2 * math.pi * f_lin * math.sqrt(1 - z_lin ** 2)
        popt, _ = curve_fit(_damped, t[sel] - 0.04, v_nl[sel],
                            p0=[v_nl[sel][0], z_lin * 2 * math.pi * f_lin, wd0, 0.0],
                            maxfev=20000)
        _, sigma, wd, _ = popt
        wn = math.hypot(sigma, wd)
        f_nl, z_nl = wn / (2 * math.pi), sigma / wn
        assert f_nl == pytest.approx(f_lin, rel=0.02)
        assert z_nl == pytest.approx(z_lin, rel=0.05)
        assert 0.25 <= z_nl <= 0.6 and 6.0 <= f_nl <= 10.0


def test_pulse_deviation_from_linear_model_is_second_order():
    """Halving the pulse halves the relative deviation: it is nonlinearity, not model mismatch."""
    rel = []
    for amplitude in (0.1, 0.05):
        ps, u = _pulse_batch(amplitude)
        _, traj = simulate(NOM, u)
        v_lin = _linear_velocity(NOM, u)
        rel.append(np.max(np.abs(traj[:, V] - v_lin)) / np.max(np.abs(v_lin)))
    assert rel[0] / rel[1] == pytest.approx(2.0, rel=0.1)


def test_integrator_mode_position_keeps_offset_after_pulse():
    """After a pulse the piston rests at a new position (integrator), as the linear model says."""
    ps, u = _pulse_batch()
    _, traj = simulate(NOM, u)
    assert abs(traj[-1, V]) < 1e-3 * np.max(np.abs(traj[:, V]))
    assert traj[-1, X] > 1e-4


@settings(max_examples=40, deadline=None)
@given(volts=st.lists(st.floats(min_value=-1e12, max_value=1e12, allow_nan=False),
                      min_size=1, max_size=40),
       forces=st.lists(st.floats(min_value=-1e9, max_value=1e9, allow_nan=False),
                       min_size=1, max_size=5),
       seed=st.integers(0, 2 ** 31 - 1))
def test_property_random_inputs_stay_physical(volts, forces, seed):
    """Any finite voltage and force sequence keeps the state finite, in the stroke, in [Patm, Ps].

    Both fast kernels are checked; they are not compared here: at the relief and stop
    constraints a rounding-level difference can switch a constraint one substep earlier.
    """
    ps = sample(2, seed)
    batch = stack(ps)
    u = np.repeat(np.array(volts), 25)
    fd = np.resize(np.repeat(np.array(forces), 50), u.size)
    x = initial_state(batch)
    for k in range(u.size):
        x = step_batch(x, np.full(2, u[k]), np.full(2, fd[k]), batch, 1e-3, 14)
    st_ = PlantStepper(ps[0])
    for k in range(u.size):
        s = st_.step(u[k], fd[k])
    for state in (x[0], x[1], s):
        assert np.all(np.isfinite(state))
    for state, p in ((x[0], ps[0]), (x[1], ps[1]), (s, ps[0])):
        assert abs(state[X]) <= p.x_stop
        assert p.Patm <= state[P1] <= p.Ps and p.Patm <= state[P2] <= p.Ps
        assert abs(state[XV]) <= p.kv * p.u_max


def test_stepper_api_reset_and_time():
    """PlantStepper: step advances t by dt, reset restores the initial state and time."""
    st_ = PlantStepper(NOM, dt=2e-3)
    assert st_.substeps == 27 and st_.dt == 2e-3 and st_.params is NOM
    s0 = st_.state
    st_.step(1.0)
    st_.step(1.0)
    assert st_.t == pytest.approx(4e-3)
    np.testing.assert_array_equal(st_.reset(), s0)
    assert st_.t == 0.0
    st_.reset(np.array([0.3, 1.0, 7e5, 1e4, 0.0]))
    np.testing.assert_array_equal(st_.state, [NOM.x_stop, 0.0, NOM.Ps, NOM.Patm, 0.0])


def test_stepper_rejects_bad_arguments():
    """Non-finite inputs, bad x0, dt or substeps are refused."""
    st_ = PlantStepper(NOM)
    with pytest.raises(PlantError, match=r'u=nan'):
        st_.step(float('nan'))
    with pytest.raises(PlantError, match=r'fd=inf'):
        st_.step(0.0, float('inf'))
    with pytest.raises(PlantError, match=r'x0 must be 5 finite numbers, got \[1\.0\]'):
        st_.reset([1.0])
    with pytest.raises(PlantError, match=r'dt = 0\.0 \[s\]'):
        PlantStepper(NOM, dt=0.0)
    with pytest.raises(PlantError, match=r'substeps = 0 must be'):
        PlantStepper(NOM, substeps=0)
    with pytest.raises(PlantError, match=r"params must be PlantParams, got 'nominal'"):
        PlantStepper('nominal')


def test_stepper_is_fast_enough_for_the_node():
    """One 1 ms period costs well under 20 us (the node's real-time budget)."""
    st_ = PlantStepper(NOM)
    st_.step(1.0)
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for k in range(2000):
            st_.step(2.0 if k % 200 < 100 else -2.0)
        best = min(best, (time.perf_counter() - t0) / 2000)
    assert best < 20e-6


def test_simulate_rejects_bad_arguments():
    """Simulate checks u, t_end and x0."""
    with pytest.raises(PlantError, match=r'a scalar u = 1\.0 needs t_end'):
        simulate(NOM, 1.0)
    with pytest.raises(PlantError, match=r'u must have shape \(N,\) or \(2, N\)'):
        simulate([NOM, NOM], np.zeros((3, 5)))
    with pytest.raises(PlantError, match=r'u has 5 periods, t_end needs 10'):
        simulate(NOM, np.zeros(5), t_end=0.01)
    with pytest.raises(PlantError, match=r't_end = -1\.0'):
        simulate(NOM, 1.0, t_end=-1.0)
    with pytest.raises(PlantError, match=r'non-finite'):
        simulate(NOM, np.array([0.0, np.nan]))
    with pytest.raises(PlantError, match=r'x0 must have shape'):
        simulate(NOM, np.zeros(3), x0=np.zeros(4))
    t, traj = simulate(NOM, 1.0, t_end=0.01)
    assert traj.shape == (11, 5) and t[-1] == pytest.approx(0.01)


def test_disturbance_force_at_and_validation():
    """Disturbance is a step of force at step_time; non-finite values are refused."""
    d = Disturbance(7.0, 15.0)
    np.testing.assert_array_equal(d.force_at(np.array([0.0, 6.999, 7.0, 9.0])), [0, 0, 15, 15])
    with pytest.raises(PlantError, match=r'Disturbance\.force = inf'):
        Disturbance(0.0, math.inf)


def test_sensor_model_noise_quantization_and_validation():
    """Default sensor is exact; noise is seeded; quantization rounds; negative std refused."""
    s = np.array([0.01234, 0.5, 3.7e5, 3.6e5, 1e-4])
    np.testing.assert_array_equal(SensorModel().apply(s), s)
    noisy = SensorModel(noise_position=1e-5, noise_pressure=100.0)
    a, b = noisy.apply(s, 3), noisy.apply(s, 3)
    np.testing.assert_array_equal(a, b)
    assert a[X] != s[X] and a[V] == s[V]
    q = SensorModel(q_position=1e-3, q_pressure=1000.0).apply(s)
    np.testing.assert_allclose(q, [0.012, 0.5, 3.7e5, 3.6e5, 1e-4])
    with pytest.raises(PlantError, match=r'SensorModel\.noise_velocity = -1\.0'):
        SensorModel(noise_velocity=-1.0)
    with pytest.raises(PlantError, match=r'shape \(\.\.\., 5\), got \(3,\)'):
        SensorModel().apply(np.zeros(3))
