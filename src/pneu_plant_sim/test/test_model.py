"""Tests of pneu_plant_sim.model (eqs 1-6 corrected, regularization, stops, bookkeeping)."""

import math

import numpy as np
import pytest

from pneu_plant_sim.errors import PlantError
from pneu_plant_sim.flow import c1_constant, flow_ratio_factor, regularization_coefficients
from pneu_plant_sim.integrate import simulate
from pneu_plant_sim.model import (
    FD_MAX,
    N_STATE,
    P1,
    P2,
    XV,
    V,
    X,
    chamber_flows,
    chamber_volumes,
    initial_state,
    mass_flow,
    project,
    rhs,
)
from pneu_plant_sim.params import PlantParams, sample, stack

NOM = PlantParams.nominal()


def _sanville(r, pcr):
    """Unregularized eq (6) ratio factor, written independently."""
    return 1.0 if r <= pcr else math.sqrt(1.0 - ((r - pcr) / (1.0 - pcr)) ** 2)


def test_state_layout_constants():
    """State indices are x, v, P1, P2, xv."""
    assert (X, V, P1, P2, XV, N_STATE) == (0, 1, 2, 3, 4, 5)


def test_flow_ratio_factor_equals_sanville_outside_linear_region():
    """Phi is eq (6) exactly for r <= 1 - lin_width."""
    r = np.linspace(0.0, 1.0 - NOM.lin_width, 401)
    got = flow_ratio_factor(r, NOM.Pcr, NOM.lin_width)
    want = np.array([_sanville(v, NOM.Pcr) for v in r])
    np.testing.assert_allclose(got, want, rtol=1e-14, atol=0.0)


def test_flow_ratio_factor_regularized_region_is_c1_with_finite_slope():
    """The regularized region joins eq (6) with equal value and slope, and reaches 0 at r = 1
    with a finite slope; it is monotone."""
    r_lin = 1.0 - NOM.lin_width
    eps = 1e-7
    left = float(flow_ratio_factor(r_lin - eps, NOM.Pcr, NOM.lin_width))
    right = float(flow_ratio_factor(r_lin + eps, NOM.Pcr, NOM.lin_width))
    assert left == pytest.approx(right, rel=1e-5)
    s_l = (r_lin - NOM.Pcr) / (1.0 - NOM.Pcr)
    tangent = -s_l / ((1.0 - NOM.Pcr) * math.sqrt(1.0 - s_l * s_l))
    slope_right = (float(flow_ratio_factor(r_lin + 2 * eps, NOM.Pcr, NOM.lin_width))
                   - right) / eps
    assert slope_right == pytest.approx(tangent, rel=1e-4)
    assert float(flow_ratio_factor(1.0, NOM.Pcr, NOM.lin_width)) == 0.0
    qa, _ = regularization_coefficients(NOM.Pcr, NOM.lin_width)
    slope_one = float(flow_ratio_factor(1.0 - 1e-9, NOM.Pcr, NOM.lin_width)) / 1e-9
    assert slope_one == pytest.approx(float(qa), rel=1e-6) and 20.0 < qa < 30.0
    r = np.linspace(r_lin, 1.0, 1001)
    assert np.all(np.diff(flow_ratio_factor(r, NOM.Pcr, NOM.lin_width)) < 0.0)
    # the exact curve's slope grows without bound towards r = 1; the regularized one does not
    exact_slope = (_sanville(1 - 1e-8, NOM.Pcr) - _sanville(1 - 2e-8, NOM.Pcr)) / 1e-8
    assert abs(exact_slope) > 100 * qa


def test_mass_flow_choked_value_and_reversal():
    """Choked flow is C1 Kf xv Pu/sqrt(T); swapping the ports reverses the sign."""
    xv = 1e-3
    q = float(mass_flow(5e5, 0.9e5, xv, NOM))
    want = c1_constant(1.4, 287.0) * NOM.Kf * xv * 5e5 / math.sqrt(300.0)
    assert q == pytest.approx(want, rel=1e-14)
    assert float(mass_flow(0.9e5, 5e5, xv, NOM)) == pytest.approx(-want, rel=1e-14)
    assert float(mass_flow(4e5, 4e5, xv, NOM)) == 0.0
    assert float(mass_flow(5e5, 1e5, -1e-3, NOM)) == 0.0


