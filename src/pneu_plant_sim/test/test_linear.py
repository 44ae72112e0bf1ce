"""Tests of pneu_plant_sim.linear (corrected eqs 7-12 against the Jacobian; margins)."""

import math

import control
import numpy as np
import pytest

from pneu_plant_sim.errors import PlantError
from pneu_plant_sim.linear import (
    OperatingPoint,
    flow_coefficients,
    freqresp,
    jacobian,
    margins,
    operating_point,
    plant_tf,
    poles,
    spring_mode,
    ss_freqresp,
    stability_margins,
    transfer_functions,
)
from pneu_plant_sim.params import PlantParams, corners

NOM = PlantParams.nominal()
C_POS = np.array([[1.0, 0.0, 0.0, 0.0, 0.0]])
W = np.logspace(-1, 4, 60)


def _cases():
    """Nominal, every corner, a loaded point and a leaking valve (Cp1 != Cp2, P1 != P2)."""
    cases = [('nominal', NOM, operating_point(NOM))]
    cases += [(n, p, operating_point(p)) for n, p in corners()]
    cases.append(('loaded', NOM, operating_point(NOM, 0.05, fd=150.0)))
    leaky = NOM.replace(x_leak=5e-5)
    cases.append(('leaky loaded', leaky, operating_point(leaky, -0.08, fd=-120.0)))
    return cases


def test_flow_gain_at_nominal_is_table1():
    """Cf1 = Cf2 = 13.6 kg/(s m) and Cp1 = Cp2 = 0 at the nominal operating point."""
    cf1, cf2, cp1, cp2 = flow_coefficients(NOM, operating_point(NOM))
    assert cf1 == pytest.approx(13.6, rel=1e-9) and cf2 == pytest.approx(13.6, rel=1e-9)
    assert cp1 == 0.0 and cp2 == 0.0


def test_flow_pressure_coefficient_order_of_magnitude():
    """With the spool open Cp is of order 1e-7 kg/(Pa s) (Table 1's 0..2 is a misprint)."""
    op = OperatingPoint(x=0.0, P1=NOM.P0, P2=NOM.P0, xv=2.0e-3, u=8.0)
    _, _, cp1, cp2 = flow_coefficients(NOM, op)
    assert 1e-8 < cp1 < 1e-6 and 1e-8 < cp2 < 1e-6


def test_nominal_poles_have_the_analytic_values():
    """Poles: integrator, valve -1/tau_v and the spring pair wn^2 = ag A^2 (P1/V1+P2/V2)/M."""
    p = poles(NOM, operating_point(NOM))
    assert p.size == 4 and p[0] == 0.0
    wn2 = NOM.alpha * NOM.gamma * NOM.A ** 2 * 2 * NOM.P0 / NOM.V10 / NOM.M
    pair = p[np.abs(p.imag) > 0]
    assert abs(pair[0]) ** 2 == pytest.approx(wn2, rel=1e-10)
    assert -2 * pair[0].real == pytest.approx(NOM.b / NOM.M, rel=1e-10)
    assert np.min(p.real) == pytest.approx(-1.0 / NOM.tau_v, rel=1e-10)
    f, zeta = spring_mode(NOM, operating_point(NOM))
    assert f == pytest.approx(7.216, abs=1e-3) and zeta == pytest.approx(0.4041, abs=1e-4)


@pytest.mark.parametrize('name, params, op', _cases(), ids=[c[0] for c in _cases()])
def test_jacobian_agrees_with_transfer_function(name, params, op):
    """Poles, DC (velocity) gain and frequency response of eqs 8-11 match the Jacobian."""
    A, B = jacobian(params, op)
    num, den = plant_tf(params, op)
    eig = np.linalg.eigvals(A)
    for pole in np.roots(den):
        assert np.min(np.abs(eig - pole)) <= 1e-6 * max(1.0, abs(pole))
    g_ss = ss_freqresp(A, B[:, [0]], C_POS, W)
    g_tf = freqresp(num, den, W)
    np.testing.assert_allclose(g_tf, g_ss, rtol=1e-6)
    # low-frequency (integrator or DC) behaviour: j w G(j w) at w -> 0
    w0 = np.array([1e-4])
    np.testing.assert_allclose(1j * w0 * freqresp(num, den, w0),
                               1j * w0 * ss_freqresp(A, B[:, [0]], C_POS, w0), rtol=1e-6)
    # disturbance path: X = -Gd Fd
    _, gd = transfer_functions(params, op)
    np.testing.assert_allclose(-freqresp(gd.num, gd.den, W),
                               ss_freqresp(A, B[:, [1]], C_POS, W), rtol=1e-6)


