"""Tests of the controller config, the scalar controller and the batched controller."""

import dataclasses
import math

import numpy as np
import pytest

from it2flc_controller import (
    CONTROLLER_TYPES,
    DEFAULT_GAINS,
    PARAM_RANGES,
    BatchController,
    Controller,
    ControllerConfig,
    fls_from_config,
)
from it2flc_controller.errors import FuzzyError

P0 = 3.7e5
DT = 1e-3


def run(ctrl, r, y, p1=None, p2=None, t0=0.0):
    """Step a controller over sequences; returns the outputs."""
    n = len(y)
    p1 = np.full(n, P0) if p1 is None else p1
    p2 = np.full(n, P0) if p2 is None else p2
    return [ctrl.step(t0 + k * DT, float(r[k]), float(y[k]), float(p1[k]), float(p2[k]))
            for k in range(n)]


def first_order_plant(ctrl, n, r=0.1, gain=0.02):
    """Velocity-source plant y' = gain * u (a simple integrating axis)."""
    y, out = 0.0, []
    for k in range(n):
        o = ctrl.step(k * DT, r, y, P0, P0)
        y += DT * gain * o.command
        out.append((y, o))
    return out


def test_controller_config_defaults_valid_and_listed():
    """Defaults validate; every numeric field has a PARAM_RANGES entry inside its range."""
    cfg = ControllerConfig()
    names = {f.name for f in dataclasses.fields(cfg)}
    assert set(PARAM_RANGES) <= names
    for name, rng in PARAM_RANGES.items():
        v = getattr(cfg, name)
        for x in (v if isinstance(v, tuple) else (v,)):
            assert rng.min <= x <= rng.max
    assert ControllerConfig.from_params(cfg.to_params()) == cfg


def test_controller_config_per_type_default_gains():
    """kp, kd, ka not given (or None) take the type's DEFAULT_GAINS; given values win;
    from_params fills by the given type; replace keeps the gains unless they are None."""
    assert set(DEFAULT_GAINS) == set(CONTROLLER_TYPES)
    for kind in CONTROLLER_TYPES:
        cfg = ControllerConfig(controller_type=kind)
        assert {k: getattr(cfg, k) for k in ('kp', 'kd', 'ka')} == dict(DEFAULT_GAINS[kind])
        assert ControllerConfig.from_params({'controller_type': kind}) == cfg
        assert ControllerConfig.from_params(cfg.to_params()) == cfg
    pid = ControllerConfig(controller_type='pid')
    assert (pid.kp, pid.kd, pid.ka) != (ControllerConfig().kp, ControllerConfig().kd,
                                        ControllerConfig().ka)
    assert ControllerConfig(controller_type='pid', kp=3).kp == 3.0
    assert ControllerConfig(controller_type='pid', kp=3).kd == DEFAULT_GAINS['pid']['kd']
    assert ControllerConfig().replace(controller_type='pid').kp == ControllerConfig().kp
    assert ControllerConfig().replace(controller_type='pid', kp=None, kd=None,
                                      ka=None) == pid
    with pytest.raises(FuzzyError, match=r"controller_type='fuzzy' is not one of"):
        ControllerConfig(controller_type='fuzzy')
    with pytest.raises(FuzzyError, match=r"unknown config field\(s\) \['gain'\]"):
        ControllerConfig.from_params({'gain': 1.0})