def test_chamber_flows_direction_follows_spool():
    """Xv > 0 fills chamber 1 and vents chamber 2; xv < 0 the reverse."""
    m1, m2 = chamber_flows(NOM.P0, NOM.P0, 1e-3, NOM)
    assert m1 > 0.0 > m2
    m1, m2 = chamber_flows(NOM.P0, NOM.P0, -1e-3, NOM)
    assert m1 < 0.0 < m2
    assert chamber_flows(NOM.P0, NOM.P0, 0.0, NOM) == (0.0, 0.0)


def test_chamber_volumes_floor():
    """Volumes follow V10 + A x and V20 - A x, floored at V_dead with zero slope there."""
    v1, v2, d1, d2 = chamber_volumes(0.1, NOM)
    assert (v1, v2, d1, d2) == pytest.approx((NOM.V10 + NOM.A * 0.1, NOM.V20 - NOM.A * 0.1,
                                              NOM.A, -NOM.A))
    v1, v2, d1, d2 = chamber_volumes(-NOM.x_stop, NOM)
    assert v1 == NOM.V_dead and d1 == 0.0
    assert v2 == pytest.approx(NOM.V20 + NOM.A * NOM.x_stop)


def test_initial_state_at_rest_centred_at_null():
    """initial_state: at rest, valve centred, both chambers at P0."""
    s = initial_state(NOM, 0.1)
    np.testing.assert_array_equal(s, [0.1, 0.0, NOM.P0, NOM.P0, 0.0])
    batch = stack(sample(3, 0))
    s = initial_state(batch)
    assert s.shape == (3, 5)
    np.testing.assert_array_equal(s[:, X], batch.x_init)


def test_initial_state_rejects_position_beyond_stops():
    """A position outside the stroke is refused."""
    with pytest.raises(PlantError, match=r'position 0\.3 \[m\]'):
        initial_state(NOM, 0.3)


def test_rhs_centred_valve_at_rest_is_equilibrium():
    """With xv = 0, u = 0 and equal pressures the state does not change (any pressure)."""
    for p in (NOM.P0, 2.0e5, 4.8e5):
        s = np.array([0.05, 0.0, p, p, 0.0])
        np.testing.assert_array_equal(rhs(0.0, s, 0.0, NOM), np.zeros(5))


def test_rhs_corrected_work_term():
    """P1' = -alpha gamma P1 A v / V1 and P2' = +alpha gamma P2 A v / V2 with the valve shut."""
    s = np.array([0.02, 0.3, 3.0e5, 4.0e5, 0.0])
    d = rhs(0.0, s, 0.0, NOM)
    v1 = NOM.V10 + NOM.A * 0.02
    v2 = NOM.V20 - NOM.A * 0.02
    ag = NOM.alpha * NOM.gamma
    assert d[P1] == pytest.approx(-ag * 3.0e5 * NOM.A * 0.3 / v1, rel=1e-14)
    assert d[P2] == pytest.approx(ag * 4.0e5 * NOM.A * 0.3 / v2, rel=1e-14)
    assert d[V] == pytest.approx((NOM.A * (3.0e5 - 4.0e5) - NOM.b * 0.3) / NOM.M, rel=1e-14)


def test_rhs_batch_equals_rows():
    """Rhs on a (B, 5) batch with ParamArrays equals the row-by-row evaluation."""
    rng = np.random.default_rng(1)
    ps = sample(6, rng)
    batch = stack(ps)
    s = np.column_stack([rng.uniform(-0.2, 0.2, 6), rng.uniform(-1, 1, 6),
                         rng.uniform(1.1e5, 4.9e5, 6), rng.uniform(1.1e5, 4.9e5, 6),
                         rng.uniform(-2e-3, 2e-3, 6)])
    u = rng.uniform(-10, 10, 6)
    fd = rng.uniform(-50, 50, 6)
    d = rhs(0.0, s, u, batch, fd)
    for i, p in enumerate(ps):
        np.testing.assert_allclose(d[i], rhs(0.0, s[i], u[i], p, fd[i]), rtol=1e-15)


