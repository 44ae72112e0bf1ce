"""Tests of the optional plant effects: friction with sticking, valve overlap, null leakage,
unequal flow gains (params, model, kernels, integrate, driver config, the realistic preset)."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.optimize import brentq

from pneu_plant_sim.driver.config import SimConfig, parameter_table
from pneu_plant_sim.errors import PlantError
from pneu_plant_sim.integrate import (
    PlantStepper,
    choose_substeps,
    simulate,
    step_batch,
    step_batch_numpy,
)
from pneu_plant_sim.kernel_constants import K_EFFECTS
from pneu_plant_sim.kernels import rhs_compiled
from pneu_plant_sim.model import (
    FD_MAX,
    P1,
    P2,
    V,
    X,
    chamber_flows,
    friction_mode,
    initial_state,
    mass_flow,
    rhs,
    sliding_friction,
)
from pneu_plant_sim.params import (
    FIELD_NAMES,
    FRICTION_FIELDS,
    PARAM_RANGES,
    VALVE_EFFECT_FIELDS,
    PlantParams,
    corners,
    sample,
    stack,
)

NOM = PlantParams.nominal()
FRICTION = NOM.replace(Fc=20.0, Fs=30.0, v_stribeck=0.02, v_stick=1e-4)
PRESET = Path(__file__).resolve().parents[1] / 'config' / 'realistic_32mm.yaml'
#: typical magnitude of each derivative [m/s, m/s^2, Pa/s, Pa/s, m/s] (as test_kernels)
SCALE = np.array([1.0, 1e2, 1e7, 1e7, 1.0])


def _run(params, u, fd, seconds=1.0, x0=None):
    """States after each 1 ms period on the numba stepper and on the numpy reference."""
    n = round(seconds / 1e-3)
    st = PlantStepper(params, x0=x0)
    fast = np.array([st.state] + [st.step(u, fd) for _ in range(n)])
    s = st.reset(x0)[None, :]
    ref = [s[0]]
    for _ in range(n):
        s = step_batch_numpy(s, u, fd, params, substeps=st.substeps)
        ref.append(s[0])
    return fast, np.array(ref)


# --- defaults and validation ---

def test_effects_default_off():
    """Every effect is off at the defaults: the nominal set is the paper's plant."""
    assert not NOM.friction and not NOM.valve_effects
    assert (NOM.Fc, NOM.Fs, NOM.x_overlap, NOM.q_leak, NOM.flow_gain_ratio) == (0, 0, 0, 0, 1)
    assert stack(NOM).derived_t[K_EFFECTS, 0] == 0.0
    assert stack(FRICTION).derived_t[K_EFFECTS, 0] == 1.0
    for name in FRICTION_FIELDS + VALVE_EFFECT_FIELDS:
        assert name in FIELD_NAMES and name in PARAM_RANGES
    assert choose_substeps(NOM) == 14


@pytest.mark.parametrize('changes, pattern', [
    ({'Fc': -1.0}, r'^Fc = -1\.0 \[N\] is outside'),
    ({'Fs': 1e5}, r'^Fs = 100000\.0 \[N\] is outside'),
    ({'Fc': 30.0, 'Fs': 20.0}, r'^Fs = 20\.0 must not be below Fc = 30\.0 \[N\]'),
    ({'v_stick': 0.05}, r'^v_stick = 0\.05 \[m/s\] is outside'),
    ({'v_stick': 1e-3, 'v_stribeck': 1e-3}, r'^v_stick = 0\.001 must be below v_stribeck'),
    ({'x_overlap': 2.5e-3}, r'^x_overlap = 0\.0025 must be below the spool stroke'),
    ({'q_leak': -1e-5}, r'^q_leak = -1e-05 \[kg/s\] is outside'),
    ({'flow_gain_ratio': 0.0}, r'^flow_gain_ratio = 0\.0 \[-\] is outside'),
])
def test_validate_refuses_bad_effect_values(changes, pattern):
    """Each effect parameter is range-checked and consistent, naming the value."""
    with pytest.raises(PlantError, match=pattern):
        dataclasses.replace(NOM, **changes).validate()