@pytest.mark.parametrize(('changes', 'match'), [
    ({'kp': float('nan')}, r"kp=nan is not finite"),
    ({'ka': -1.0}, r"ka=-1\.0 is outside"),
    ({'tau_d': 2.0}, r"tau_d=2\.0 is outside"),
    ({'controller_type': 'fuzzy'}, r"controller_type='fuzzy' is not one of"),
    ({'derivative_on': 'setpoint'}, r"derivative_on='setpoint'"),
    ({'antiwindup_strategy': 'clamp'}, r"antiwindup_strategy='clamp'"),
    ({'e_sigma_lower': (0.7, 0.4, 0.4)}, r"e_sigma_lower\[0\]=0\.7 above e_sigma_upper\[0\]"),
    ({'de_sigma_lower': (0.4, 0.4, 0.9)}, r"de_sigma_lower\[2\]=0\.9 above"),
    ({'levels_lower': (-1, -0.5, 0.2, 0.5, 1)}, r"levels_lower\[2\]=0\.2 above levels_upper"),
    ({'e_centers': (0.0, -1.0, 1.0)}, r"e_centers=.* strictly increasing"),
    ({'levels_upper': (1.0, 2.0)}, r"levels_upper=.* must have 5 entries"),
    ({'u_min': 0.0, 'u_max': 0.0}, r"u_min=0\.0 must be below u_max=0\.0"),
    ({'universe_min': 0.0, 'universe_max': 0.0}, r"universe_min=0\.0 must be below"),
    ({'kd': 'fast'}, r"kd='fast' is not a number"),
    ({'e_centers': 'abc'}, r"e_centers='abc' is not a sequence of numbers"),
    ({'k_pf': math.inf}, r"k_pf=inf is not finite"),
])
def test_controller_config_rejects_bad_values(changes, match):
    """Invalid fields raise FuzzyError naming the field and value."""
    with pytest.raises(FuzzyError, match=match):
        ControllerConfig().replace(**changes)


def test_controller_config_replace_unknown_field():
    """replace() refuses unknown names."""
    with pytest.raises(FuzzyError, match=r"unknown config field\(s\) \['gain'\]"):
        ControllerConfig().replace(gain=1.0)


def test_controller_config_normalizes_lists_and_ints():
    """ROS-style lists and ints become tuples of floats."""
    cfg = ControllerConfig(kp=3, e_centers=[-2, 0, 2])
    assert cfg.kp == 3.0 and isinstance(cfg.kp, float)
    assert cfg.e_centers == (-2.0, 0.0, 2.0)


def test_controller_zero_error_gives_zero_command():
    """E = 0, de = 0 with symmetric levels: 0 V for all types."""
    for kind in ('it2', 't1', 'pid'):
        out = run(Controller(ControllerConfig(controller_type=kind)), [0.05] * 5, [0.05] * 5)
        assert out[-1].command == pytest.approx(0.0, abs=1e-12)


def test_controller_equation19_and_saturation():
    """U = Ka (z_l + z_r)/2 with scaled, clipped inputs; command clipped to [u_min, u_max]."""
    cfg = ControllerConfig(ka=40.0)
    out = Controller(cfg).step(0.0, 0.1, 0.0, P0, P0)
    fls = fls_from_config(cfg)
    zl, zr = fls(min(cfg.kp * 0.1, 1.0), 0.0)
    assert out.z_lower == pytest.approx(zl) and out.z_upper == pytest.approx(zr)
    assert out.cmd_unsat == pytest.approx(40.0 * (zl + zr) / 2)
    assert out.command == (10.0 if out.cmd_unsat > 10 else out.cmd_unsat)
    big = Controller(cfg).step(0.0, 1.0, 0.0, P0, P0)
    assert big.command == 10.0 and big.saturated and big.cmd_unsat > 10.0


def test_controller_t1_has_equal_ends():
    """Type-1: z_l == z_r; PID: z_l, z_r are NaN."""
    o = Controller(ControllerConfig(controller_type='t1')).step(0.0, 0.05, 0.0, P0, P0)
    assert o.z_lower == pytest.approx(o.z_upper, abs=1e-12)
    p = Controller(ControllerConfig(controller_type='pid')).step(0.0, 0.05, 0.0, P0, P0)
    assert math.isnan(p.z_lower) and math.isnan(p.z_upper)


