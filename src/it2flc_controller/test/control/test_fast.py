"""Tests of the compiled engine: BatchController(engine='fast') equals engine='reference'."""

import numpy as np
import pytest

from it2flc_controller import BatchController, BatchOutput, ControllerConfig
from it2flc_controller.errors import FuzzyError

pytest.importorskip('numba')

P0 = 3.7e5
DT = 1e-3
#: Relative tolerance of the equality: the engines differ only in exp rounding.
RTOL = 1e-12


def mixed_configs(n, rng):
    """Heterogeneous members: every type, both derivative sources, anti-windup on/off,
    pressure feedback on/off, random sets, levels and gains (some saturating)."""
    kinds = ('it2', 't1', 'pid')
    cfgs = []
    for i in range(n):
        sl = rng.uniform(0.2, 0.5, 3)
        lv = np.sort(rng.uniform(-1, 1, 5))
        cfgs.append(ControllerConfig(
            controller_type=kinds[i % 3], kp=rng.uniform(1, 60), kd=rng.uniform(0.01, 1),
            # every fourth member is a PD (ki = 0: no integral state, also saturated)
            ka=rng.uniform(2, 40), ki=(0.0 if i % 4 == 2 else 1.0) * rng.uniform(0, 50),
            kt=rng.uniform(10, 2000),
            e_centers=tuple(np.sort(rng.uniform(-1, 1, 3)) + (-0.01, 0.0, 0.01)),
            e_sigma_lower=tuple(sl), e_sigma_upper=tuple(sl + rng.uniform(0, 0.3, 3)),
            de_sigma_lower=tuple(sl[::-1]), de_sigma_upper=tuple(sl[::-1] + 0.1),
            levels_lower=tuple(lv - rng.uniform(0, 0.2, 5)),
            levels_upper=tuple(lv + rng.uniform(0, 0.3, 5)),
            universe_min=-rng.uniform(0.5, 2), universe_max=rng.uniform(0.5, 2),
            tau_d=rng.uniform(0, 0.01) if i % 4 else 0.0,
            k_pf=rng.uniform(0, 0.02) if i % 2 else 0.0, tau_w=rng.uniform(0.01, 0.2),
            u_min=-rng.uniform(3, 10), u_max=rng.uniform(3, 10),
            derivative_on='error' if (i // 3) % 2 else 'measurement',
            antiwindup_strategy='none' if (i // 6) % 2 else 'back_calculation'))
    return cfgs


def assert_outputs_equal(fast, ref, k=None):
    """Every BatchOutput field equal to RTOL (NaN where the reference has NaN)."""
    assert isinstance(fast, BatchOutput)
    np.testing.assert_array_equal(fast.saturated, ref.saturated, err_msg=f'saturated, k={k}')
    assert fast.saturated.dtype == np.bool_
    for f in fast._fields:
        if f == 'saturated':
            continue
        a, b = getattr(fast, f), getattr(ref, f)
        assert a.shape == b.shape and a.dtype == np.float64
        np.testing.assert_allclose(a, b, rtol=RTOL, atol=1e-300, err_msg=f'{f}, k={k}')


def drive(batches, n_steps, rng, hold_prob=0.0):
    """Step every controller in ``batches`` on the same random sequence; yield the outputs.

    Times advance by random periods per member (with ``hold_prob`` a member repeats its
    stamp: dt == 0); setpoints jump at random; positions follow a crude integrating plant
    driven by the first controller's command; pressures are random.
    """
    b = batches[0].n
    t = np.zeros(b)
    y = rng.uniform(-0.05, 0.05, b)
    r = np.zeros(b)
    for k in range(n_steps):
        if k:
            t = t + np.where(rng.random(b) < hold_prob, 0.0, rng.uniform(0.2, 3.0, b) * DT)
        jump = rng.random(b) < 0.02
        r = np.where(jump, rng.uniform(-0.2, 0.2, b), r)
        p1 = P0 + rng.uniform(-2e5, 2e5, b)
        p2 = P0 + rng.uniform(-2e5, 2e5, b)
        outs = [bc.step(t, r, y, p1, p2) for bc in batches]
        yield k, outs
        y = y + DT * 0.02 * outs[0].command + rng.normal(0, 1e-5, b)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_fast_equals_reference_random_sequences(seed):
    """Commands and every other output equal the reference to 1e-12 relative, integrals too."""
    rng = np.random.default_rng(seed)
    cfgs = mixed_configs(36, rng)
    fast = BatchController(cfgs, engine='fast')
    ref = BatchController(cfgs, engine='reference')
    assert (fast.engine, ref.engine) == ('fast', 'reference')
    n_sat = 0
    for k, (fo, ro) in drive([fast, ref], 400, rng):
        assert_outputs_equal(fo, ro, k)
        n_sat += int(ro.saturated.sum())
    np.testing.assert_allclose(fast.integral, ref.integral, rtol=RTOL, atol=1e-300)
    assert n_sat > 0  # the saturated branch (and the anti-windup) was exercised


def test_fast_equals_reference_per_member_holds():
    """Dt == 0 for some members holds their last output and state, as the reference does."""
    rng = np.random.default_rng(5)
    cfgs = mixed_configs(24, rng)
    fast = BatchController(cfgs, engine='fast')
    ref = BatchController(cfgs, engine='reference')
    for k, (fo, ro) in drive([fast, ref], 300, rng, hold_prob=0.2):
        assert_outputs_equal(fo, ro, k)


def test_fast_saturated_pd_has_no_integral_state():
    """Ki = 0 (a PD) with back-calculation, through saturation: the compiled engine keeps
    the integral exactly 0, equals antiwindup 'none' bit for bit and equals the reference."""
    pd = ControllerConfig(controller_type='pid', kp=17.5, kd=0.169, ka=1.0, ki=0.0,
                          u_min=-1.0, u_max=1.0)
    cfgs = [pd, pd.replace(antiwindup_strategy='none'), pd.replace(ki=5.0)]
    fast = BatchController(cfgs, engine='fast')
    ref = BatchController(cfgs, engine='reference')
    n_sat = 0
    for k in range(600):
        y = 0.1 * (1.0 - np.exp(-k * DT / 0.15))
        fo = fast.step(k * DT, 0.1, y, P0, P0)
        ro = ref.step(k * DT, 0.1, y, P0, P0)
        assert_outputs_equal(fo, ro, k)
        assert fast.integral[0] == 0.0 and fast.integral[1] == 0.0, k
        assert fo.command[0] == fo.command[1] and fo.cmd_unsat[0] == fo.cmd_unsat[1], k
        n_sat += int(fo.saturated[0])
    assert n_sat > 50 and not fo.saturated[0]
    assert fast.integral[2] != 0.0  # ki > 0 has an integral state
    np.testing.assert_allclose(fast.integral, ref.integral, rtol=RTOL, atol=1e-300)


def test_fast_hold_returns_last_output_unchanged():
    """A repeated stamp returns the previous output and changes no state."""
    fast = BatchController(ControllerConfig(controller_type='pid', ki=30.0), n=2,
                           engine='fast')
    a = fast.step(0.0, 0.1, 0.0, P0, P0)
    b = fast.step(DT, 0.1, np.array([0.01, 0.02]), P0, P0)
    w = fast.integral
    c = fast.step(np.array([DT, 2 * DT]), 0.5, np.array([0.3, 0.03]), P0 + 1e5, P0)
    for f in b._fields:
        np.testing.assert_array_equal(getattr(c, f)[0], getattr(b, f)[0], err_msg=f)
    assert c.error[1] != b.error[1]
    assert fast.integral[0] == w[0]
    assert a.command is not b.command  # fresh arrays each step


@pytest.mark.parametrize('kind', ['it2', 't1', 'pid'])
def test_fast_equals_reference_each_type_shared_config(kind):
    """One config shared by n members, scalar broadcast inputs, k_pf > 0."""
    cfg = ControllerConfig(controller_type=kind, ki=10.0, k_pf=0.01, kp=12.0, ka=20.0)
    fast = BatchController(cfg, n=5, engine='fast')
    ref = BatchController(cfg, n=5, engine='reference')
    y = np.linspace(-0.01, 0.01, 5)
    for k in range(200):
        p1 = P0 + 1e5 * np.sin(0.1 * k)
        fo = fast.step(k * DT, 0.1, y, p1, P0)
        ro = ref.step(k * DT, 0.1, y, p1, P0)
        assert_outputs_equal(fo, ro, k)
        y = y + DT * 0.03 * ro.command
    if kind == 'pid':
        assert np.isnan(fo.z_lower).all() and np.isnan(fo.z_upper).all()
    else:
        assert np.isfinite(fo.z_lower).all()


def test_fast_equals_reference_after_reset_mask_and_set_configs():
    """reset(mask) restarts the masked members; set_configs keeps the states (both engines)."""
    rng = np.random.default_rng(7)
    cfgs = mixed_configs(12, rng)
    fast = BatchController(cfgs, engine='fast')
    ref = BatchController(cfgs, engine='reference')
    gen = drive([fast, ref], 250, rng)
    for k, (fo, ro) in gen:
        assert_outputs_equal(fo, ro, k)
        if k == 80:
            mask = rng.random(12) < 0.5
            fast.reset(mask)
            ref.reset(mask)
        if k == 150:
            new = mixed_configs(12, np.random.default_rng(8))
            fast.set_configs(new)
            ref.set_configs(new)
        if k == 200:
            fast.reset()
            ref.reset()
    np.testing.assert_allclose(fast.integral, ref.integral, rtol=RTOL, atol=1e-300)


def test_fast_reset_mask_restarts_only_masked_members():
    """A reset member has no rate on its next step; the others keep theirs."""
    b = BatchController(ControllerConfig(), n=3, engine='fast')
    b.step(0.0, 0.1, np.zeros(3), P0, P0)
    b.step(DT, 0.1, np.full(3, 0.01), P0, P0)
    b.reset(np.array([True, False, False]))
    o = b.step(2 * DT, 0.1, np.full(3, 0.02), P0, P0)
    assert o.error_rate[0] == 0.0 and o.error_rate[1] < 0.0


def test_fast_errors_change_nothing():
    """Backwards time names the member, non-finite and unbroadcastable inputs raise; after an
    error the next step equals the reference that never saw it."""
    cfgs = [ControllerConfig(), ControllerConfig(controller_type='pid', ki=5.0)]
    fast = BatchController(cfgs, engine='fast')
    ref = BatchController(cfgs, engine='reference')
    for bc in (fast, ref):
        bc.step(0.0, 0.1, np.zeros(2), P0, P0)
        bc.step(1.0, 0.1, np.array([0.01, 0.02]), P0, P0)
    with pytest.raises(FuzzyError, match=r'time went backwards for member 1: t_s=0\.5 < '
                                         r'previous 1\.0'):
        fast.step(np.array([1.5, 0.5]), 0.1, np.zeros(2), P0, P0)
    with pytest.raises(FuzzyError, match=r'non-finite controller input'):
        fast.step(2.0, 0.1, np.array([0.0, np.inf]), P0, P0)
    with pytest.raises(FuzzyError, match=r'non-finite controller input'):
        fast.step(np.array([0.5, 2.0]), 0.1, 0.0, np.nan, P0)  # non-finite wins over time
    with pytest.raises(FuzzyError, match=r'do not broadcast to \(2,\)'):
        fast.step(2.0, np.zeros(3), 0.0, P0, P0)
    assert_outputs_equal(fast.step(2.0, 0.1, np.array([0.03, 0.01]), P0, 3e5),
                         ref.step(2.0, 0.1, np.array([0.03, 0.01]), P0, 3e5))


def test_fast_engine_selection():
    """'auto' picks the compiled engine when numba imports; unknown engines raise."""
    assert BatchController(ControllerConfig(), n=2).engine == 'fast'
    assert BatchController.from_arrays(ControllerConfig(), 2, kp=[1.0, 2.0],
                                       engine='reference').engine == 'reference'
    with pytest.raises(FuzzyError, match=r"engine='gpu' is not one of"):
        BatchController(ControllerConfig(), n=2, engine='gpu')
    with pytest.raises(FuzzyError, match=r"config=1 is not a ControllerConfig"):
        BatchController([ControllerConfig(), 1], engine='fast')  # type: ignore[list-item]
