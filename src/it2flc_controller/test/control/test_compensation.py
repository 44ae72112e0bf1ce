"""Friction and overlap compensation: config, analytic cases, scalar = reference = fast."""

import math

import numpy as np
import pytest

from it2flc_controller import (
    COMPENSATION_FIELDS,
    PARAM_RANGES,
    BatchController,
    Controller,
    ControllerConfig,
)
from it2flc_controller.errors import FuzzyError

P0 = 3.7e5
DT = 1e-3
A = 10.6e-4  # default piston_area_m2


def pd(**changes):
    """A PD (ka = 1, kd = 0): the normal law is exactly kp e."""
    return ControllerConfig(controller_type='pid', kp=20.0, kd=0.0, ka=1.0, **changes)


def dead_band(u, u_overlap):
    """The valve's overlap as seen on the command: no flow for |u| <= u_overlap [V]."""
    return math.copysign(max(abs(u) - u_overlap, 0.0), u)


# ------------------------------------------------------------------------------- config
def test_compensation_fields_off_by_default_and_described():
    """Every compensation field defaults to 0 and has a range with a unit and a description."""
    cfg = ControllerConfig()
    for name in COMPENSATION_FIELDS:
        assert getattr(cfg, name) == 0.0, name
        rng = PARAM_RANGES[name]
        assert rng.min == 0.0 < rng.max and rng.unit and rng.description, name
    assert set(COMPENSATION_FIELDS) <= set(cfg.to_params())


@pytest.mark.parametrize(('changes', 'match'), [
    (dict(u_overlap=-0.1), r'u_overlap=-0\.1 is outside \[0\.0, 5\.0\] V'),
    (dict(e_rest=0.5), r'e_rest=0\.5 is outside \[0\.0, 0\.1\] m'),
    (dict(kd_fine=math.nan), r'kd_fine=nan is not finite'),
    (dict(k_rest=True), r'k_rest=True is not a number'),
    (dict(u_breakaway=0.01), r'u_breakaway=0\.01 needs an in-position band e_rest > 0'),
])
def test_compensation_fields_validated(changes, match):
    """Bad values raise FuzzyError naming the field and the value."""
    with pytest.raises(FuzzyError, match=match):
        ControllerConfig(**changes)


def test_compensation_config_round_trips():
    """to_params/from_params keep the fields (ints from ROS are accepted)."""
    cfg = ControllerConfig(u_overlap=0.2, u_overlap_band=0.002, e_rest=5e-5, e_rest_hyst=2e-5,
                           k_rest=0.004, e_fine=2e-3, kd_fine=8.0, u_breakaway=0.003)
    assert ControllerConfig.from_params(cfg.to_params()) == cfg
    assert ControllerConfig(kd_fine=8).kd_fine == 8.0


# --------------------------------------------------------------------- analytic cases
@pytest.mark.parametrize('band', [0.0, 0.002, 0.05])
def test_overlap_inverse_exact_outside_the_band(band):
    """For |u| >= band the command is u + u_overlap sign(u) exactly, and the valve's dead band
    of the same width gives back u; inside the band a linear ramp through 0."""
    u_ov = 0.2
    for e in (-0.3, -0.01, -2.5e-3, 2.5e-3, 0.01, 0.3):  # kp e = -6 .. 6 V, all >= 0.05 V
        c = Controller(pd(u_overlap=u_ov, u_overlap_band=band))
        u = 20.0 * e
        out = c.step(0.0, e, 0.0, P0, P0)
        assert out.command == min(max(u + math.copysign(u_ov, u), -10.0), 10.0)
        if abs(u) + u_ov < 10.0:
            assert out.cmd_unsat == u + math.copysign(u_ov, u)
            assert dead_band(out.command, u_ov) == pytest.approx(u, abs=1e-15)
    c = Controller(pd(u_overlap=u_ov, u_overlap_band=band))
    assert c.step(0.0, 0.0, 0.0, P0, P0).command == 0.0
    if band > 0.0:
        e = 0.25 * band / 20.0  # u = band / 4
        out = Controller(pd(u_overlap=u_ov, u_overlap_band=band)).step(0.0, e, 0.0, P0, P0)
        assert out.command == pytest.approx(0.25 * band + u_ov * 0.25, rel=1e-14)