def test_controller_no_derivative_kick_on_setpoint_step():
    """derivative_on='measurement': a setpoint step with y fixed leaves de = 0."""
    r = [0.0] * 5 + [0.1] * 5
    y = [0.0] * 10
    meas = run(Controller(ControllerConfig()), r, y)
    assert all(o.error_rate == 0.0 for o in meas)
    err = run(Controller(ControllerConfig(derivative_on='error')), r, y)
    assert err[5].error_rate == pytest.approx(0.1 / (0.002 + DT))


def test_controller_derivative_filter_first_order():
    """A ramp y = v t gives de -> -v with the first-order filter (tau_d)."""
    v = 0.5
    y = [v * k * DT for k in range(200)]
    out = run(Controller(ControllerConfig(tau_d=0.01)), [0.0] * 200, y)
    assert out[0].error_rate == 0.0
    assert out[-1].error_rate == pytest.approx(-v, rel=1e-6)
    # one step after the start: backward-Euler value dt/(tau_d + dt) * (-v)
    assert out[1].error_rate == pytest.approx(-v * DT / (0.01 + DT))


def test_controller_dt_zero_holds_last_output():
    """Dt == 0 returns the previous output and does not change the state."""
    c = Controller()
    a = c.step(0.0, 0.1, 0.0, P0, P0)
    b = c.step(0.0, 0.5, 0.3, P0, P0)
    assert b is a


def test_controller_negative_dt_raises_and_keeps_state():
    """Dt < 0 raises FuzzyError; the state is unchanged, reset() recovers."""
    c = Controller()
    c.step(1.0, 0.1, 0.0, P0, P0)
    last = c.last_output
    with pytest.raises(FuzzyError, match=r"time went backwards: t_s=0\.5 < previous t_s=1\.0"):
        c.step(0.5, 0.1, 0.0, P0, P0)
    assert c.last_output is last
    c.reset()
    assert c.last_output is None
    c.step(0.5, 0.1, 0.0, P0, P0)


def test_controller_rejects_non_finite_inputs():
    """NaN or inf inputs raise FuzzyError naming them."""
    with pytest.raises(FuzzyError, match=r"non-finite controller input .*y=nan"):
        Controller().step(0.0, 0.1, float('nan'), P0, P0)
    with pytest.raises(FuzzyError, match=r"is not a ControllerConfig"):
        Controller('x')  # type: ignore[arg-type]


def test_controller_pid_antiwindup_bounds_integrator():
    """Under sustained saturation back-calculation keeps w bounded; 'none' winds up."""
    base = ControllerConfig(controller_type='pid', kp=1.0, kd=0.0, ka=1.0, ki=50.0, kt=50.0)
    n = 2000
    aw = Controller(base)
    run(aw, [1.0] * n, [0.0] * n)  # e = 1 m: P part 1 V, integral drives far past 10 V
    nw = Controller(base.replace(antiwindup_strategy='none'))
    run(nw, [1.0] * n, [0.0] * n)
    # steady state of back-calculation: cmd_unsat - u_max = Ka Ki e / kt = 1 V
    assert aw.last_output.cmd_unsat == pytest.approx(11.0, abs=0.05)
    assert aw.integral < 11.0
    assert nw.integral == pytest.approx(50.0 * (n - 1) * DT, rel=1e-9)


def test_controller_pid_antiwindup_recovers_quickly():
    """After saturation ends, the anti-windup PID leaves saturation sooner."""
    base = ControllerConfig(controller_type='pid', kp=1.0, kd=0.0, ka=1.0, ki=50.0, kt=50.0)
    r = [1.0] * 1000 + [-0.2] * 1000
    y = [0.0] * 2000
    aw = run(Controller(base), r, y)
    nw = run(Controller(base.replace(antiwindup_strategy='none')), r, y)
    t_aw = next(k for k in range(1000, 2000) if aw[k].command < 10.0)
    t_nw = next((k for k in range(1000, 2000) if nw[k].command < 10.0), 2000)
    assert t_aw - 1000 < 5 < t_nw - 1000


#: A saturating PD (ki = 0): 17.5 V/m, 0.169 V s/m, output limited to +-1 V.
SAT_PD = ControllerConfig(controller_type='pid', kp=17.5, kd=0.169, ka=1.0, ki=0.0, kt=100.0,
                          u_min=-1.0, u_max=1.0)


