"""Tests of the rule base, firing intervals and the IT2 TSK evaluator."""

import numpy as np
import pytest

from it2flc_controller import ControllerConfig, control_surface, fls_from_config
from it2flc_controller.errors import FuzzyError
from it2flc_controller.fuzzy.compiled import compiled_eval, compiled_eval_batch, stack_compiled
from it2flc_controller.fuzzy.reduce import REDUCERS, brute_force_reduce
from it2flc_controller.fuzzy.rules import IT2FLS, RULE_LEVEL, firing_intervals
from it2flc_controller.fuzzy.sets import GaussianUncertainMean, GaussianUncertainStd

LEVELS = (-1.0, -0.5, 0.0, 0.5, 1.0)


def make_fls(reducer='switch', lo=LEVELS, up=LEVELS):
    """An asymmetric IT2 system with uneven footprints."""
    s1 = [GaussianUncertainStd(-1.0, 0.35, 0.6), GaussianUncertainStd(0.0, 0.3, 0.5),
          GaussianUncertainStd(1.0, 0.45, 0.7)]
    s2 = [GaussianUncertainStd(-0.8, 0.4, 0.4), GaussianUncertainStd(0.1, 0.2, 0.6),
          GaussianUncertainStd(0.9, 0.5, 0.55)]
    return IT2FLS(s1, s2, lo, up, reducer=reducer)


def test_fls_rule_table_matches_table2():
    """Rule (i, j) fires level L_{i+j+1}."""
    assert RULE_LEVEL == ((0, 1, 2), (1, 2, 3), (2, 3, 4))
    fls = make_fls(lo=(1, 2, 3, 4, 5), up=(1, 2, 3, 4, 5))
    zl, _ = fls.consequents()
    np.testing.assert_array_equal(zl, [1, 2, 3, 2, 3, 4, 3, 4, 5])


def test_fls_firing_is_product_of_grades():
    """Eqs 14-15: f_q = mu1_i * mu2_j for lower and upper grades."""
    fls = make_fls()
    m1l, m1u, m2l, m2u = fls.memberships(0.3, -0.2)
    fl, fu = fls.firing(0.3, -0.2)
    assert fl[3 * 2 + 1] == pytest.approx(m1l[2] * m2l[1])
    assert fu[3 * 0 + 2] == pytest.approx(m1u[0] * m2u[2])
    assert (fl <= fu).all()
    f2l, f2u = firing_intervals(np.ones((4, 3)), np.ones((4, 3)), np.ones((4, 3)),
                                np.ones((4, 3)))
    assert f2l.shape == (4, 9)


def test_fls_reducers_agree_on_grid():
    """All reducers give the same [z_l, z_r] on an input grid."""
    x1, x2 = np.meshgrid(np.linspace(-1.2, 1.2, 31), np.linspace(-1.2, 1.2, 29))
    ref = make_fls('brute_force')(x1, x2)
    for name in REDUCERS:
        out = make_fls(name)(x1, x2)
        np.testing.assert_allclose(out[0], ref[0], atol=1e-12)
        np.testing.assert_allclose(out[1], ref[1], atol=1e-12)


def test_fls_scalar_returns_floats_and_equals_batch():
    """Scalar call gives floats equal to the batched evaluation."""
    fls = make_fls()
    zl, zr = fls(0.2, -0.4)
    assert isinstance(zl, float) and zl <= zr
    bl, br = fls(np.array([0.2, 0.0]), np.array([-0.4, 0.0]))
    assert bl[0] == pytest.approx(zl, abs=1e-15) and br[0] == pytest.approx(zr, abs=1e-15)


def test_fls_compiled_equals_general_nine_rules():
    """Merged five-level fast path equals the nine-rule oracle to 1e-12 (scalar and batch)."""
    lo = (-1.2, -0.5, -0.1, 0.4, 0.9)
    up = (-1.0, -0.3, 0.2, 0.45, 1.3)
    fls = make_fls('brute_force', lo, up)
    comp = fls.compile()
    rng = np.random.default_rng(2)
    x1 = rng.uniform(-1.5, 1.5, 500)
    x2 = rng.uniform(-1.5, 1.5, 500)
    ref = fls(x1, x2)
    sc = np.array([compiled_eval(comp, a, b) for a, b in zip(x1, x2)])
    np.testing.assert_allclose(sc[:, 0], ref[0], atol=1e-12)
    np.testing.assert_allclose(sc[:, 1], ref[1], atol=1e-12)
    bl, br = compiled_eval_batch(stack_compiled([comp] * 500), x1, x2)
    np.testing.assert_allclose(bl, sc[:, 0], atol=1e-12)
    np.testing.assert_allclose(br, sc[:, 1], atol=1e-12)


def test_fls_unsorted_levels_handled():
    """Levels out of order give the nine-rule oracle result in the fast path too."""
    lo = (0.5, -1.0, 0.2, -0.3, 1.0)
    up = (0.6, -0.2, 0.25, 0.9, 1.0)
    fls = make_fls('brute_force', lo, up)
    comp = fls.compile()
    for a, b in [(0.1, 0.9), (-0.7, 0.3), (1.0, -1.0)]:
        ref = fls(a, b)
        assert compiled_eval(comp, a, b) == pytest.approx(ref, abs=1e-12)