def test_overlap_inverse_zero_is_off():
    """u_overlap = 0 leaves the command unchanged bit for bit, whatever the band."""
    base, comp = Controller(pd()), Controller(pd(u_overlap_band=0.1))
    for k, e in enumerate(np.linspace(-0.02, 0.02, 41)):
        assert comp.step(k * DT, e, 0.0, P0, P0) == base.step(k * DT, e, 0.0, P0, P0)


def test_rest_zone_holds_zero_volt_with_hysteresis():
    """|e| < e_rest enters the rest zone (exactly 0 V); it is left only past
    e_rest + e_rest_hyst; from outside, the hysteresis band does not enter it."""
    e_rest, hyst = 1e-4, 5e-5
    c = Controller(pd(u_overlap=0.2, u_overlap_band=0.002, e_rest=e_rest, e_rest_hyst=hyst))
    errors = [3e-4, 1.2e-4, 0.99e-4, 0.0, -1.4e-4, 1.49e-4, 1.51e-4, 1.2e-4, -0.5e-4, -1.6e-4]
    rest = [False, False, True, True, True, True, False, False, True, False]
    for k, (e, at_rest) in enumerate(zip(errors, rest, strict=True)):
        out = c.step(k * DT, e, 0.0, P0, P0)
        assert c.at_rest is at_rest, (k, e)
        if at_rest:
            assert out.command == 0.0 and out.cmd_unsat == 0.0 and not out.saturated
        else:
            assert out.command != 0.0 and math.copysign(1.0, out.command) == math.copysign(1.0, e)
    c.reset()
    assert not c.at_rest


def test_rest_zone_hold_law_unloads_the_piston():
    """With k_rest > 0 the hold command is -k_rest A (p1 - p2), without the overlap inverse
    (so a small, noisy force leaves it inside the valve's overlap)."""
    c = Controller(pd(e_rest=1e-4, k_rest=0.01, u_overlap=0.2, u_overlap_band=0.001))
    for k, dp in enumerate((4.0e4, -4.0e4, 300.0, -300.0, 0.0)):
        out = c.step(k * DT, 0.0, 0.0, P0 + dp, P0)
        assert c.at_rest and out.command == -(0.01 * (A * dp)) and out.cmd_unsat == out.command
    assert abs(-(0.01 * (A * 4.0e4))) > 0.2 > abs(-(0.01 * (A * 300.0)))


def test_rest_zone_freezes_the_pid_integral():
    """Inside the rest zone the integral neither integrates nor tracks; outside it does."""
    c = Controller(pd(ki=50.0, e_rest=1e-4, e_rest_hyst=1e-4))
    c.step(0.0, 0.01, 0.0, P0, P0)
    c.step(DT, 0.01, 0.0, P0, P0)
    w = c.integral
    assert w > 0.0
    for k in range(2, 50):
        c.step(k * DT, 0.0, 0.5e-4 * math.sin(k), P0, P0)
        assert c.at_rest and c.integral == w
    c.step(50 * DT, 1e-3, 0.0, P0, P0)
    assert not c.at_rest and c.integral > w


