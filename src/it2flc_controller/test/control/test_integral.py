"""The integral path of every type (the PID-like FLC): w dynamics, anti-windup, rest zone,
reset, bit-for-bit PD-like FLC at ki = 0, and scalar = reference = fast."""

import math

import numpy as np
import pytest

from it2flc_controller import PARAM_RANGES, BatchController, Controller, ControllerConfig

P0 = 3.7e5
DT = 1e-3
FUZZY = ('it2', 't1')


def z_mid(out):
    """The crisp fuzzy output (z_l + z_r) / 2 of a step output."""
    return 0.5 * (out.z_lower + out.z_upper)


def test_integral_fields_described_for_every_type():
    """ki, kt and antiwindup_strategy are no longer 'pid only' parameters."""
    for name in ('ki', 'kt'):
        assert 'pid only' not in PARAM_RANGES[name].description
    assert 'every type' in PARAM_RANGES['ki'].description


@pytest.mark.parametrize('kind', FUZZY)
def test_integral_fuzzy_ki_zero_is_the_pd_like_flc_bit_for_bit(kind):
    """Ki = 0 through saturation: no integral state, the command is Ka z exactly, and kt or
    the anti-windup strategy change nothing."""
    base = ControllerConfig(controller_type=kind, u_min=-0.5, u_max=0.5)
    ctrls = [Controller(base), Controller(base.replace(kt=5.0)),
             Controller(base.replace(antiwindup_strategy='none'))]
    n_sat = 0
    for k in range(400):
        y = 0.1 * (1.0 - math.exp(-k * DT / 0.1))
        outs = [c.step(k * DT, 0.1, y, P0, P0) for c in ctrls]
        assert outs[0] == outs[1] == outs[2], k
        assert all(c.integral == 0.0 for c in ctrls), k
        assert outs[0].cmd_unsat == base.ka * z_mid(outs[0]), k
        n_sat += outs[0].saturated
    assert n_sat > 50


@pytest.mark.parametrize('kind', FUZZY)
def test_integral_fuzzy_state_is_the_integral_of_ka_ki_e(kind):
    """Unsaturated, outside any rest zone: w = sum of dt Ka Ki e_k from the second step on
    (backward Euler), and the command is Ka z + w exactly."""
    cfg = ControllerConfig(controller_type=kind, ki=7.0)
    c = Controller(cfg)
    rng = np.random.default_rng(1)
    errors = rng.uniform(-0.02, 0.02, 300)
    expected = 0.0
    for k, e in enumerate(errors):
        out = c.step(k * DT, float(e), 0.0, P0, P0)
        if k:
            expected += DT * cfg.ka * cfg.ki * e
        assert not out.saturated
        assert c.integral == pytest.approx(expected, rel=1e-12, abs=1e-15)
        assert out.cmd_unsat == cfg.ka * z_mid(out) + c.integral
    assert abs(c.integral) > 1e-3


@pytest.mark.parametrize('kind', FUZZY)
def test_integral_fuzzy_antiwindup_bounds_the_integrator(kind):
    """Under sustained saturation back-calculation keeps w bounded (steady state:
    cmd_unsat - u_max = Ka Ki e / kt); 'none' winds up by dt Ka Ki e per step."""
    base = ControllerConfig(controller_type=kind, ki=10.0, kt=40.0)
    n = 3000
    aw, nw = Controller(base), Controller(base.replace(antiwindup_strategy='none'))
    for k in range(n):
        oa = aw.step(k * DT, 1.0, 0.0, P0, P0)  # e = 1 m: the surface's corner, then w
        nw.step(k * DT, 1.0, 0.0, P0, P0)
    assert oa.saturated
    assert oa.cmd_unsat - base.u_max == pytest.approx(base.ka * base.ki * 1.0 / base.kt,
                                                      rel=1e-3)
    assert nw.integral == pytest.approx(base.ka * base.ki * (n - 1) * DT, rel=1e-9)
    # recovery: after the error reverses, the anti-windup controller leaves saturation first
    t_aw = t_nw = None
    for k in range(n, n + 2000):
        if aw.step(k * DT, -0.05, 0.0, P0, P0).command < base.u_max and t_aw is None:
            t_aw = k - n
        if nw.step(k * DT, -0.05, 0.0, P0, P0).command < base.u_max and t_nw is None:
            t_nw = k - n
    assert t_aw is not None and t_aw < 10 and (t_nw is None or t_nw > 100)