def test_rhs_end_stop_blocks_motion_into_stop():
    """At a stop, velocity into it counts as zero and a push into it gives no acceleration."""
    s = np.array([NOM.x_stop, 0.5, 4.5e5, 2.0e5, 0.0])
    d = rhs(0.0, s, 0.0, NOM)
    assert d[X] == 0.0 and d[V] == 0.0
    s = np.array([-NOM.x_stop, 0.0, 2.0e5, 4.5e5, 0.0])
    d = rhs(0.0, s, 0.0, NOM)
    assert d[X] == 0.0 and d[V] == 0.0
    s = np.array([NOM.x_stop, 0.0, 2.0e5, 4.5e5, 0.0])   # pulled away: free
    assert rhs(0.0, s, 0.0, NOM)[V] < 0.0


def test_project_clamps_to_physical_set():
    """Project clamps position, velocity into the stop, pressures and the spool."""
    s = np.array([0.3, 2.0, 6e5, 0.5e5, 1.0])
    got = project(s, NOM)
    np.testing.assert_array_equal(got, [NOM.x_stop, 0.0, NOM.Ps, NOM.Patm, NOM.kv * NOM.u_max])
    assert s[0] == 0.3   # input untouched


def test_rhs_finite_for_extreme_finite_inputs():
    """Rhs stays finite for huge voltages, forces and out-of-range states."""
    s = np.array([[0.3, 1e3, 1e7, 1.0, 1.0], [-5.0, -1e3, 0.0, 1e9, -1.0]])
    d = rhs(0.0, s, np.array([1e300, -1e300]), NOM, np.array([1e300, -1e300]))
    assert np.all(np.isfinite(d))
    assert FD_MAX == 1e5


def test_fixed_piston_choked_fill_matches_adiabatic_analytic():
    """Piston held at the stop, choked inflow: P1(t) = P1(0) + gamma R T m' t / V1 exactly."""
    p = NOM.replace(Ps=1.0e6)           # choked while P1/Ps <= 0.2, i.e. P1 <= 2 bar
    u = 2.0
    xv = p.kv * u
    x0 = np.array([p.x_stop, 0.0, p.Patm, p.Patm, xv])
    t, traj = simulate(p, np.full(20, u), x0=x0, fast=True)
    mdot = c1_constant(p.gamma, p.R) * p.Kf * xv * p.Ps / math.sqrt(p.T)
    v1 = p.V10 + p.A * p.x_stop
    want = p.Patm + p.gamma * p.R * p.T * mdot * t / v1
    assert traj[-1, P1] < 0.2 * p.Ps           # stayed choked
    np.testing.assert_allclose(traj[:, P1], want, rtol=1e-12)
    np.testing.assert_array_equal(traj[:, X], p.x_stop)
    np.testing.assert_array_equal(traj[:, V], 0.0)
    # mass in the chamber for a uniform temperature field is not a state; the inflow is:
    assert (want[-1] - want[0]) * v1 / (p.gamma * p.R * p.T) == pytest.approx(mdot * t[-1])


def test_moving_piston_energy_balance_of_each_chamber():
    """With alpha = 1 each chamber obeys d(PV)/dt/(g-1) = cp T m' - P dV/dt along a trajectory."""
    p = NOM.replace(alpha=1.0)
    dt = 1e-4
    u = np.concatenate([np.full(300, 3.0), np.full(300, -2.0), np.zeros(400)])
    t, s = simulate(p, u, dt=dt, substeps=2, fast=True)
    assert np.ptp(s[:, X]) > 0.02              # the piston really moves
    assert np.all(np.abs(s[:, X]) < p.x_stop)
    g = p.gamma
    m1, m2 = chamber_flows(s[:, P1], s[:, P2], s[:, XV], p)
    v1, v2, d1, d2 = chamber_volumes(s[:, X], p)
    for pr, vol, dvdx, mdot in ((s[:, P1], v1, d1, m1), (s[:, P2], v2, d2, m2)):
        energy = pr * vol / (g - 1.0)
        power = g / (g - 1.0) * p.R * p.T * mdot - pr * dvdx * s[:, V]
        # Simpson's rule over the 1000 intervals
        integral = dt / 3.0 * (power[0] + power[-1] + 4.0 * power[1:-1:2].sum()
                               + 2.0 * power[2:-1:2].sum())
        scale = dt * np.abs(power).sum()
        assert energy[-1] - energy[0] == pytest.approx(integral, abs=1e-4 * scale)