def test_ros_parameters_of_the_effects():
    """Each effect is a validated plant_sim parameter plant.<field>."""
    table = {name: (default, rng) for name, default, rng, _ in parameter_table()}
    for name in FRICTION_FIELDS + VALVE_EFFECT_FIELDS:
        default, rng = table[f'plant.{name}']
        assert isinstance(default, float) and rng == PARAM_RANGES[name]
        assert default == getattr(NOM, name)
    values = {name: default for name, (default, _) in table.items()}
    with pytest.raises(PlantError, match=r'Fs = 10\.0 must not be below Fc = 20\.0'):
        SimConfig.from_values({**values, 'plant.Fc': 20.0, 'plant.Fs': 10.0})
    cfg = SimConfig.from_values({**values, 'plant.Fc': 20.0, 'plant.Fs': 30.0})
    assert cfg.params.friction and cfg.params.Fs == 30.0


# --- friction ---

@pytest.mark.parametrize('fd', [25.0, -29.9, 0.0])
def test_stuck_piston_under_force_below_fs_does_not_move(fd):
    """At rest under |F_app| < Fs the position stays exactly constant over 1 s (both paths),
    the velocity exactly 0, the pressures unchanged (valve closed)."""
    x0 = initial_state(FRICTION, 0.05)
    for states in _run(FRICTION, 0.0, fd, 1.0, x0):
        assert np.all(states[:, X] == 0.05)
        assert np.all(states[:, V] == 0.0)
        assert np.all(states[:, P1] == FRICTION.P0) and np.all(states[:, P2] == FRICTION.P0)


def test_breakaway_exactly_above_fs():
    """A force just below Fs holds the piston, just above it breaks away in its direction."""
    held, _ = _run(FRICTION, 0.0, FRICTION.Fs * (1.0 - 1e-9), 0.2)
    assert np.all(held[:, X] == 0.0)
    for sign in (1.0, -1.0):
        moved, ref = _run(FRICTION, 0.0, sign * FRICTION.Fs * 1.01, 0.2)
        # fd opposes positive x: a positive force pushes the piston to negative x
        assert sign * moved[2, X] < 0.0 and sign * moved[2, V] < 0.0
        np.testing.assert_allclose(moved, ref, rtol=1e-9, atol=1e-12)


def test_sliding_piston_sticks_without_chatter():
    """A piston launched at 0.1 m/s against the closed-valve spring slides, comes to rest where
    the spring force is below Fs, and then stays: position constant, velocity exactly 0."""
    x0 = np.array([0.0, 0.1, NOM.P0, NOM.P0, 0.0])
    fast, ref = _run(FRICTION, 0.0, 0.0, 1.0, x0)
    np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-12)
    rest = np.flatnonzero(fast[:, V] == 0.0)
    assert rest.size and rest[0] < 100
    tail = fast[rest[0]:]
    assert np.all(tail[:, V] == 0.0) and np.all(tail[:, X] == tail[0, X])
    assert tail[0, X] > 0.0
    f_app = FRICTION.A * (tail[0, P1] - tail[0, P2])
    assert abs(f_app) <= FRICTION.Fs


def test_friction_dissipates_and_lies_between_fc_and_fs():
    """Friction never feeds power into the motion (F_f v >= 0) and |F_f| lies in [Fc, Fs]."""
    rng = np.random.default_rng(5)
    v = np.concatenate([rng.uniform(-2.0, 2.0, 2000), np.linspace(-0.1, 0.1, 201)])
    v = v[np.abs(v) > FRICTION.v_stick]
    f = sliding_friction(v, FRICTION)
    assert np.all(f * v > 0.0)
    assert np.all((np.abs(f) >= FRICTION.Fc) & (np.abs(f) <= FRICTION.Fs))
    # in the full right-hand side: the friction's share of M v' opposes v
    x = np.column_stack([np.zeros_like(v), v, np.full_like(v, 4e5), np.full_like(v, 3e5),
                         np.zeros_like(v)])
    diff = (rhs(0.0, x, 0.0, FRICTION, 10.0)[:, V] - rhs(0.0, x, 0.0, NOM, 10.0)[:, V]) * NOM.M
    assert np.all(diff * v < 0.0)