def test_transfer_functions_compose_to_plant_tf():
    """Gs * Gd equals the voltage-to-position transfer function."""
    op = operating_point(NOM, 0.1)
    gs, gd = transfer_functions(NOM, op)
    num, den = plant_tf(NOM, op)
    np.testing.assert_allclose(freqresp(gs.num, gs.den, W) * freqresp(gd.num, gd.den, W),
                               freqresp(num, den, W), rtol=1e-12)


def test_misprinted_eq11_disagrees_with_jacobian():
    """The paper's P1 Cp2 + P1 Cp2 and P1 V2 + P1 V1 do not match the nonlinear model."""
    leaky = NOM.replace(x_leak=5e-5)
    op = operating_point(leaky, -0.08, fd=-120.0)
    A, B = jacobian(leaky, op)
    cf1, cf2, cp1, cp2 = flow_coefficients(leaky, op)
    grt = leaky.gamma * leaky.R * leaky.T
    v1 = leaky.V10 + leaky.A * op.x
    v2 = leaky.V20 - leaky.A * op.x
    d1, d2 = np.array([v1, grt * cp1]), np.array([v2, grt * cp2])
    work = leaky.alpha * leaky.gamma * leaky.A ** 2 * np.array(
        [op.P1 * v2 + op.P1 * v1, grt * (op.P1 * cp2 + op.P1 * cp2), 0.0])
    e = np.polyadd(np.polymul([leaky.M, leaky.b, 0.0], np.polymul(d1, d2)), work)
    num = grt * leaky.kv * leaky.A * np.polyadd(cf1 * d2, cf2 * d1)
    den = np.polymul([leaky.tau_v, 1.0], e)
    g_ss = ss_freqresp(A, B[:, [0]], C_POS, W)
    assert np.max(np.abs(freqresp(num, den, W) / g_ss - 1.0)) > 0.05


def test_spring_mode_across_corners():
    """Across the 32 corners the spring mode is 8.1..8.6 Hz with damping 0.29..0.41."""
    modes = [spring_mode(p, operating_point(p)) for _, p in corners()]
    f = np.array([m[0] for m in modes])
    z = np.array([m[1] for m in modes])
    assert 8.0 < f.min() and f.max() < 8.7
    assert 0.25 <= z.min() and z.max() <= 0.6
    assert z.min() == pytest.approx(0.2924, abs=1e-3)
    assert z.max() == pytest.approx(0.4109, abs=1e-3)


def test_operating_point_rejects_bad_points():
    """Positions on the floor or at the stops, and unbalanceable loads, are refused."""
    with pytest.raises(PlantError, match=r'position 0\.25 \[m\] must lie strictly inside'):
        operating_point(NOM, 0.25)
    with pytest.raises(PlantError, match=r'position -0\.245 \[m\] puts a chamber on the'):
        operating_point(NOM, -0.245)
    with pytest.raises(PlantError, match=r'load fd = 1000\.0 \[N\]'):
        operating_point(NOM, 0.0, fd=1000.0)


def test_margins_of_analytic_loops():
    """K/(s(s+1)(s+2)): GM = 6/K at sqrt(2) rad/s; K/(s+1)^3: GM = 8/K at sqrt(3) rad/s."""
    gm, pm, wgc, wpc = margins([2.0], [1.0, 3.0, 2.0, 0.0])
    assert gm == pytest.approx(3.0, rel=1e-9) and wpc == pytest.approx(math.sqrt(2), rel=1e-9)
    mag = 2.0 / (wgc * math.hypot(wgc, 1) * math.hypot(wgc, 2))
    assert mag == pytest.approx(1.0, rel=1e-9)
    want_pm = 180.0 - 90.0 - math.degrees(math.atan(wgc) + math.atan(wgc / 2))
    assert pm == pytest.approx(want_pm, abs=1e-7)
    gm, pm, wgc, wpc = margins([4.0], np.poly([-1.0, -1.0, -1.0]))
    assert gm == pytest.approx(2.0, rel=1e-9) and wpc == pytest.approx(math.sqrt(3), rel=1e-9)
    assert wgc == pytest.approx(math.sqrt(4.0 ** (2 / 3) - 1), rel=1e-9)