@pytest.mark.parametrize('kind', FUZZY)
def test_integral_fuzzy_frozen_in_the_rest_zone(kind):
    """Inside the rest zone w neither integrates nor tracks; outside it does again."""
    c = Controller(ControllerConfig(controller_type=kind, ki=50.0, e_rest=1e-4,
                                    e_rest_hyst=1e-4))
    c.step(0.0, 0.01, 0.0, P0, P0)
    c.step(DT, 0.01, 0.0, P0, P0)
    w = c.integral
    assert w > 0.0
    for k in range(2, 50):
        out = c.step(k * DT, 0.0, 0.5e-4 * math.sin(k), P0, P0)
        assert c.at_rest and c.integral == w and out.command == 0.0
    c.step(50 * DT, 1e-3, 0.0, P0, P0)
    assert not c.at_rest and c.integral > w


@pytest.mark.parametrize('engine', ['scalar', 'reference', 'fast'])
@pytest.mark.parametrize('kind', FUZZY)
def test_integral_fuzzy_reset_and_switch_to_ki_zero(kind, engine):
    """A reset zeroes w and the first step after it does not integrate; a new config with
    ki = 0 drops w at the next step (cmd_unsat = Ka z again), in every engine."""
    if engine == 'fast':
        pytest.importorskip('numba')
    cfg = ControllerConfig(controller_type=kind, ki=20.0)
    pd = cfg.replace(ki=0.0)

    def w_of(c):
        return c.integral if engine == 'scalar' else float(c.integral[0])

    c = Controller(cfg) if engine == 'scalar' else BatchController(cfg, n=1, engine=engine)
    for k in range(50):
        c.step(k * DT, 0.05, 0.0, P0, P0)
    assert w_of(c) > 0.0
    c.reset()
    c.step(50 * DT, 0.05, 0.0, P0, P0)
    assert w_of(c) == 0.0
    c.step(51 * DT, 0.05, 0.0, P0, P0)
    assert w_of(c) == pytest.approx(DT * cfg.ka * cfg.ki * 0.05, rel=1e-12)
    if engine == 'scalar':
        c.set_config(pd)
    else:
        c.set_configs([pd])
    o = c.step(52 * DT, 0.05, 0.01, P0, P0)
    unsat = o.cmd_unsat if engine == 'scalar' else float(o.cmd_unsat[0])
    zl, zr = (o.z_lower, o.z_upper) if engine == 'scalar' else (o.z_lower[0], o.z_upper[0])
    assert w_of(c) == 0.0 and unsat == pd.ka * (0.5 * (zl + zr))


def fuzzy_integral_configs(n, rng):
    """Fuzzy members with an integral: tight output limits (anti-windup active), some with a
    rest zone and the rest of the compensation, both anti-windup strategies."""
    cfgs = []
    for i in range(n):
        e_rest = 0.0 if i % 3 == 0 else rng.uniform(2e-4, 2e-3)
        u_lim = rng.uniform(0.5, 3.0)
        cfgs.append(ControllerConfig(
            controller_type=FUZZY[i % 2], kp=rng.uniform(3, 30), kd=rng.uniform(0.02, 0.3),
            ka=rng.uniform(4, 15), ki=rng.uniform(2, 60), kt=rng.uniform(5, 500),
            antiwindup_strategy='none' if i % 5 == 4 else 'back_calculation',
            k_pf=rng.uniform(0, 0.01) if i % 4 else 0.0, u_min=-u_lim, u_max=u_lim,
            derivative_on='error' if i % 3 == 2 else 'measurement',
            u_overlap=rng.uniform(0.0, 0.2) if i % 2 else 0.0, u_overlap_band=0.01,
            e_rest=e_rest, e_rest_hyst=rng.uniform(0, 5e-4),
            k_rest=rng.uniform(0, 0.02), e_fine=rng.uniform(0, 5e-3),
            kd_fine=rng.uniform(0, 3), u_breakaway=0.0 if e_rest == 0.0 else 0.005))
    return cfgs


