"""Tests of the optional supply reservoir: a supply pressure that sags with the flow drawn
(params, model, kernels against the reference, integrators, limiting cases)."""

import dataclasses
import math

import numpy as np
import pytest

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
    N_STATE,
    N_STATE_SUPPLY,
    P1,
    P2,
    PR,
    XV,
    V,
    X,
    as_state,
    chamber_flows,
    chamber_volumes,
    flow_stiffness_bound,
    initial_state,
    mass_flow,
    project,
    rhs,
    state_size,
    supply_flow,
)
from pneu_plant_sim.params import PARAM_RANGES, SUPPLY_FIELDS, PlantParams, sample, stack

NOM = PlantParams.nominal()
#: a 2 l reservoir behind a line that loses 0.1 bar at 20 g/s
SUPPLY = NOM.replace(supply_volume=2.0e-3, supply_conductance=2.0e-6)
#: typical magnitude of each derivative [m/s, m/s^2, Pa/s, Pa/s, m/s, Pa/s] (as test_kernels)
SCALE = np.array([1.0, 1e2, 1e7, 1e7, 1.0, 1e7])


# --- defaults, validation, parameters ---

def test_supply_default_off_and_the_state_has_five_columns():
    """Ideal supply by default: no sixth state, the kernels' paper path, 14 substeps; a volume
    switches the reservoir on (6 columns, the effects path)."""
    assert NOM.supply_volume == 0.0 and not NOM.supply and NOM.supply_time_constant == 0.0
    assert state_size(NOM) == N_STATE and initial_state(NOM).shape == (N_STATE,)
    assert stack(NOM).derived_t[K_EFFECTS, 0] == 0.0 and not stack(NOM).supply
    assert SUPPLY.supply and state_size(SUPPLY) == N_STATE_SUPPLY
    assert stack(SUPPLY).derived_t[K_EFFECTS, 0] == 1.0 and stack([NOM, SUPPLY]).supply
    s0 = initial_state(stack([NOM, SUPPLY]))
    assert s0.shape == (2, N_STATE_SUPPLY) and np.all(s0[:, PR] == NOM.Ps)
    assert choose_substeps(NOM) == 14 and choose_substeps(SUPPLY) == 14
    # the reservoir's rate adds to the stiffness bound: a tiny reservoir needs more substeps
    assert flow_stiffness_bound(SUPPLY)[0] > flow_stiffness_bound(NOM)[0]
    assert choose_substeps(NOM.replace(supply_volume=1e-6)) > 14