def test_margins_without_crossings():
    """A loop that never reaches unit gain or -180 deg has infinite margins."""
    gm, pm, wgc, wpc = margins([0.5], [1.0, 1.0])
    assert gm == math.inf and pm == math.inf and math.isnan(wgc) and math.isnan(wpc)


def test_margins_of_pd_on_the_plant():
    """A PD loop on the nominal plant has finite, positive margins (tuner requirement iv)."""
    num, den = plant_tf(NOM, operating_point(NOM))
    kp, kd = 40.0, 0.5
    gm, pm, wgc, wpc = margins(np.polymul([kd, kp], num), den)
    assert gm > 1.0 and 0.0 < pm < 180.0 and wgc < wpc


def test_margins_reject_bad_polynomials():
    """Empty or non-finite polynomials are refused."""
    with pytest.raises(PlantError, match=r'need finite, non-zero num and den'):
        margins([0.0], [1.0, 1.0])
    with pytest.raises(PlantError, match=r'need finite'):
        margins([1.0], [1.0, math.nan])


def _grid_crossings(num, den):
    """Brute-force reference, independent of python-control: ``L(j w)`` by numpy's polyval on
    2e5 log-spaced points over 1e-3..1e6 rad/s; every gain crossover (sign change of
    ``log |L|``) and phase crossover (sign change of ``Im L`` with ``Re L < 0``), linearly
    interpolated. Returns ``(gain crossovers, their phase margins [deg], phase crossovers,
    their gain margins)``."""
    w = np.logspace(-3, 6, 200_001)
    resp = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    lm, im = np.log(np.abs(resp)), resp.imag

    def at(f, i):
        return w[i] - f[i] * (w[i + 1] - w[i]) / (f[i + 1] - f[i])

    wgc = np.array([at(lm, i) for i in np.nonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))[0]])
    wpc = np.array([at(im, i) for i in np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0]
                    if resp[i].real < 0.0])
    lg = np.polyval(num, 1j * wgc) / np.polyval(den, 1j * wgc)
    lp = np.polyval(num, 1j * wpc) / np.polyval(den, 1j * wpc)
    pm = np.remainder(np.degrees(np.angle(lg)), 360.0) - 180.0
    return wgc, pm, wpc, 1.0 / np.abs(lp)


def test_phase_and_delay_margin_of_an_integrator_with_a_lag():
    """L = K / (s (tau s + 1)): w_gc^2 = (sqrt(1 + 4 K^2 tau^2) - 1) / (2 tau^2),
    PM = 90 deg - atan(tau w_gc), DM = PM [rad] / w_gc, no phase crossover (GM inf)."""
    for k, tau in ((5.0, 0.1), (1.0, 1.0), (200.0, 4.2e-3)):
        m = stability_margins([k], [tau, 1.0, 0.0])
        wgc = math.sqrt((math.sqrt(1.0 + 4.0 * k * k * tau * tau) - 1.0) / (2.0 * tau * tau))
        pm = 90.0 - math.degrees(math.atan(tau * wgc))
        assert m.gain_crossover_rad_s == pytest.approx(wgc, rel=1e-10)
        assert m.phase_margin_deg == pytest.approx(pm, abs=1e-9)
        assert m.delay_margin_s == pytest.approx(math.radians(pm) / wgc, rel=1e-10)
        assert m.delay_crossover_rad_s == m.gain_crossover_rad_s
        assert m.gain_margin == math.inf and m.gain_margin_db == math.inf
        assert math.isnan(m.phase_crossover_rad_s)


def test_delay_margin_of_a_pure_integrator_loop():
    """L = wc / s crosses 0 dB at wc with PM 90 deg: DM = pi / (2 wc)."""
    m = stability_margins([25.0], [1.0, 0.0])
    assert m.phase_margin_deg == pytest.approx(90.0, abs=1e-12)
    assert m.delay_margin_s == pytest.approx(math.pi / 50.0, rel=1e-12)


def _with_delay(num, den, delay_s, order=8):
    """``L(s) e^(-s delay_s)`` with the delay as an order-``order`` Pade approximant."""
    pn, pd = control.pade(delay_s, order)
    return np.polymul(num, pn), np.polymul(den, pd)