def test_friction_damps_a_free_oscillation_and_holds_it():
    """Released from a pressure imbalance with the valve closed, the axis with friction moves
    less fast than without, ends at rest where the pneumatic force is within +-Fs, and stays."""
    x0 = np.array([0.0, 0.0, NOM.P0 + 1.0e5, NOM.P0 - 1.0e5, 0.0])
    fr, ref = _run(FRICTION, 0.0, 0.0, 0.5, x0)
    vi, _ = _run(NOM, 0.0, 0.0, 0.5, x0)
    np.testing.assert_allclose(fr, ref, rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(fr[:, V])) < np.max(np.abs(vi[:, V]))
    assert abs(vi[-1, V]) > 1e-4  # the viscous axis still rings after 0.5 s
    assert fr[-1, V] == 0.0 and np.all(fr[-50:, X] == fr[-1, X])
    assert abs(FRICTION.A * (fr[-1, P1] - fr[-1, P2])) <= FRICTION.Fs


def test_steady_sliding_matches_the_stribeck_curve():
    """Under a constant force above Fs the piston settles at the velocity where the applied
    force equals Fc + (Fs - Fc) exp(-(v/vs)^2) + b v (a tiny area keeps the pneumatic force
    negligible; it is counted anyway)."""
    p = NOM.replace(A=1.0e-5, Fc=10.0, Fs=25.0, v_stribeck=0.25, v_stick=1e-4)
    fd = -35.0
    x0 = initial_state(p, -0.2)
    fast, ref = _run(p, 0.0, fd, 0.5, x0)
    np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-12)
    last = fast[-101:]
    v_meas = (last[-1, X] - last[0, X]) / 0.1
    f_app = float(np.mean(p.A * (last[:, P1] - last[:, P2]))) - fd
    curve = p.Fc + (p.Fs - p.Fc) * math.exp(-(v_meas / p.v_stribeck) ** 2) + p.b * v_meas
    assert curve == pytest.approx(f_app, abs=2e-3)
    v_star = brentq(lambda v: p.Fc + (p.Fs - p.Fc) * math.exp(-(v / p.v_stribeck) ** 2)
                    + p.b * v - f_app, 1e-6, 5.0)
    assert v_meas == pytest.approx(v_star, rel=5e-4)
    assert (p.Fs - p.Fc) * math.exp(-(v_star / p.v_stribeck) ** 2) > 3.0  # Stribeck matters


def test_friction_mode_rules():
    """Mode: sign(v) outside the band; inside it 0 while |F_app| <= Fs, else sign(F_app)."""
    p = FRICTION
    dp = 25.0 / p.A  # pressure difference of 25 N
    x = np.array([[0.0, 0.5, p.P0, p.P0, 0.0], [0.0, -0.5, p.P0, p.P0, 0.0],
                  [0.0, 5e-5, p.P0 + dp, p.P0, 0.0], [0.0, 0.0, p.P0, p.P0, 0.0],
                  [0.0, 0.0, p.P0 + 2 * dp, p.P0, 0.0], [0.0, 0.0, p.P0, p.P0 + 2 * dp, 0.0]])
    np.testing.assert_array_equal(friction_mode(x, 0.0, p), [1, -1, 0, 0, 1, -1])
    np.testing.assert_array_equal(friction_mode(x, 0.0, NOM), np.zeros(6))
    # stuck: no motion and no acceleration, the chambers see no volume change
    d = rhs(0.0, x[2], 0.0, p)
    assert d[X] == 0.0 and d[V] == 0.0 and d[P1] == 0.0 and d[P2] == 0.0


# --- valve ---