def _sat_pd_inputs(n=600):
    """A 0.1 m setpoint and a position creeping towards it: saturated, then not."""
    r = np.full(n, 0.1)
    y = 0.1 * (1.0 - np.exp(-np.arange(n) * DT / 0.15))
    return r, y


def test_controller_pid_ki_zero_has_no_integral_state():
    """Ki = 0 (a PD): back-calculation has nothing to act on, the integral stays exactly 0
    through saturation and the outputs equal antiwindup_strategy='none' bit for bit."""
    r, y = _sat_pd_inputs()
    aw, nw = Controller(SAT_PD), Controller(SAT_PD.replace(antiwindup_strategy='none'))
    out_aw, out_nw = [], []
    for k in range(len(y)):
        out_aw.append(aw.step(k * DT, r[k], y[k], P0, P0))
        out_nw.append(nw.step(k * DT, r[k], y[k], P0, P0))
        assert aw.integral == 0.0, k
    assert sum(o.saturated for o in out_aw) > 50 and not out_aw[-1].saturated
    assert out_aw == out_nw
    # the unsaturated command is the PD law itself: Ka (Kp e + Kd de), no hidden offset
    last = out_aw[-1]
    assert last.cmd_unsat == 1.0 * (17.5 * last.error + 0.169 * last.error_rate)


def test_controller_batch_pid_ki_zero_has_no_integral_state():
    """The reference batch engine: the saturated PD keeps integral 0 and equals 'none'."""
    r, y = _sat_pd_inputs()
    cfgs = [SAT_PD, SAT_PD.replace(antiwindup_strategy='none'), SAT_PD.replace(ki=5.0)]
    b = BatchController(cfgs, engine='reference')
    scal = Controller(SAT_PD)
    for k in range(len(y)):
        o = b.step(k * DT, r[k], y[k], P0, P0)
        s = scal.step(k * DT, r[k], y[k], P0, P0)
        assert b.integral[0] == 0.0 and b.integral[1] == 0.0, k
        assert o.command[0] == o.command[1] == s.command, k
        assert o.cmd_unsat[0] == o.cmd_unsat[1] == s.cmd_unsat, k
    assert b.integral[2] != 0.0  # ki > 0 has an integral state (back-calculated here)


@pytest.mark.parametrize('engine', ['scalar', 'reference', 'fast'])
def test_controller_pid_switch_to_ki_zero_drops_the_integral(engine):
    """A saturated PID with ki > 0 winds w; set to ki = 0, the next step has no integral term
    (w = 0, cmd_unsat = Ka (Kp e + Kd de)), in every engine."""
    if engine == 'fast':
        pytest.importorskip('numba')
    cfg = SAT_PD.replace(ki=50.0)
    r, y = _sat_pd_inputs(100)
    if engine == 'scalar':
        c = Controller(cfg)
        for k in range(100):
            c.step(k * DT, r[k], y[k], P0, P0)
        assert c.integral != 0.0
        c.set_config(SAT_PD)
        o = c.step(100 * DT, 0.1, 0.05, P0, P0)
        w, unsat, e, d = c.integral, o.cmd_unsat, o.error, o.error_rate
    else:
        b = BatchController(cfg, n=1, engine=engine)
        for k in range(100):
            b.step(k * DT, r[k], y[k], P0, P0)
        assert b.integral[0] != 0.0
        b.set_configs([SAT_PD])
        o = b.step(100 * DT, 0.1, 0.05, P0, P0)
        w, unsat, e, d = b.integral[0], o.cmd_unsat[0], o.error[0], o.error_rate[0]
    assert w == 0.0
    assert unsat == 1.0 * (17.5 * e + 0.169 * d)


