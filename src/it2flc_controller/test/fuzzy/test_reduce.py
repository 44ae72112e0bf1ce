"""Tests of the type reducers against the switch-point oracle and vertex enumeration."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from it2flc_controller.errors import FuzzyError
from it2flc_controller.fuzzy.reduce import (
    REDUCERS,
    brute_force_reduce,
    ekm_reduce,
    km_reduce,
    reduce,
    switch_reduce,
)

FAST = [km_reduce, ekm_reduce, switch_reduce]
TOL = 1e-12


def random_case(rng, b, q, per_row_z):
    """Random firings with zeros, single rules, dead rows, type-1 rows and ties."""
    fu = rng.random((b, q))
    fu[rng.random((b, q)) < 0.15] = 0.0
    fl = fu * rng.random((b, q))
    fl[rng.random((b, q)) < 0.3] = 0.0
    n = b // 10
    fu[:n] = 0.0
    fl[:n] = 0.0                                   # every rule at zero
    fl[n:2 * n] = fu[n:2 * n]                      # type-1 rows
    fu[2 * n:3 * n, 1:] = 0.0                      # a single firing rule
    fl[2 * n:3 * n, 1:] = 0.0
    fl[3 * n:4 * n] = 0.0                          # all lower firings zero
    shape = (b, q) if per_row_z else (q,)
    z = rng.normal(size=shape)
    z[..., : q // 3] = np.round(z[..., : q // 3], 1)  # ties
    w = rng.random(shape) * 0.4
    return fl, fu, z - w, z + w * rng.random(shape)


def vertex_oracle(fl, fu, zl, zu):
    """min/max over all 2^Q vertices of the firing box (independent of switch points)."""
    q = fl.shape[-1]
    best_l, best_r = np.inf, -np.inf
    for mask in itertools.product([0, 1], repeat=q):
        m = np.array(mask, bool)
        f = np.where(m, fu, fl)
        s = f.sum()
        if s > 0:
            best_l = min(best_l, f @ zl / s)
            best_r = max(best_r, f @ zu / s)
    return (0.0, 0.0) if best_l == np.inf else (best_l, best_r)


@pytest.mark.parametrize('per_row_z', [False, True])
@pytest.mark.parametrize('q', [1, 2, 5, 9])
def test_reduce_all_agree_with_oracle_batched(q, per_row_z):
    """KM, EKM and switch search equal the oracle to 1e-12 on random batches."""
    rng = np.random.default_rng(q * 7 + per_row_z)
    fl, fu, zl, zu = random_case(rng, 400, q, per_row_z)
    ol, orr = brute_force_reduce(fl, fu, zl, zu)
    assert np.isfinite(ol).all() and np.isfinite(orr).all()
    for fn in FAST:
        rl, rr = fn(fl, fu, zl, zu)
        np.testing.assert_allclose(rl, ol, rtol=0, atol=TOL, err_msg=fn.__name__)
        np.testing.assert_allclose(rr, orr, rtol=0, atol=TOL, err_msg=fn.__name__)


def test_reduce_all_agree_with_oracle_scalar():
    """Unbatched (Q,) inputs give 0-d results equal to the oracle."""
    rng = np.random.default_rng(3)
    fl, fu, zl, zu = random_case(rng, 50, 9, True)
    for i in range(50):
        ol, orr = brute_force_reduce(fl[i], fu[i], zl[i], zu[i])
        for fn in FAST:
            rl, rr = fn(fl[i], fu[i], zl[i], zu[i])
            assert rl.shape == () and abs(rl - ol) <= TOL and abs(rr - orr) <= TOL


def test_reduce_oracle_equals_vertex_enumeration():
    """The switch-point oracle equals the optimum over all 2^Q vertices (Q = 7)."""
    rng = np.random.default_rng(11)
    fl, fu, zl, zu = random_case(rng, 60, 7, True)
    for i in range(60):
        ol, orr = brute_force_reduce(fl[i], fu[i], zl[i], zu[i])
        vl, vr = vertex_oracle(fl[i], fu[i], zl[i], zu[i])
        assert abs(ol - vl) <= TOL and abs(orr - vr) <= TOL


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1), st.floats(-5, 5), st.floats(0, 1)),
                min_size=1, max_size=9))
def test_reduce_hypothesis_matches_oracle(rows):
    """Arbitrary small cases: every reducer equals the oracle."""
    a = np.array(rows)
    fl = np.minimum(a[:, 0], a[:, 1])
    fu = np.maximum(a[:, 0], a[:, 1])
    zl, zu = a[:, 2], a[:, 2] + a[:, 3]
    ol, orr = brute_force_reduce(fl, fu, zl, zu)
    for fn in FAST:
        rl, rr = fn(fl, fu, zl, zu)
        assert abs(rl - ol) <= 1e-12 * max(1.0, abs(ol)) and abs(rr - orr) <= 1e-12 * max(
            1.0, abs(orr))


def test_reduce_type1_equals_weighted_average():
    """Lower == upper firing and crisp consequents: z_l = z_r = weighted average."""
    rng = np.random.default_rng(5)
    f = rng.random((100, 9))
    z = rng.normal(size=9)
    wavg = f @ z / f.sum(axis=1)
    for fn in [*FAST, brute_force_reduce]:
        rl, rr = fn(f, f, z, z)
        np.testing.assert_allclose(rl, wavg, atol=TOL)
        np.testing.assert_allclose(rr, wavg, atol=TOL)


def test_reduce_all_zero_firing_gives_zero():
    """No rule fires: (0, 0), no NaN, for every reducer."""
    z = np.array([-1.0, 0.5, 2.0])
    for fn in REDUCERS.values():
        rl, rr = fn(np.zeros((4, 3)), np.zeros((4, 3)), z, z + 0.1)
        np.testing.assert_array_equal(rl, 0.0)
        np.testing.assert_array_equal(rr, 0.0)


def test_reduce_single_rule_gives_its_consequent():
    """One firing rule (others zero): [z_l, z_r] is its consequent interval."""
    fl = np.array([0.0, 0.0, 0.0])
    fu = np.array([0.0, 0.7, 0.0])
    for fn in REDUCERS.values():
        rl, rr = fn(fl, fu, [-1.0, 0.2, 1.0], [-0.9, 0.4, 1.1])
        assert rl == pytest.approx(0.2, abs=TOL) and rr == pytest.approx(0.4, abs=TOL)


def test_reduce_unsorted_consequents_match_sorted():
    """Permuting rules (firings and consequents together) does not change the result."""
    rng = np.random.default_rng(8)
    fl, fu, zl, zu = random_case(rng, 200, 9, False)
    p = rng.permutation(9)
    for fn in REDUCERS.values():
        a = fn(fl, fu, zl, zu)
        b = fn(fl[:, p], fu[:, p], zl[p], zu[p])
        np.testing.assert_allclose(a[0], b[0], atol=TOL)
        np.testing.assert_allclose(a[1], b[1], atol=TOL)


def test_reduce_common_width_shifts_ends_not_midpoint():
    """Widening every consequent by d moves z_l by -d and z_r by +d (DESIGN §3)."""
    rng = np.random.default_rng(9)
    fl, fu, zl, zu = random_case(rng, 100, 9, False)
    fu[:10] = 1.0  # keep rows alive
    base = switch_reduce(fl, fu, zl, zu)
    wide = switch_reduce(fl, fu, zl - 0.3, zu + 0.3)
    np.testing.assert_allclose(wide[0], base[0] - 0.3, atol=TOL)
    np.testing.assert_allclose(wide[1], base[1] + 0.3, atol=TOL)


def test_reduce_paper_swap_gives_inner_bounds():
    """The paper's eq 18 assignment (lower firing on small consequents) is not the minimum."""
    fl = np.array([0.2, 0.2])
    fu = np.array([1.0, 1.0])
    z = np.array([-1.0, 1.0])
    zl, zr = switch_reduce(fl, fu, z, z)
    assert zl == pytest.approx((1.0 * -1 + 0.2 * 1) / 1.2)
    swapped = (0.2 * -1 + 1.0 * 1) / 1.2
    assert zl < swapped and zr == pytest.approx(-zl)