def test_overlap_passes_no_flow_inside_the_dead_band():
    """|xv| <= x_overlap: no flow at any pressures; beyond it the flow of the shifted opening."""
    p = NOM.replace(x_overlap=1.0e-4)
    rng = np.random.default_rng(2)
    p1, p2 = rng.uniform(p.Patm, p.Ps, (2, 500))
    xv = rng.uniform(-1.0, 1.0, 500) * p.x_overlap
    m1, m2 = chamber_flows(p1, p2, xv, p)
    assert np.all(m1 == 0.0) and np.all(m2 == 0.0)
    xv = rng.uniform(1.0, 10.0, 500) * p.x_overlap * rng.choice([-1.0, 1.0], 500)
    got = chamber_flows(p1, p2, xv, p)
    want = chamber_flows(p1, p2, xv - np.sign(xv) * p.x_overlap, NOM)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0.0)


def test_pressures_constant_with_command_inside_the_dead_band():
    """A constant command inside the dead band (0.9 x_overlap / kv) leaves the axis exactly
    at rest for 1 s, chamber pressures constant; without overlap it moves."""
    p = NOM.replace(x_overlap=1.0e-4)
    u = 0.9 * p.x_overlap / p.kv
    x0 = np.array([0.02, 0.0, 3.5e5, 3.5e5, 0.0])
    for states in _run(p, u, 0.0, 1.0, x0):
        assert np.all(states[:, P1] == 3.5e5) and np.all(states[:, P2] == 3.5e5)
        assert np.all(states[:, X] == 0.02)
    moving, _ = _run(NOM, u, 0.0, 0.1, x0)
    assert abs(moving[-1, P1] - 3.5e5) > 1e3 and moving[-1, X] > 0.02