def test_controller_pid_integrates_error():
    """No saturation: w grows by dt Ka Ki e per step (backward Euler)."""
    cfg = ControllerConfig(controller_type='pid', kp=0.0, kd=0.0, ka=2.0, ki=3.0)
    c = Controller(cfg)
    run(c, [0.01] * 11, [0.0] * 11)
    assert c.integral == pytest.approx(10 * DT * 2.0 * 3.0 * 0.01)


def test_controller_pressure_feedback_zero_gain_is_paper():
    """k_pf = 0: identical outputs whatever the pressures."""
    rng = np.random.default_rng(0)
    y = np.cumsum(rng.normal(0, 1e-3, 300))
    r = np.full(300, 0.05)
    a = run(Controller(ControllerConfig()), r, y)
    b = run(Controller(ControllerConfig()), r, y, rng.uniform(1e5, 5e5, 300),
            rng.uniform(1e5, 5e5, 300))
    assert [o.command for o in a] == [o.command for o in b]
    assert all(o.pressure_term == 0.0 for o in b)


def test_controller_pressure_feedback_washes_out_constant_force():
    """A constant force step gives a pressure term that decays to 0 (washout, tau_w)."""
    cfg = ControllerConfig(k_pf=0.01, tau_w=0.02)
    n = 400
    p1 = np.full(n, P0)
    p1[10:] = P0 + 1e5  # force step A * 1 bar = 106 N
    out = run(Controller(cfg), np.zeros(n), np.zeros(n), p1, np.full(n, P0))
    assert out[9].pressure_term == 0.0
    jump = 0.01 * 10.6e-4 * 1e5
    assert out[10].pressure_term == pytest.approx(jump * 0.02 / 0.021)
    assert abs(out[-1].pressure_term) < 1e-6 * jump
    assert out[10].command == pytest.approx(-out[10].pressure_term)


@pytest.mark.parametrize('kind', ['it2', 't1', 'pid'])
def test_controller_pressure_feedback_all_types(kind):
    """The pressure term is subtracted for every controller type."""
    cfg = ControllerConfig(controller_type=kind, k_pf=0.02)
    c = Controller(cfg)
    c.step(0.0, 0.0, 0.0, P0, P0)
    o = c.step(DT, 0.0, 0.0, P0 + 1e4, P0)
    assert o.pressure_term > 0 and o.command == pytest.approx(-o.pressure_term)


def test_controller_closed_loop_converges():
    """Each type drives a simple integrating axis to the setpoint without error."""
    for kind in ('it2', 't1', 'pid'):
        out = first_order_plant(Controller(ControllerConfig(controller_type=kind)), 3000,
                                gain=0.5)
        assert out[-1][0] == pytest.approx(0.1, abs=1e-4)


def test_controller_set_config_keeps_states():
    """set_config swaps gains atomically and keeps the filter states; with_config copies."""
    c = Controller()
    run(c, [0.0] * 10, [k * 1e-3 for k in range(10)])
    d_before = c.last_output.error_rate
    c2 = c.with_config(ControllerConfig(kp=7.0))
    c.set_config(ControllerConfig(kp=7.0))
    a = c.step(10 * DT, 0.0, 0.01, P0, P0)
    b = c2.step(10 * DT, 0.0, 0.01, P0, P0)
    assert a == b
    assert a.error_rate == pytest.approx((0.002 * d_before - 1e-3) / (0.002 + DT))
    assert c.config.kp == 7.0


def random_configs(n, rng):
    """A mixed population of configs."""
    kinds = ['it2', 't1', 'pid']
    cfgs = []
    for i in range(n):
        sl = rng.uniform(0.2, 0.5, 3)
        lv = np.sort(rng.uniform(-1, 1, 5))
        cfgs.append(ControllerConfig(
            controller_type=kinds[i % 3], kp=rng.uniform(1, 30), kd=rng.uniform(0.01, 1),
            ka=rng.uniform(2, 20), ki=rng.uniform(0, 10), kt=rng.uniform(10, 2000),
            e_sigma_lower=tuple(sl), e_sigma_upper=tuple(sl + rng.uniform(0, 0.3, 3)),
            levels_lower=tuple(lv - rng.uniform(0, 0.2, 5)),
            levels_upper=tuple(lv + rng.uniform(0, 0.3, 5)),
            tau_d=rng.uniform(0, 0.01), k_pf=rng.uniform(0, 0.01),
            derivative_on='error' if i % 2 else 'measurement',
            antiwindup_strategy='none' if i % 5 == 0 else 'back_calculation'))
    return cfgs