def test_reduce_rejects_lower_above_upper_firing():
    """f_lower > f_upper raises, naming the values."""
    with pytest.raises(FuzzyError, match=r"f_lower=0\.5 above f_upper=0\.4"):
        switch_reduce([0.5], [0.4], [0.0], [0.0])


def test_reduce_rejects_bad_consequents_and_shapes():
    """Inverted consequents, NaN, negative firings and shape mismatches raise."""
    with pytest.raises(FuzzyError, match=r"z_lower=1\.0 above z_upper=0\.0"):
        km_reduce([0.1], [0.4], [1.0], [0.0])
    with pytest.raises(FuzzyError, match=r"must be finite"):
        ekm_reduce([np.nan], [0.4], [0.0], [0.0])
    with pytest.raises(FuzzyError, match=r"consequents must be finite"):
        ekm_reduce([0.1], [0.4], [np.inf], [np.inf])
    with pytest.raises(FuzzyError, match=r"is negative"):
        brute_force_reduce([-0.1], [0.4], [0.0], [0.0])
    with pytest.raises(FuzzyError, match=r"must be equal"):
        switch_reduce([0.1, 0.2], [0.4], [0.0], [0.0])
    with pytest.raises(FuzzyError, match=r"end in Q=2"):
        switch_reduce([0.1, 0.2], [0.4, 0.5], [0.0], [0.0])


def test_reduce_dispatch_unknown_method():
    """reduce() names the unknown method."""
    with pytest.raises(FuzzyError, match=r"unknown type reducer 'foo'"):
        reduce('foo', [0.1], [0.2], [0.0], [0.0])
    assert reduce('ekm', [0.1], [0.2], [0.5], [0.5])[0] == pytest.approx(0.5)


def test_reduce_extreme_dynamic_range_matches_oracle():
    """Firings spanning 1e-300..1 (round-off fixed points of KM) still match the oracle."""
    for seed in range(12):
        rng = np.random.default_rng(seed)
        q = int(rng.integers(2, 10))
        scale = 10.0 ** rng.integers(-300, 1, (300, q))
        fu = rng.random((300, q)) * scale * (rng.random((300, q)) > 0.2)
        fl = fu * rng.random((300, q)) * (rng.random((300, q)) > 0.3)
        z = np.round(rng.normal(size=(300, q)) * 3, int(rng.integers(0, 3)))
        zu = z + rng.random((300, q)) * (rng.random((300, q)) > 0.5)
        ol, orr = brute_force_reduce(fl, fu, z, zu)
        for fn in FAST:
            rl, rr = fn(fl, fu, z, zu)
            np.testing.assert_allclose(rl, ol, rtol=1e-12, atol=1e-12, err_msg=fn.__name__)
            np.testing.assert_allclose(rr, orr, rtol=1e-12, atol=1e-12, err_msg=fn.__name__)


def test_reduce_rejects_non_broadcastable_consequents():
    """Per-evaluation consequents that do not broadcast to the firing shape raise."""
    with pytest.raises(FuzzyError, match=r"does not broadcast to firing shape \(4, 3\)"):
        switch_reduce(np.zeros((4, 3)), np.ones((4, 3)), np.zeros((2, 3)), np.ones((2, 3)))