def test_a_conductance_without_volume_is_the_ideal_supply_bit_for_bit():
    """supply_volume = 0 is the ideal supply whatever the conductance: the same trajectory,
    bit for bit, on the paper's path and on the effects path (friction on)."""
    u = np.where((np.arange(300) // 40) % 2 == 0, 6.0, -4.0)
    for base in (NOM, NOM.replace(Fc=18.0, Fs=27.0, q_leak=1e-4)):
        _, ref = simulate(base, u)
        _, other = simulate(base.replace(supply_conductance=1e-4), u)
        np.testing.assert_array_equal(other, ref)
        assert ref.shape == (301, N_STATE)


@pytest.mark.parametrize('changes, pattern', [
    ({'supply_volume': -1e-3}, r'^supply_volume = -0\.001 \[m\^3\] is outside \[0\.0, 1\.0\]'),
    ({'supply_volume': 2.0}, r'^supply_volume = 2\.0 \[m\^3\] is outside'),
    ({'supply_conductance': 0.0}, r'^supply_conductance = 0\.0 \[kg/\(s Pa\)\] is outside'),
    ({'supply_conductance': math.inf}, r'^supply_conductance = inf \[kg/\(s Pa\)\] is outside'),
])
def test_validate_refuses_bad_supply_values(changes, pattern):
    """Each supply parameter is range-checked, naming the value."""
    with pytest.raises(PlantError, match=pattern):
        dataclasses.replace(NOM, **changes).validate()


def test_ros_parameters_of_the_supply():
    """Each supply field is a validated plant_sim parameter plant.<field>."""
    table = {name: (default, rng) for name, default, rng, _ in parameter_table()}
    for name in SUPPLY_FIELDS:
        default, rng = table[f'plant.{name}']
        assert isinstance(default, float) and rng == PARAM_RANGES[name]
        assert default == getattr(NOM, name)
    values = {name: default for name, (default, _) in table.items()}
    with pytest.raises(PlantError, match=r'supply_volume = -1\.0'):
        SimConfig.from_values({**values, 'plant.supply_volume': -1.0})
    cfg = SimConfig.from_values({**values, 'plant.supply_volume': 1e-3})
    assert cfg.params.supply


def test_state_conversions():
    """as_state appends a charged reservoir or drops it; project bounds it to [Patm, Ps] and
    pins it to Ps for the ideal supply; other widths are refused."""
    s5 = np.array([0.01, 0.2, 3e5, 2e5, 1e-4])
    s6 = as_state(s5, SUPPLY)
    np.testing.assert_array_equal(s6, [*s5, SUPPLY.Ps])
    assert as_state(s5, NOM) is not None and as_state(s6, NOM).shape == (N_STATE,)
    np.testing.assert_array_equal(as_state(s6, NOM), s5)
    batch = stack([NOM, SUPPLY])
    both = as_state(np.array([s5, s5]), batch)
    assert both.shape == (2, 6) and np.all(both[:, PR] == NOM.Ps)
    low = project(np.array([[*s5, 1e3], [*s5, 1e3]]), batch)
    assert low[0, PR] == NOM.Ps and low[1, PR] == SUPPLY.Patm
    assert project(np.array([*s5, 9e5]), SUPPLY)[PR] == SUPPLY.Ps
    for bad in (np.zeros(4), np.zeros((2, 7))):
        with pytest.raises(PlantError, match=r'a state has 5 or 6 columns, got shape'):
            as_state(bad, SUPPLY)
        with pytest.raises(PlantError, match=r'a state has 5 or 6 columns'):
            rhs(0.0, bad, 0.0, SUPPLY)


# --- the reference right-hand side ---

def test_supply_edges_draw_from_the_reservoir():
    """With the reservoir below Ps the chambers fill from the reservoir pressure: the flows
    equal those of a valve whose supply is that pressure, and the reservoir's draw is the sum
    of the supply edges' flows (with the laminar leak's supply side)."""
    p = SUPPLY.replace(q_leak=2e-4, flow_gain_ratio=0.8, x_overlap=2e-5)
    pr = 4.2e5
    for xv in (1e-3, -7e-4, 0.0):
        s = np.array([0.0, 0.0, 3.0e5, 3.5e5, xv, pr])
        m1, m2 = chamber_flows(3.0e5, 3.5e5, xv, p, pr)
        ideal = p.replace(supply_volume=0.0)
        d = rhs(0.0, s, 0.0, p)
        grt = p.gamma * p.R * p.T
        assert d[P1] == pytest.approx(grt * float(m1) / p.V10, rel=1e-12)
        assert d[P2] == pytest.approx(grt * float(m2) / p.V20, rel=1e-12)
        # the same flows as the paper's model with Ps = pr (leak conductance kept)
        g = p.q_leak / (p.Ps - p.Patm)
        lower = ideal.replace(Ps=pr, q_leak=g * (pr - p.Patm))
        np.testing.assert_allclose(chamber_flows(3.0e5, 3.5e5, xv, lower), (m1, m2),
                                   rtol=1e-12, atol=1e-18)
        drawn = supply_flow(3.0e5, 3.5e5, xv, p, pr)
        openings = (max(xv - p.x_overlap, 0.0), p.flow_gain_ratio * max(-xv - p.x_overlap, 0.0))
        want = (float(mass_flow(pr, 3.0e5, openings[0], p))
                + float(mass_flow(pr, 3.5e5, openings[1], p))
                + g * ((pr - 3.0e5) + (pr - 3.5e5)))
        assert float(drawn) == pytest.approx(want, rel=1e-12)
        net = p.supply_conductance * (p.Ps - pr) - want
        assert d[PR] == pytest.approx(grt * net / p.supply_volume, rel=1e-12)


def test_mass_balance_of_reservoir_and_chambers():
    """At rest (no volume work) the mass gained by reservoir and chambers, V P' / (gamma R T)
    summed, equals the line's inflow minus what the exhaust edges pass, on random states,
    spool positions and valve effects."""
    rng = np.random.default_rng(21)
    n = 400
    plist = [SUPPLY.replace(q_leak=float(rng.uniform(0.0, 4e-4)),
                            x_overlap=float(rng.uniform(0.0, 1e-4)),
                            flow_gain_ratio=float(rng.uniform(0.6, 1.5)),
                            supply_conductance=float(rng.uniform(1e-7, 1e-5)))
             for _ in range(n)]
    batch = stack(plist)
    pr = rng.uniform(3.0e5, 4.99e5, n)
    p1 = rng.uniform(0.4, 1.0, n) * pr
    p2 = rng.uniform(1.1e5, 4.9e5, n)
    xv = rng.uniform(-2.5e-3, 2.5e-3, n)
    pos = rng.uniform(-0.2, 0.2, n)
    x = np.column_stack([pos, np.zeros(n), p1, p2, xv, pr])
    d = rhs(0.0, x, 0.0, batch)
    grt = batch.gamma * batch.R * batch.T
    v1, v2, _, _ = chamber_volumes(pos, batch)
    gained = (batch.supply_volume * d[:, PR] + v1 * d[:, P1] + v2 * d[:, P2]) / grt
    ext = np.maximum(xv - batch.x_overlap, 0.0)
    ret = batch.flow_gain_ratio * np.maximum(-xv - batch.x_overlap, 0.0)
    g = batch.q_leak / (batch.Ps - batch.Patm)
    exhaust = (mass_flow(p1, batch.Patm, ret, batch) + mass_flow(p2, batch.Patm, ext, batch)
               + g * ((p1 - batch.Patm) + (p2 - batch.Patm)))
    inflow = batch.supply_conductance * (batch.Ps - pr)
    np.testing.assert_allclose(gained, inflow - exhaust, rtol=1e-9,
                               atol=1e-12 * np.max(np.abs(inflow)))
    assert np.ptp(np.sign(inflow - exhaust)) == 2.0  # filling and emptying cases


def test_compiled_rhs_equals_reference_with_the_reservoir():
    """Kernels' compiled RHS equals model.rhs to 1e-12 relative with the reservoir on random
    states (reservoir from Patm to Ps, on the bounds), mixed with ideal-supply sets and every
    other effect; 5-column states see the reservoir at Ps on both paths."""
    rng = np.random.default_rng(31)
    plist = []
    for p in sample(1200, rng):
        on = rng.random() < 0.75
        fc = float(rng.uniform(0.0, 40.0)) if rng.random() < 0.4 else 0.0
        plist.append(p.replace(
            supply_volume=float(10 ** rng.uniform(-5, -1.5)) if on else 0.0,
            supply_conductance=float(10 ** rng.uniform(-8, -4)),
            q_leak=float(rng.uniform(0.0, 4e-4)) if rng.random() < 0.5 else 0.0,
            x_overlap=float(rng.uniform(0.0, 1e-4)) if rng.random() < 0.3 else 0.0,
            flow_gain_ratio=float(rng.uniform(0.5, 2.0)) if rng.random() < 0.3 else 1.0,
            x_leak=float(rng.uniform(0.0, 2e-5)) if rng.random() < 0.3 else 0.0,
            Fc=fc, Fs=fc * 1.5))
    batch = stack(plist)
    n = len(batch)
    x = np.column_stack([rng.uniform(-1.05, 1.05, n) * batch.x_stop, rng.uniform(-1, 1, n),
                         rng.uniform(1.0e5, 5.2e5, n), rng.uniform(1.0e5, 5.2e5, n),
                         rng.uniform(-1.1, 1.1, n) * batch.kv * batch.u_max,
                         rng.uniform(0.2, 1.02, n) * batch.Ps])
    x[::7, PR] = batch.Ps[::7]
    x[3::11, PR] = batch.Patm[3::11]
    x[5::13, P1] = x[5::13, PR]  # chamber at the reservoir pressure: ratio 1
    u = rng.uniform(-15.0, 15.0, n)
    fd = rng.uniform(-2e3, 2e3, n)
    fd[::97] = 3.0 * FD_MAX
    ref = rhs(0.0, x, u, batch, fd)
    fast = rhs_compiled(x, u, fd, batch.derived_t)
    bad = np.abs(fast - ref) > 1e-12 * np.maximum(np.abs(ref), SCALE)
    assert not bad.any(), (np.argwhere(bad)[:5], fast[bad][:5], ref[bad][:5])
    assert np.all(ref[~(batch.supply_volume > 0.0), PR] == 0.0)
    assert (ref[:, PR] > 0.0).any() and (ref[:, PR] < 0.0).any()
    # 5 columns: the reservoir at Ps on both paths
    ref5 = rhs(0.0, x[:, :N_STATE], u, batch, fd)
    fast5 = rhs_compiled(x[:, :N_STATE], u, fd, batch.derived_t)
    bad5 = np.abs(fast5 - ref5) > 1e-12 * np.maximum(np.abs(ref5), SCALE[:N_STATE])
    assert not bad5.any()
    charged = x.copy()
    charged[:, PR] = batch.Ps
    np.testing.assert_array_equal(ref5, rhs(0.0, charged, u, batch, fd)[:, :N_STATE])


# --- limiting cases on the integrators ---

def test_closed_valve_reservoir_returns_to_ps_with_its_time_constant():
    """Valve closed (critical centre, no leak): the chambers see no flow (pressures constant,
    bit for bit) and the reservoir recovers as Ps - (Ps - Pr0) exp(-t / tau), tau =
    V_s / (gamma R T G_s), on the compiled stepper and on the numpy reference."""
    p = SUPPLY
    tau = p.supply_volume / (p.gamma * p.R * p.T * p.supply_conductance)
    assert p.supply_time_constant == pytest.approx(tau, rel=1e-15)
    assert 5e-3 < tau < 2e-2  # the 2 l reservoir: 8.3 ms
    pr0 = 3.0e5
    x0 = np.array([0.0, 0.0, p.P0, p.P0, 0.0, pr0])
    n = 60
    st = PlantStepper(p, x0=x0)
    fast = np.array([st.state] + [st.step(0.0) for _ in range(n)])
    s = x0[None, :]
    ref = [s[0]]
    for _ in range(n):
        s = step_batch_numpy(s, 0.0, 0.0, p, substeps=st.substeps)
        ref.append(s[0])
    t = np.arange(n + 1) * 1e-3
    want = p.Ps - (p.Ps - pr0) * np.exp(-t / tau)
    for states in (fast, np.array(ref)):
        assert np.all(states[:, P1] == p.P0) and np.all(states[:, P2] == p.P0)
        assert np.all(states[:, X] == 0.0)
        np.testing.assert_allclose(p.Ps - states[:, PR], p.Ps - want, rtol=1e-9)
    assert st.supply_pressure == fast[-1, PR] and p.Ps - fast[-1, PR] < 2e-3 * (p.Ps - pr0)


def test_huge_reservoir_is_the_ideal_supply():
    """Over a short +-5 V square wave (no time to refill through a thin line) the sag is the
    mass drawn over V_s, so it falls as 1/V_s, and so does the trajectory's distance from the
    ideal supply's: with a 1 m^3 reservoir a few tens of um and a few hundred Pa."""
    u = np.where((np.arange(200) // 50) % 2 == 0, 5.0, -5.0)
    _, ideal = simulate(NOM, u)
    sags, dev = [], []
    for vs in (0.01, 0.1, 1.0):
        _, traj = simulate(NOM.replace(supply_volume=vs, supply_conductance=1e-9), u)
        sags.append((NOM.Ps - traj[:, PR].min()) * vs)
        dev.append(np.max(np.abs(traj[:, :N_STATE] - ideal), axis=0))
    assert sags[0] / 0.01 > 1e4  # the 10 l reservoir sags by 0.2 bar
    np.testing.assert_allclose(sags, sags[-1], rtol=0.1)
    for i in (X, V, P1, P2):
        assert 0.07 < dev[2][i] / dev[1][i] < 0.13, (i, dev)
    assert dev[2][X] < 5e-5 and dev[2][P1] < 500.0 and dev[2][P2] < 500.0


def test_steady_leak_sags_the_supply_by_the_draw_over_the_conductance():
    """Valve closed with null leakage, piston centred: the chambers settle at the middle of
    reservoir and atmosphere and the reservoir where the line's inflow equals the leak, i.e.
    Pr = (G_s Ps + G Patm) / (G_s + G), G = q_leak / (Ps - Patm): the sag is the draw over
    the line conductance."""
    p = NOM.replace(supply_volume=1e-3, supply_conductance=1e-8, q_leak=2e-4)
    st = PlantStepper(p)
    for _ in range(40000):
        s = st.step(0.0)
    g = p.q_leak / (p.Ps - p.Patm)
    pr = (p.supply_conductance * p.Ps + g * p.Patm) / (p.supply_conductance + g)
    assert s[PR] == pytest.approx(pr, rel=1e-7)
    assert p.Ps - pr > 1e4  # a sag of 19 kPa
    assert s[P1] == s[P2] == pytest.approx(0.5 * (pr + p.Patm), rel=1e-7)
    draw = float(supply_flow(s[P1], s[P2], 0.0, p, s[PR]))
    assert p.Ps - s[PR] == pytest.approx(draw / p.supply_conductance, rel=1e-6)
    assert s[X] == 0.0 and s[V] == 0.0


def test_the_supply_sags_while_the_valve_draws_and_the_axis_moves_slower():
    """A full-voltage move with a 2 l reservoir: the supply sags (below Ps by kPa), recovers
    when the valve closes, and the piston travels less far than with the ideal supply."""
    u = np.concatenate([np.full(80, 10.0), np.zeros(120)])
    _, ideal = simulate(NOM, u)
    _, sag = simulate(SUPPLY, u)
    assert sag.shape == (201, N_STATE_SUPPLY)
    low = int(np.argmin(sag[:, PR]))
    assert NOM.Ps - sag[low, PR] > 5e3 and 0 < low <= 85
    assert sag[-1, PR] > sag[low, PR] and NOM.Ps - sag[-1, PR] < 0.5 * (NOM.Ps - sag[low, PR])
    assert sag[80, X] < ideal[80, X]


def test_compiled_paths_equal_reference_with_the_reservoir():
    """A closed loop with the reservoir and every other effect on: numba batch, numba stepper
    and the numpy reference agree per period; a batch mixing ideal and reservoir sets too."""
    rng = np.random.default_rng(41)
    plist = [p.replace(supply_volume=float(10 ** rng.uniform(-4, -2.5)),
                       supply_conductance=float(10 ** rng.uniform(-7, -5)),
                       q_leak=1e-4, Fc=15.0, Fs=25.0, x_overlap=3e-5, flow_gain_ratio=0.9)
             for p in sample(8, rng)] + [NOM, NOM.replace(Fc=15.0, Fs=25.0)]
    batch = stack(plist)
    n_sub = choose_substeps(batch)
    x_ref = np.ascontiguousarray(initial_state(batch))
    assert x_ref.shape == (10, N_STATE_SUPPLY)
    steppers = [PlantStepper(p, substeps=n_sub) for p in plist]
    target = batch.x_init + np.where(np.arange(10) % 2 == 0, 0.08, -0.06)
    fd = np.where(np.arange(10) % 3 == 0, 20.0, -10.0)
    for _ in range(300):
        u = np.clip(60.0 * (target - x_ref[:, X]), -10.0, 10.0)
        x_fast = step_batch(np.ascontiguousarray(x_ref), u, fd, batch, substeps=n_sub)
        for st, s in zip(steppers, x_ref):
            st.reset(s)
        one = [st.step(float(ub), float(fb)) for st, ub, fb in zip(steppers, u, fd)]
        x_ref = step_batch_numpy(x_ref, u, fd, batch, substeps=n_sub)
        np.testing.assert_allclose(x_fast, x_ref, rtol=1e-12, atol=1e-12)
        for b, s in enumerate(one):
            np.testing.assert_allclose(s, x_fast[b, :s.shape[0]], rtol=1e-12, atol=1e-12)
    assert np.all(x_ref[-2:, PR] == NOM.Ps)      # ideal sets: Ps throughout
    assert np.all(x_ref[:8, PR] < NOM.Ps)        # the moves drew from the reservoirs
    assert abs(x_ref[0, XV]) < batch.kv[0] * batch.u_max[0]


def test_integrators_refuse_states_without_the_reservoir():
    """step_batch and step_batch_numpy need 6 columns for a batch with a reservoir (its
    pressure would be lost between periods); PlantStepper and simulate convert a 5-column
    state (reservoir charged)."""
    batch = stack([SUPPLY])
    x5 = np.ascontiguousarray(initial_state(NOM)[None, :])
    with pytest.raises(PlantError, match=r'states of shape \(1, 5\): a batch with a supply'):
        step_batch(x5, np.zeros(1), np.zeros(1), batch, substeps=14)
    with pytest.raises(PlantError, match=r'needs 6 columns'):
        step_batch_numpy(x5, 0.0, 0.0, batch, substeps=14)
    st = PlantStepper(SUPPLY, x0=initial_state(NOM))
    assert st.state.shape == (N_STATE_SUPPLY,) and st.supply_pressure == SUPPLY.Ps
    _, traj = simulate(SUPPLY, np.ones(5), x0=initial_state(NOM))
    assert traj.shape == (6, N_STATE_SUPPLY) and traj[0, PR] == SUPPLY.Ps
    ideal = PlantStepper(NOM, x0=np.array([0.0, 0.0, NOM.P0, NOM.P0, 0.0, 3e5]))
    assert ideal.state.shape == (N_STATE,) and ideal.supply_pressure == NOM.Ps