def test_fine_zone_damping_and_breakaway_feed_forward():
    """kd_fine de is added only for |e| < e_fine; u_breakaway sign(e) outside the rest zone."""
    cfg = pd(e_fine=2e-3, kd_fine=5.0)
    base = Controller(pd())
    fine = Controller(cfg)
    for k, y in enumerate((0.0, 1e-5, 3e-5)):  # moving towards r = 1 mm: de > 0
        b = base.step(k * DT, 1e-3, y, P0, P0)
        f = fine.step(k * DT, 1e-3, y, P0, P0)
        assert f.command == b.command + 5.0 * b.error_rate
    far_b, far_f = Controller(pd()), Controller(cfg)
    for k, y in enumerate((0.0, 1e-5)):  # error 10 mm: outside the fine zone
        assert far_f.step(k * DT, 0.01, y, P0, P0) == far_b.step(k * DT, 0.01, y, P0, P0)
    c = Controller(pd(e_rest=1e-4, u_breakaway=0.01))
    assert c.step(0.0, 1e-3, 0.0, P0, P0).command == 20.0 * 1e-3 + 0.01
    assert c.step(DT, -1e-3, -1e-3 + 0.5e-4, P0, P0).command == 0.0  # at rest: no feed-forward
    assert c.step(2 * DT, -1e-3, 0.0, P0, P0).command == pytest.approx(-0.02 - 0.01, rel=1e-14)


def test_compensation_off_is_bit_for_bit_for_every_type():
    """Fields that cannot act (u_overlap 0, e_rest 0, e_fine 0) leave every output equal."""
    rng = np.random.default_rng(3)
    idle = dict(u_overlap_band=0.01, e_rest_hyst=1e-3, k_rest=0.1, kd_fine=3.0)
    for kind in ('it2', 't1', 'pid'):
        base = Controller(ControllerConfig(controller_type=kind, ki=5.0, k_pf=0.002))
        comp = Controller(ControllerConfig(controller_type=kind, ki=5.0, k_pf=0.002, **idle))
        y = 0.0
        for k in range(300):
            p1, p2 = P0 + rng.normal(0, 2e4), P0
            a = base.step(k * DT, 0.05, y, p1, p2)
            assert comp.step(k * DT, 0.05, y, p1, p2) == a
            y += DT * 0.3 * a.command


# ----------------------------------------------------------- equality of the engines
def compensated_configs(n, rng):
    """Every type with random compensation (some fields off), gains and integral."""
    cfgs = []
    for i in range(n):
        e_rest = 0.0 if i % 7 == 3 else rng.uniform(1e-4, 2e-3)
        cfgs.append(ControllerConfig(
            controller_type=('it2', 't1', 'pid')[i % 3], ki=rng.uniform(0, 20) if i % 2 else 0.0,
            k_pf=rng.uniform(0, 0.01) if i % 4 else 0.0,
            derivative_on='error' if i % 5 == 0 else 'measurement',
            u_overlap=0.0 if i % 6 == 1 else rng.uniform(0.0, 0.3),
            u_overlap_band=0.0 if i % 5 == 2 else rng.uniform(0.0, 0.05),
            e_rest=e_rest, e_rest_hyst=rng.uniform(0, 1e-3),
            k_rest=0.0 if i % 3 == 1 else rng.uniform(0, 0.02),
            e_fine=rng.uniform(0, 5e-3), kd_fine=0.0 if i % 4 == 2 else rng.uniform(0, 5),
            u_breakaway=0.0 if e_rest == 0.0 else rng.uniform(0, 0.01)))
    return cfgs


def drive_all(cfgs, n_steps, rng, hold_prob=0.05, log=None):
    """Scalar controllers and both engines on one random sequence (an integrating plant
    driven by the fast engine's command, setpoint jumps, noisy pressures, some dt == 0);
    ``log``, a list, gets the inputs ``(t, r, y, p1)`` of every step (``p2`` is P0)."""
    n = len(cfgs)
    fast = BatchController(cfgs, engine='fast')
    ref = BatchController(cfgs, engine='reference')
    scalar = [Controller(c) for c in cfgs]
    t = np.zeros(n)
    y = np.zeros(n)
    r = np.full(n, 5e-3)
    for k in range(n_steps):
        if k:
            t = t + np.where(rng.random(n) < hold_prob, 0.0, DT)
        r = np.where(rng.random(n) < 0.004, rng.uniform(-5e-3, 5e-3, n), r)
        p1 = P0 + rng.normal(0.0, 2e4, n)
        p2 = np.full(n, P0)
        if log is not None:
            log.append((t.copy(), r.copy(), y.copy(), p1.copy()))
        fo = fast.step(t, r, y, p1, p2)
        ro = ref.step(t, r, y, p1, p2)
        so = [c.step(t[i], r[i], y[i], p1[i], p2[i]) for i, c in enumerate(scalar)]
        yield k, fo, ro, so, (fast, ref, scalar)
        y = y + DT * 0.3 * fo.command + rng.normal(0.0, 2e-6, n)