def test_fls_type1_equals_weighted_average():
    """Zero footprint: z_l = z_r = the type-1 TSK weighted average."""
    s = [GaussianUncertainStd(c, 0.5, 0.5) for c in (-1.0, 0.0, 1.0)]
    fls = IT2FLS(s, s, LEVELS, LEVELS)
    x1, x2 = 0.37, -0.61
    f, _ = fls.firing(x1, x2)
    z, _ = fls.consequents()
    zl, zr = fls(x1, x2)
    assert zl == pytest.approx(f @ z / f.sum(), abs=1e-12)
    assert zr == pytest.approx(zl, abs=1e-12)


def test_fls_zero_at_origin_with_symmetric_levels():
    """Default rule base: e = de = 0 gives output 0."""
    fls = fls_from_config(ControllerConfig())
    assert fls.output(0.0, 0.0) == pytest.approx(0.0, abs=1e-15)


def test_fls_surface_monotone_in_e_and_de():
    """Default surface is non-decreasing in e and in de (universe and beyond)."""
    for kind in ('it2', 't1'):
        cfg = ControllerConfig(controller_type=kind)
        e = np.linspace(-0.3, 0.3, 61)
        de = np.linspace(-12.0, 12.0, 61)
        u = control_surface(cfg, e, de)
        assert u.shape == (61, 61)
        assert (np.diff(u, axis=0) >= -1e-12).all()
        assert (np.diff(u, axis=1) >= -1e-12).all()
        assert u[0, 0] < 0 < u[-1, -1]
    fls = fls_from_config(ControllerConfig())
    z = control_surface(fls, np.linspace(-1, 1, 41), np.linspace(-1, 1, 41))
    assert (np.diff(z, axis=0) >= -1e-12).all() and (np.diff(z, axis=1) >= -1e-12).all()


def test_fls_common_width_does_not_change_output():
    """A common consequent width d leaves (z_l + z_r)/2 unchanged (DESIGN §3)."""
    a = make_fls()
    b = make_fls(lo=tuple(v - 0.2 for v in LEVELS), up=tuple(v + 0.2 for v in LEVELS))
    x = np.linspace(-1, 1, 21)
    np.testing.assert_allclose(a.output(x, x[::-1]), b.output(x, x[::-1]), atol=1e-12)


def test_fls_uncertain_mean_sets_supported():
    """The general evaluator accepts uncertain-mean sets; the fast path refuses them."""
    s = [GaussianUncertainMean(c - 0.1, c + 0.1, 0.4) for c in (-1.0, 0.0, 1.0)]
    fls = IT2FLS(s, s, LEVELS, LEVELS)
    zl, zr = fls(0.3, 0.2)
    assert zl < zr
    with pytest.raises(FuzzyError, match=r"not a GaussianUncertainStd"):
        fls.compile()


def test_fls_rejects_bad_definitions():
    """Wrong set count, inverted levels, wrong level count and unknown reducers raise."""
    s = [GaussianUncertainStd(c, 0.4, 0.6) for c in (-1.0, 0.0, 1.0)]
    with pytest.raises(FuzzyError, match=r"sets1=.* must be 3 IT2 sets"):
        IT2FLS(s[:2], s, LEVELS, LEVELS)
    with pytest.raises(FuzzyError, match=r"levels_lower\[2\]=0\.5 above levels_upper\[2\]=0\.0"):
        IT2FLS(s, s, (-1, -0.5, 0.5, 0.5, 1), LEVELS)
    with pytest.raises(FuzzyError, match=r"must have 5 entries"):
        IT2FLS(s, s, (1, 2), LEVELS)
    with pytest.raises(FuzzyError, match=r"unknown type reducer 'kmx'"):
        IT2FLS(s, s, LEVELS, LEVELS, reducer='kmx')
    with pytest.raises(FuzzyError, match=r"cannot stack an empty"):
        stack_compiled([])


def test_fls_surface_rejects_bad_input():
    """control_surface refuses 2-D grids and unknown systems."""
    with pytest.raises(FuzzyError, match=r"grids must be 1-D"):
        control_surface(ControllerConfig(), np.zeros((2, 2)), np.zeros(3))
    with pytest.raises(FuzzyError, match=r"neither an IT2FLS nor a ControllerConfig"):
        control_surface('x', [0.0], [0.0])  # type: ignore[arg-type]


def test_fls_oracle_on_nine_rules_matches_controller_path():
    """The nine-rule brute force on the default config equals compiled_eval."""
    fls = fls_from_config(ControllerConfig())
    comp = fls.compile()
    fl, fu = fls.firing(0.4, -0.7)
    zl_c, zu_c = fls.consequents()
    ref = brute_force_reduce(fl, fu, zl_c, zu_c)
    assert compiled_eval(comp, 0.4, -0.7) == pytest.approx((float(ref[0]), float(ref[1])),
                                                           abs=1e-12)