@pytest.mark.parametrize('seed', [0, 1])
def test_integral_fuzzy_scalar_reference_fast_equal(seed):
    """IT2 and T1 with ki > 0: every output, the integral and the rest flag equal in the
    scalar controller and both batch engines (1e-12), through saturation, rest-zone entries and
    exits, dt = 0 holds, a masked reset and new configs."""
    pytest.importorskip('numba')
    rng = np.random.default_rng(seed)
    cfgs = fuzzy_integral_configs(20, rng)
    n = len(cfgs)
    fast = BatchController(cfgs, engine='fast')
    ref = BatchController(cfgs, engine='reference')
    scalar = [Controller(c) for c in cfgs]
    t, y, r = np.zeros(n), np.zeros(n), np.full(n, 0.05)
    n_sat = n_rest = transitions = 0
    prev = np.zeros(n, dtype=bool)
    for k in range(1500):
        if k:
            t = t + np.where(rng.random(n) < 0.05, 0.0, DT)
        r = np.where(rng.random(n) < 0.004, rng.uniform(-0.05, 0.05, n), r)
        p1 = P0 + rng.normal(0.0, 2e4, n)
        p2 = np.full(n, P0)
        if k == 700:
            mask = rng.random(n) < 0.5
            fast.reset(mask)
            ref.reset(mask)
            for i in np.flatnonzero(mask):
                scalar[i].reset()
        if k == 1000:
            new = fuzzy_integral_configs(n, np.random.default_rng(seed + 10))
            fast.set_configs(new)
            ref.set_configs(new)
            for c, cfg in zip(scalar, new, strict=True):
                c.set_config(cfg)
        fo = fast.step(t, r, y, p1, p2)
        ro = ref.step(t, r, y, p1, p2)
        so = [c.step(t[i], r[i], y[i], p1[i], p2[i]) for i, c in enumerate(scalar)]
        for f in fo._fields:
            a, b = getattr(fo, f), getattr(ro, f)
            c = np.array([getattr(o, f) for o in so], dtype=a.dtype)
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-13, err_msg=f'{f}, k={k}')
            np.testing.assert_allclose(b, c, rtol=1e-12, atol=1e-13, err_msg=f'{f}, k={k}')
        np.testing.assert_allclose(fast.integral, ref.integral, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(ref.integral, [c.integral for c in scalar], rtol=1e-12,
                                   atol=1e-13)
        rest = fast.at_rest
        np.testing.assert_array_equal(rest, ref.at_rest)
        np.testing.assert_array_equal(rest, [c.at_rest for c in scalar])
        n_sat += int(fo.saturated.sum())
        n_rest += int(rest.sum())
        transitions += int((rest != prev).sum())
        prev = rest
        y = y + DT * 0.3 * fo.command + rng.normal(0.0, 2e-6, n)
    assert n_sat > 500 and n_rest > 500 and transitions > 20
    assert int((ref.integral != 0.0).sum()) > n // 2  # the members do integrate


def test_integral_fuzzy_config_round_trips():
    """ki, kt and antiwindup_strategy on a fuzzy type survive to_params / from_params, and the
    rebuilt controller integrates."""
    for kind in FUZZY:
        cfg = ControllerConfig(controller_type=kind, ki=3.5, kt=25.0,
                               antiwindup_strategy='none')
        params = cfg.to_params()
        assert (params['ki'], params['kt'], params['antiwindup_strategy']) == (3.5, 25.0,
                                                                               'none')
        again = ControllerConfig.from_params(params)
        assert again == cfg
        c = Controller(ControllerConfig.from_params({'controller_type': kind, 'ki': 2}))
        c.step(0.0, 0.01, 0.0, P0, P0)
        c.step(DT, 0.01, 0.0, P0, P0)
        assert c.integral == pytest.approx(DT * c.config.ka * 2.0 * 0.01, rel=1e-12)