@pytest.mark.parametrize('num, den', [
    ([2.0], [1.0, 3.0, 2.0, 0.0]),                       # 2 / (s (s+1) (s+2))
    ([5.0], [0.1, 1.0, 0.0]),                            # 5 / (s (0.1 s + 1))
    (np.polymul([0.5, 40.0], plant_tf(NOM, operating_point(NOM))[0]),
     plant_tf(NOM, operating_point(NOM))[1]),            # PD on the nominal plant
], ids=['third-order', 'integrator-lag', 'pd-on-plant'])
def test_a_delay_equal_to_the_delay_margin_brings_the_phase_margin_to_zero(num, den):
    """With a Pade delay of the computed delay margin in the loop, the phase margin is 0 (to
    1e-6 deg) at the same gain crossover, and the closed loop has a pole on the imaginary
    axis: 2 % less delay leaves it stable, 2 % more makes it unstable."""
    m = stability_margins(num, den)
    assert 0.0 < m.delay_margin_s < math.inf
    dn, dd = _with_delay(num, den, m.delay_margin_s)
    md = stability_margins(dn, dd)
    assert md.phase_margin_deg == pytest.approx(0.0, abs=1e-6)
    assert md.gain_crossover_rad_s == pytest.approx(m.gain_crossover_rad_s, rel=1e-9)
    for factor, stable in ((0.98, True), (1.02, False)):
        dn, dd = _with_delay(num, den, factor * m.delay_margin_s)
        cl = np.roots(np.polyadd(dd, dn))
        assert bool(np.all(cl.real < 0.0)) is stable, (factor, np.max(cl.real))


def test_delay_margin_is_the_smallest_over_every_gain_crossover():
    """A lightly damped resonance above the first crossover crosses 0 dB three times; the delay
    margin is the smallest ``PM_i / w_i``, here not at the crossover of the smallest PM; every
    crossover agrees with the brute-force grid."""
    num, den = [100.0], np.polymul([1.0, 0.0], [1.0, 0.4, 100.0])   # 100 / (s (s^2 + .4 s + 100))
    m = stability_margins(num, den)
    wgc, pm, wpc, gm = _grid_crossings(num, den)
    assert wgc.size == 3
    delays = np.radians(np.remainder(pm, 360.0)) / wgc
    assert m.delay_margin_s == pytest.approx(float(np.min(delays)), rel=1e-4)
    assert m.phase_margin_deg == pytest.approx(float(np.min(pm)), abs=1e-3)
    assert m.gain_margin == pytest.approx(float(np.min(gm)), rel=1e-4)
    assert m.delay_crossover_rad_s != m.gain_crossover_rad_s


def _loops():
    """PD loops (with a 1 ms Pade half-period delay) at nominal and at every corner."""
    out = []
    for name, p in [('nominal', NOM)] + corners():
        ng, dg = plant_tf(p, operating_point(p))
        for kp, kd in ((15.0, 0.2), (40.0, 0.5), (60.0, 1.2)):
            out.append((f'{name} kp={kp}', np.polymul(np.polymul([kd, kp], ng), [-2.5e-4, 1.0]),
                        np.polymul(dg, [2.5e-4, 1.0])))
    return out


def test_python_control_margins_agree_with_a_dense_grid_on_the_plant_loops():
    """On 99 PD loops of the plant (nominal and the 32 corners, stable and unstable gains),
    python-control's crossovers and margins equal a brute-force grid search to 1e-4: the
    polynomial method is accurate for these loops, so no hand-written search is kept."""
    for name, num, den in _loops():
        m = stability_margins(num, den)
        wgc, pm, wpc, gm = _grid_crossings(num, den)
        assert wgc.size >= 1 and wpc.size >= 1, name
        assert m.phase_margin_deg == pytest.approx(float(np.min(pm)), abs=1e-3), name
        assert m.gain_margin == pytest.approx(float(np.min(gm)), rel=1e-4), name
        delays = np.radians(np.remainder(pm, 360.0)) / wgc
        assert m.delay_margin_s == pytest.approx(float(np.min(delays)), rel=1e-4), name


def test_gain_margin_in_db():
    """``gain_margin_db`` is 20 log10 of the gain margin (3 -> 9.54 dB)."""
    m = stability_margins([2.0], [1.0, 3.0, 2.0, 0.0])
    assert m.gain_margin_db == pytest.approx(20.0 * math.log10(3.0), rel=1e-12)