def test_controller_batch_equals_scalar():
    """BatchController members equal scalar Controllers to 1e-12, incl. dt == 0 holds."""
    rng = np.random.default_rng(4)
    n = 24
    cfgs = random_configs(n, rng)
    batch = BatchController(cfgs)
    scal = [Controller(c) for c in cfgs]
    y = np.zeros(n)
    times = [k * DT for k in range(150)]
    times[70] = times[69]  # a repeated stamp: hold
    for k, t in enumerate(times):
        r = np.full(n, 0.1 if k > 5 else 0.0)
        p1 = P0 + 1e5 * np.sin(0.05 * k + np.arange(n))
        p2 = np.full(n, P0)
        bo = batch.step(t, r, y, p1, p2)
        so = [c.step(t, r[i], y[i], p1[i], p2[i]) for i, c in enumerate(scal)]
        for f in bo._fields:
            np.testing.assert_allclose(getattr(bo, f), [getattr(o, f) for o in so],
                                       atol=1e-12, rtol=0, err_msg=f)
        y = y + DT * 0.05 * bo.command
    np.testing.assert_allclose(batch.integral, [c.integral for c in scal], atol=1e-12)


def test_controller_batch_shared_config_and_reset_mask():
    """One config for n members; reset(mask) restarts only the masked members."""
    b = BatchController(ControllerConfig(), n=3)
    b.step(0.0, 0.1, np.zeros(3), P0, P0)
    b.step(DT, 0.1, np.array([0.01, 0.01, 0.01]), P0, P0)
    b.reset(np.array([True, False, False]))
    o = b.step(2 * DT, 0.1, np.array([0.02, 0.02, 0.02]), P0, P0)
    assert o.error_rate[0] == 0.0 and o.error_rate[1] < 0.0


def test_controller_batch_from_arrays():
    """from_arrays builds a population that differs in the given fields."""
    kp = np.array([2.0, 4.0, 8.0])
    b = BatchController.from_arrays(ControllerConfig(), 3, kp=kp,
                                    e_sigma_upper=np.full((3, 3), 0.7))
    assert [c.kp for c in b.configs] == [2.0, 4.0, 8.0]
    assert b.configs[2].e_sigma_upper == (0.7, 0.7, 0.7)
    o = b.step(0.0, 0.05, np.zeros(3), P0, P0)
    assert (np.diff(o.command) > 0).all()


def test_controller_batch_errors():
    """Bad member counts, backwards time and NaN inputs raise."""
    with pytest.raises(FuzzyError, match=r"n=None must be a positive member count"):
        BatchController(ControllerConfig())
    with pytest.raises(FuzzyError, match=r"got 2 configs for n=3"):
        BatchController([ControllerConfig()] * 2, n=3)
    with pytest.raises(FuzzyError, match=r"kp has shape \(2,\), expected \(3, \.\.\.\)"):
        BatchController.from_arrays(ControllerConfig(), 3, kp=[1.0, 2.0])
    b = BatchController(ControllerConfig(), n=2)
    b.step(1.0, 0.0, np.zeros(2), P0, P0)
    with pytest.raises(FuzzyError, match=r"time went backwards for member 0"):
        b.step(0.5, 0.0, np.zeros(2), P0, P0)
    with pytest.raises(FuzzyError, match=r"non-finite controller input"):
        b.step(2.0, np.nan, np.zeros(2), P0, P0)
    with pytest.raises(FuzzyError, match=r"got 1 configs for 2 members"):
        b.set_configs([ControllerConfig()])