def test_null_leakage_sign_and_magnitude():
    """The laminar leak G (Pu - Pd), G = q_leak / (Ps - Patm): a chamber at Patm fills with
    q_leak, at Ps it empties with q_leak, at the middle pressure none; with both ports blocked
    the valve passes q_leak from supply to exhaust; dP/dt = gamma R T m' / V at rest."""
    p = NOM.replace(q_leak=2.0e-4)
    mid = 0.5 * (p.Ps + p.Patm)
    m1, m2 = chamber_flows(np.array([p.Patm, p.Ps, mid]), np.array([p.Ps, p.Patm, mid]), 0.0, p)
    np.testing.assert_allclose(m1, [p.q_leak, -p.q_leak, 0.0], rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(m2, [-p.q_leak, p.q_leak, 0.0], rtol=1e-12, atol=1e-18)
    g = p.q_leak / (p.Ps - p.Patm)
    assert 2.0 * g * (p.Ps - mid) == pytest.approx(p.q_leak, rel=1e-12)  # ports blocked
    s = np.array([0.0, 0.0, 2.0e5, 4.5e5, 0.0])
    d = rhs(0.0, s, 0.0, p)
    grt = p.gamma * p.R * p.T
    assert d[P1] == pytest.approx(grt * g * ((p.Ps - 2e5) - (2e5 - p.Patm)) / p.V10, rel=1e-12)
    assert d[P1] > 0.0 > d[P2]
    # the leak adds to the orifice flow of an open spool
    xv = 1e-3
    want = chamber_flows(3e5, 3e5, xv, NOM)[0] + g * ((p.Ps - 3e5) - (3e5 - p.Patm))
    assert chamber_flows(3e5, 3e5, xv, p)[0] == pytest.approx(want, rel=1e-12)


def test_unequal_flow_gains_ratio():
    """Mirrored spool positions give flows in the ratio flow_gain_ratio (retract / extend)."""
    for ratio in (0.7, 1.3):
        p = NOM.replace(flow_gain_ratio=ratio)
        for xv in (1e-4, 1e-3, 2.4e-3 / max(ratio, 1.0)):
            ext1, ext2 = chamber_flows(p.P0, p.P0, xv, p)
            ret1, ret2 = chamber_flows(p.P0, p.P0, -xv, p)
            assert ret2 / ext1 == pytest.approx(ratio, rel=1e-12)  # supply edges
            assert ret1 / ext2 == pytest.approx(ratio, rel=1e-12)  # exhaust edges
            assert ext1 == pytest.approx(float(mass_flow(p.Ps, p.P0, xv, NOM)), rel=1e-12)
    assert choose_substeps(NOM.replace(flow_gain_ratio=2.0)) > choose_substeps(NOM)


# --- compiled kernels against the reference ---

def _effect_sets(rng, n, all_on):
    out = []
    for p in sample(n, rng):
        fc = float(rng.uniform(0.0, 60.0))
        on = all_on or rng.random() < 0.7
        out.append(p.replace(
            Fc=fc if on else 0.0, Fs=fc + float(rng.uniform(0.0, 40.0)) if on else 0.0,
            v_stribeck=float(rng.uniform(1e-3, 0.1)), v_stick=float(rng.uniform(1e-5, 5e-4)),
            x_overlap=float(rng.uniform(0.0, 2e-4)) if all_on or rng.random() < 0.5 else 0.0,
            q_leak=float(rng.uniform(0.0, 5e-4)) if all_on or rng.random() < 0.5 else 0.0,
            flow_gain_ratio=float(rng.uniform(0.5, 2.0)) if all_on or rng.random() < 0.5
            else 1.0,
            x_leak=float(rng.uniform(0.0, 2e-5)) if rng.random() < 0.3 else 0.0))
    return out


@pytest.mark.parametrize('all_on', [True, False])
def test_compiled_rhs_equals_reference_with_effects(all_on):
    """Kernels' compiled RHS equals model.rhs to 1e-12 relative with the effects on, on
    random states: sliding, inside the stick band, exactly at rest, on the stops, with the
    applied force near +-Fs; in their own mode and in a mode held from elsewhere."""
    rng = np.random.default_rng(11 if all_on else 12)
    plist = _effect_sets(rng, 1500, all_on)
    batch = stack(plist)
    n = len(batch)
    x = np.column_stack([rng.uniform(-1.05, 1.05, n) * batch.x_stop, rng.uniform(-1, 1, n),
                         rng.uniform(0.9, 1.05, n) * batch.Ps, rng.uniform(1.0e5, 5.2e5, n),
                         rng.uniform(-1.1, 1.1, n) * batch.kv * batch.u_max])
    kind = rng.integers(0, 4, n)
    x[kind == 1, V] = rng.uniform(-1.0, 1.0, (kind == 1).sum()) * batch.v_stick[kind == 1]
    x[kind == 2, V] = 0.0
    x[kind == 3, X] = batch.x_stop[kind == 3] * rng.choice([-1.0, 1.0], (kind == 3).sum())
    x[kind == 3, V] = 0.0
    fd = rng.uniform(-2e3, 2e3, n)
    near = rng.random(n) < 0.4  # applied force within +-2 Fs, or exactly +-Fs
    f_app = batch.Fs * rng.uniform(-2.0, 2.0, n)
    f_app[::40] = batch.Fs[::40]
    fd[near] = (batch.A * (x[:, P1] - x[:, P2]) - f_app)[near]
    fd[::97] = 3.0 * FD_MAX
    u = rng.uniform(-15.0, 15.0, n)
    ref = rhs(0.0, x, u, batch, fd)
    fast = rhs_compiled(x, u, fd, batch.derived_t)
    bad = np.abs(fast - ref) > 1e-12 * np.maximum(np.abs(ref), SCALE)
    assert not bad.any(), (np.argwhere(bad)[:5], fast[bad][:5], ref[bad][:5])
    modes = friction_mode(x, fd, batch)
    assert set(np.unique(modes)) <= {-1.0, 0.0, 1.0} and (modes == 0.0).any()
    assert ((modes != 0.0) & (np.abs(x[:, V]) <= batch.v_stick)).any()  # breakaway states


def test_compiled_paths_equal_reference_with_effects():
    """A closed loop with every effect on: numba batch, numba stepper and the numpy reference
    agree per period (the stick decisions included)."""
    rng = np.random.default_rng(3)
    plist = _effect_sets(rng, 12, True) + [p for _, p in corners()][:4]
    batch = stack(plist)
    n_sub = choose_substeps(batch)
    x_ref = np.ascontiguousarray(initial_state(batch))
    steppers = [PlantStepper(p, substeps=n_sub) for p in plist]
    target = batch.x_init + 0.05
    fd = np.where(np.arange(len(batch)) % 2 == 0, 20.0, -15.0)
    stuck_seen = np.zeros(len(batch), dtype=bool)
    for k in range(600):
        u = np.clip(40.0 * (target - x_ref[:, X]), -10.0, 10.0)
        u = np.where(k > 300, 0.05 * u, u)  # slow creep near the target: stick-slip
        x_fast = step_batch(np.ascontiguousarray(x_ref), u, fd, batch, substeps=n_sub)
        for st, s in zip(steppers, x_ref):
            st.reset(s)
        one = np.array([st.step(float(ub), float(fb)) for st, ub, fb in zip(steppers, u, fd)])
        x_ref = step_batch_numpy(x_ref, u, fd, batch, substeps=n_sub)
        np.testing.assert_allclose(x_fast, x_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(one, x_fast, rtol=1e-12, atol=1e-12)
        stuck_seen |= x_ref[:, V] == 0.0
    assert stuck_seen[:12].any()  # some trajectories stick on the way


def test_simulate_with_effects_equals_reference():
    """simulate(fast=True) equals the numpy path with effects on (open loop, square wave)."""
    plist = _effect_sets(np.random.default_rng(8), 6, True)
    u = np.where((np.arange(400) // 50) % 2 == 0, 2.0, -2.0)
    _, fast = simulate(plist, u)
    _, ref = simulate(plist, u, fast=False)
    np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-10)


# --- the realistic preset ---

def _flatten(tree, prefix=''):
    for key, value in tree.items():
        if isinstance(value, dict):
            yield from _flatten(value, f'{prefix}{key}.')
        else:
            yield f'{prefix}{key}', value


@pytest.mark.parametrize('preset', ['realistic_32mm.yaml', 'realistic_32mm_delays.yaml'])
def test_realistic_preset_loads_and_validates(preset):
    """config/realistic_32mm*.yaml are plant_sim params files whose every name is a parameter
    of the node with the declared type; each validates into a plant with every effect on (the
    supply reservoir too); the _delays one is the other with the command and measurement
    delays added, and nothing else changed."""
    doc = yaml.safe_load((PRESET.parent / preset).read_text())
    assert list(doc) == ['plant_sim'] and list(doc['plant_sim']) == ['ros__parameters']
    given = dict(_flatten(doc['plant_sim']['ros__parameters']))
    table = {name: default for name, default, _, _ in parameter_table()}
    assert set(given) <= set(table), set(given) - set(table)
    for name, value in given.items():
        assert type(value) is type(table[name]), (name, value)  # ROS refuses a type change
    cfg = SimConfig.from_values({**table, **given})
    p = cfg.params
    assert p.friction and p.x_overlap > 0.0 and p.q_leak > 0.0 and p.flow_gain_ratio != 1.0
    assert (p.A, p.M, p.V10) == (NOM.A, NOM.M, NOM.V10)  # Table 1 otherwise
    assert cfg.sensor.noisy
    assert p.supply and 1e-3 < p.supply_time_constant < 5e-2
    if preset.endswith('_delays.yaml'):
        assert 1 <= cfg.command_delay_steps <= 5 and 1 <= cfg.measurement_delay_steps <= 5
        plain = dict(_flatten(yaml.safe_load(PRESET.read_text())['plant_sim']['ros__parameters']))
        assert {k: v for k, v in given.items() if 'delay' not in k} == plain
    else:
        assert cfg.command_delay_steps == cfg.measurement_delay_steps == 0
    # the piston is held by the seals against less than Fs and the valve is shut in its band
    st = PlantStepper(p)
    states = np.array([st.step(0.5 * p.x_overlap / p.kv, 0.5 * p.Fs) for _ in range(200)])
    assert np.all(states[:, X] == 0.0)
    setup = (PRESET.parents[1] / 'setup.py').read_text()
    assert "glob('config/*.yaml')" in setup