def assert_engines_agree(cfgs, rng, reset_at: int | None = None, log=None) -> int:
    """Drive ``cfgs`` in the scalar controller and both engines (:func:`drive_all`): every
    output, the rest flags and the integrals equal to 1e-12; with ``reset_at`` a
    ``reset(mask)`` of every other member at that step in all three. Returns the number of
    rest-zone transitions (``log`` as for :func:`drive_all`)."""
    transitions = 0
    prev = np.zeros(len(cfgs), dtype=bool)
    for k, fo, ro, so, (fast, ref, scalar) in drive_all(cfgs, 1500, rng, log=log):
        for f in fo._fields:
            a, b = getattr(fo, f), getattr(ro, f)
            c = np.array([getattr(o, f) for o in so], dtype=a.dtype)
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-13, err_msg=f'{f}, k={k}')
            np.testing.assert_allclose(b, c, rtol=1e-12, atol=1e-13, err_msg=f'{f}, k={k}')
        rest = fast.at_rest
        np.testing.assert_array_equal(rest, ref.at_rest, err_msg=f'k={k}')
        np.testing.assert_array_equal(rest, [c.at_rest for c in scalar], err_msg=f'k={k}')
        transitions += int((rest != prev).sum())
        prev = rest
        if k == reset_at:  # restart every other member in all three
            mask = np.arange(len(cfgs)) % 2 == 0
            fast.reset(mask)
            ref.reset(mask)
            for i in np.flatnonzero(mask):
                scalar[i].reset()
            prev = fast.at_rest
    np.testing.assert_allclose(fast.integral, ref.integral, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(ref.integral, [c.integral for c in scalar], rtol=1e-12,
                               atol=1e-13)
    return transitions


@pytest.mark.parametrize('seed', [0, 1])
def test_compensation_scalar_reference_fast_equal(seed):
    """Every output equal to 1e-12 (scalar, numpy reference, numba), the rest flags and the
    integrals equal; the sequence enters and leaves the rest zone many times."""
    pytest.importorskip('numba')
    rng = np.random.default_rng(seed)
    assert assert_engines_agree(compensated_configs(30, rng), rng) > 50


def test_compensation_reset_mask_clears_the_rest_flag():
    """reset(mask) leaves the rest zone for the masked members only (both engines)."""
    pytest.importorskip('numba')
    cfg = pd(e_rest=1e-3)
    for engine in ('fast', 'reference'):
        b = BatchController(cfg, n=2, engine=engine)
        b.step(0.0, 0.0, np.zeros(2), P0, P0)
        assert b.at_rest.tolist() == [True, True]
        b.reset(np.array([True, False]))
        assert b.at_rest.tolist() == [False, True]


# --------------------------------------------------- hold law referred to the entry force
def test_hold_share_keeps_the_force_at_rest_zone_entry():
    """hold_share h: the hold command is -k_rest (F - h F_entry), F_entry the force of the
    step that entered the zone (0 V there for h = 1), taken again at every new entry."""
    k_rest = 0.01
    for h in (1.0, 0.5):
        c = Controller(pd(e_rest=1e-4, k_rest=k_rest, hold_share=h, u_overlap=0.2,
                          u_overlap_band=0.001))
        f_entry = A * 6.0e4  # a loaded piston reaches the target
        out = c.step(0.0, 0.0, 0.0, P0 + 6.0e4, P0)
        assert c.at_rest and out.command == -(k_rest * (f_entry - h * f_entry))
        for k, dp in enumerate((6.3e4, 5.0e4, -1.0e4, 6.0e4), start=1):
            out = c.step(k * DT, 0.0, 0.5e-4, P0 + dp, P0)
            assert c.at_rest and out.cmd_unsat == out.command
            assert out.command == -(k_rest * (A * dp - h * f_entry))
        c.step(5 * DT, 0.0, 5e-3, P0, P0)  # out of the zone
        assert not c.at_rest
        out = c.step(6 * DT, 0.0, 0.0, P0 + 2.0e4, P0)  # a new entry, a new reference
        assert c.at_rest and out.command == -(k_rest * (A * 2.0e4 - h * (A * 2.0e4)))
        out = c.step(7 * DT, 0.0, 0.0, P0 + 3.0e4, P0)
        assert out.command == -(k_rest * (A * 3.0e4 - h * (A * 2.0e4)))
    c = Controller(pd(e_rest=1e-4, k_rest=k_rest, hold_share=1.0))
    assert c.step(0.0, 0.0, 0.0, P0 + 6.0e4, P0).command == 0.0  # held, not vented


def test_hold_share_zero_or_without_hold_law_is_bit_for_bit():
    """With k_rest = 0 (0 V hold) or e_rest = 0 (no rest zone) hold_share cannot act: every
    output equal to the controller without it (every type)."""
    rng = np.random.default_rng(5)
    for kind in ('it2', 't1', 'pid'):
        comp = dict(u_overlap=0.2, u_overlap_band=0.005, e_rest=2e-3, e_rest_hyst=1e-3,
                    k_rest=0.02, e_fine=5e-3, kd_fine=2.0, u_breakaway=0.01)
        pairs = [(dict(comp, k_rest=0.0), dict(comp, k_rest=0.0, hold_share=0.7)),
                 (dict(k_rest=0.02), dict(k_rest=0.02, hold_share=1.0))]
        for a_fields, b_fields in pairs:
            a = Controller(ControllerConfig(controller_type=kind, ki=5.0, **a_fields))
            b = Controller(ControllerConfig(controller_type=kind, ki=5.0, **b_fields))
            rests = 0
            for k in range(1000):  # a position swept through the rest zone, noisy pressures
                y = 4e-3 * math.sin(2.0 * math.pi * k / 300.0)
                p1 = P0 + rng.normal(0, 2e4)
                oa = a.step(k * DT, 0.0, y, p1, P0)
                assert b.step(k * DT, 0.0, y, p1, P0) == oa
                rests += a.at_rest
            assert rests > 0 or 'e_rest' not in a_fields


@pytest.mark.parametrize('seed', [0, 1])
def test_hold_share_scalar_reference_fast_equal(seed):
    """With hold_share in [0, 1] (some members 0 or 1): every output, the rest flags and the
    integrals equal to 1e-12 in the scalar controller and both engines, over a sequence that
    enters and leaves the rest zone many times with noisy pressures and dt = 0 holds; a
    reset(mask) in between restarts the masked members alike."""
    pytest.importorskip('numba')
    rng = np.random.default_rng(10 + seed)
    cfgs = [c.replace(hold_share=(0.0, 1.0, float(rng.uniform(0.0, 1.0)))[(i // 3) % 3])
            for i, c in enumerate(compensated_configs(30, rng))]
    assert sum(c.hold_share > 0.0 and c.k_rest > 0.0 and c.e_rest > 0.0 for c in cfgs) >= 8
    assert assert_engines_agree(cfgs, rng, reset_at=700) > 50


# ------------------------------------------------------- stall ramp and braking curve
def test_stall_ramp_grows_while_stalled_and_resets():
    """Outside the rest zone and with |de| < v_stall the ramp grows by stall_rate dt per step
    towards the target (0 at the first step); it is 0 again once the piston moves, in the
    rest zone and after the error changes sign."""
    rate, v_stall = 5.0, 5e-3
    base = Controller(pd(e_rest=1e-4))
    ramp = Controller(pd(e_rest=1e-4, stall_rate=rate, v_stall=v_stall))
    for k in range(5):  # stalled 1 mm short (no dt at the first step)
        b = base.step(k * DT, 1e-3, 0.0, P0, P0)
        out = ramp.step(k * DT, 1e-3, 0.0, P0, P0)
        assert out.command == pytest.approx(b.command + k * rate * DT, rel=1e-13, abs=1e-15)
    for k in range(5, 8):  # stalled 1 mm beyond: from 0 again, towards the target (negative)
        b = base.step(k * DT, -1e-3, 0.0, P0, P0)
        out = ramp.step(k * DT, -1e-3, 0.0, P0, P0)
        want = b.command - (k - 4) * rate * DT
        assert out.command == pytest.approx(want, rel=1e-13, abs=1e-15)
    b = base.step(8 * DT, -1e-3, -3e-5, P0, P0)  # moving at 10 mm/s: no ramp
    assert abs(b.error_rate) > v_stall
    assert ramp.step(8 * DT, -1e-3, -3e-5, P0, P0).command == b.command
    c = Controller(pd(e_rest=1e-4, k_rest=0.01, stall_rate=rate, v_stall=v_stall))
    twin = Controller(pd(e_rest=1e-4, k_rest=0.01))
    n_slow = 0
    for k, y in enumerate((0.0, 0.0, 0.0, 1e-3, 1e-3, 1e-3) + (0.5e-3,) * 30):
        out, b = c.step(k * DT, 1e-3, y, P0, P0), twin.step(k * DT, 1e-3, y, P0, P0)
        if k == 2:  # stalled 1 mm short: the ramp of two steps
            assert out.command == pytest.approx(b.command + 2 * rate * DT, rel=1e-13)
        elif k in (3, 4, 5):  # at rest: the hold law alone, the ramp 0
            assert c.at_rest and out.command == b.command
        elif k > 5:  # left the zone: no ramp while moving, then a ramp from 0
            assert not c.at_rest
            n_slow = n_slow + 1 if abs(b.error_rate) < v_stall else 0
            assert out.command == pytest.approx(b.command + n_slow * rate * DT, rel=1e-13)
    assert n_slow > 5 and out.command > b.command


def test_braking_curve_acts_only_beyond_it():
    """The command is u - k_brake (v_a - sqrt(2 a_brake |e|)) sign(e) for an approach speed
    v_a above the braking curve, u below it or when moving away."""
    k_brake, a_brake = 2.0, 10.0
    for r, y0, dy, acts in ((0.03, 0.0, 1e-3, True),  # e > 0, approaching at 1 m/s
                            (-0.03, 0.0, -1e-3, True),  # e < 0, approaching at 1 m/s
                            (0.03, 0.0, 1e-4, False),  # 0.1 m/s < sqrt(2 10 0.03) = 0.77
                            (0.03, 0.0, -1e-3, False)):  # moving away
        base = Controller(pd().replace(kd=0.5))
        brake = Controller(pd(k_brake=k_brake, a_brake=a_brake).replace(kd=0.5))
        for k in range(10):  # at 21 mm the curve is 0.65 m/s
            y = y0 + k * dy
            b = base.step(k * DT, r, y, P0, P0)
            out = brake.step(k * DT, r, y, P0, P0)
        e, de = b.error, b.error_rate
        v_a = -math.copysign(1.0, e) * de
        excess = v_a - math.sqrt(2.0 * a_brake * abs(e))
        assert (excess > 0.0) == acts
        want = b.command - math.copysign(k_brake * excess, e) if acts else b.command
        assert out.command == pytest.approx(want, rel=1e-14, abs=1e-15)
        assert out.command != b.command if acts else out.command == b.command


def test_stall_ramp_and_braking_curve_off_is_bit_for_bit():
    """stall_rate = 0 (any v_stall), v_stall = 0 (any rate), k_brake = 0 (any a_brake) and
    u_fine_max = 0 leave every output equal to the law without them (every type,
    compensated)."""
    rng = np.random.default_rng(6)
    comp = dict(u_overlap=0.2, u_overlap_band=0.005, e_rest=2e-3, e_rest_hyst=1e-3,
                k_rest=0.02, hold_share=0.5, e_fine=5e-3, kd_fine=2.0, u_breakaway=0.01)
    for kind in ('it2', 't1', 'pid'):
        a = Controller(ControllerConfig(controller_type=kind, ki=5.0, **comp))
        others = [Controller(ControllerConfig(controller_type=kind, ki=5.0, **comp, **idle))
                  for idle in (dict(v_stall=0.01), dict(stall_rate=20.0), dict(a_brake=10.0),
                               dict(u_fine_max=0.0, a_brake=5.0, v_stall=0.02))]
        for k in range(1000):
            y = 4e-3 * math.sin(2.0 * math.pi * k / 300.0)
            p1 = P0 + rng.normal(0, 2e4)
            oa = a.step(k * DT, 0.0, y, p1, P0)
            for o in others:
                assert o.step(k * DT, 0.0, y, p1, P0) == oa


@pytest.mark.parametrize('seed', [0, 1])
def test_stall_ramp_and_braking_curve_scalar_reference_fast_equal(seed):
    """With the stall ramp and the braking curve (some members without): every output, the
    rest flags and the integrals equal to 1e-12 in the scalar controller and both engines,
    with dt = 0 holds and a reset(mask) in between; the ramp, the curve and the bound of the
    fine-zone damping act (a replay without each changes the command of the members with it,
    and only theirs)."""
    pytest.importorskip('numba')
    rng = np.random.default_rng(20 + seed)
    cfgs = [c.replace(stall_rate=0.0 if i % 4 == 1 else float(rng.uniform(1.0, 50.0)),
                      v_stall=float(rng.uniform(1e-3, 3e-2)),
                      k_brake=0.0 if i % 5 == 2 else float(rng.uniform(0.1, 5.0)),
                      a_brake=float(rng.uniform(0.05, 5.0)),
                      u_fine_max=0.0 if i % 3 == 0 else float(rng.uniform(1e-3, 2e-2)),
                      hold_share=float(rng.uniform(0.0, 1.0)))
            for i, c in enumerate(compensated_configs(30, rng))]
    log = []
    assert assert_engines_agree(cfgs, rng, reset_at=700, log=log) > 50
    for kind, off_fields in (('stall_rate', dict(stall_rate=0.0)),
                             ('k_brake', dict(k_brake=0.0)),
                             ('u_fine_max', dict(u_fine_max=0.0))):
        on = [Controller(c) for c in cfgs]
        off = [Controller(c.replace(**off_fields)) for c in cfgs]
        acted = np.zeros(len(cfgs), dtype=bool)
        for k, (t, r, y, p1) in enumerate(log):
            if k == 701:  # the members reset at step 700: replay without them
                break
            for i in range(len(cfgs)):
                a = on[i].step(t[i], r[i], y[i], p1[i], P0)
                acted[i] |= a.cmd_unsat != off[i].step(t[i], r[i], y[i], p1[i], P0).cmd_unsat
        has = [getattr(c, kind) > 0.0 for c in cfgs]
        assert acted.sum() >= 5 and not acted[~np.array(has)].any(), kind


def test_fine_zone_damping_bound():
    """u_fine_max bounds the term kd_fine de to +-u_fine_max; a smaller term is unchanged."""
    kd_fine, bound = 50.0, 0.1
    base = Controller(pd(e_fine=2e-3))
    fine = Controller(pd(e_fine=2e-3, kd_fine=kd_fine, u_fine_max=bound))
    clipped = []
    for k, y in enumerate((0.0, 1e-6, 2e-5, 4e-5, 4e-5, 4e-5, 4e-5)):
        b = base.step(k * DT, 1e-3, y, P0, P0)
        f = fine.step(k * DT, 1e-3, y, P0, P0)
        term = kd_fine * b.error_rate
        want = b.command + (term if abs(term) <= bound else math.copysign(bound, term))
        assert f.command == want
        clipped.append(abs(term) > bound)
    assert any(clipped) and not all(clipped[1:])
