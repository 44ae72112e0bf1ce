"""Tests of the five-level fast path: the scalar kernel (as Python and compiled by numba) and
the numpy reference agree with each other and with the nine-rule oracle."""

import numpy as np
import pytest

from it2flc_controller.fuzzy.compiled import (
    LEVEL_TABLE_ROWS,
    compiled_eval,
    compiled_eval_batch,
    evaluate_levels,
    level_table,
    stack_compiled,
)
from it2flc_controller.fuzzy.reduce import brute_force_reduce
from it2flc_controller.fuzzy.rules import IT2FLS
from it2flc_controller.fuzzy.sets import GaussianUncertainStd
from it2flc_controller.fuzzy.switch import switch_extreme


def random_system(rng):
    """Random sets (narrow ones give zero lower firings far out) and unsorted levels."""
    def sets():
        centres = np.sort(rng.uniform(-1, 1, 3)) + (-0.01, 0.0, 0.01)
        lower = rng.uniform(0.02, 0.5, 3)
        return [GaussianUncertainStd(c, a, a + b)
                for c, a, b in zip(centres, lower, rng.uniform(0, 0.4, 3))]
    lo = rng.uniform(-1, 1, 5)
    return IT2FLS(sets(), sets(), tuple(lo), tuple(lo + rng.uniform(0, 0.5, 5)),
                  reducer='brute_force')


def test_compiled_level_table_layout():
    """The flat table holds the compiled constants in the documented row order."""
    comp = random_system(np.random.default_rng(0)).compile()
    table = level_table(comp)
    assert len(table) == LEVEL_TABLE_ROWS
    assert table[:3] == comp.x1_centers and table[18:23] == comp.levels_lower_ascending
    assert table[23:] == comp.levels_upper_descending


def test_compiled_engines_agree_with_nine_rule_oracle():
    """Python kernel, numba kernel and numpy batch equal the brute-force oracle to 1e-12."""
    numba_fast = pytest.importorskip('it2flc_controller.control.fast')
    rng = np.random.default_rng(3)
    systems = [random_system(rng) for _ in range(40)]
    comps = [s.compile() for s in systems]
    x1 = rng.uniform(-1.5, 1.5, (40, 25))
    x2 = rng.uniform(-1.5, 1.5, (40, 25))
    tables = np.array([level_table(c) for c in comps])
    orders_lower = np.array([c.order_lower for c in comps], dtype=np.intp)
    orders_upper = np.array([c.order_upper for c in comps], dtype=np.intp)
    work_lower, work_upper = np.empty(5), np.empty(5)
    for k in range(x1.shape[1]):
        oracle = np.array([s(a, b) for s, a, b in zip(systems, x1[:, k], x2[:, k])])
        python = np.array([compiled_eval(c, a, b) for c, a, b in zip(comps, x1[:, k], x2[:, k])])
        compiled = np.array([numba_fast._evaluate_levels(tables, i, orders_lower, orders_upper,
                                                         x1[i, k], x2[i, k], work_lower,
                                                         work_upper) for i in range(40)])
        batch = np.stack(compiled_eval_batch(stack_compiled(comps), x1[:, k], x2[:, k]), axis=1)
        np.testing.assert_allclose(python, oracle, atol=1e-12)
        np.testing.assert_allclose(compiled, python, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(batch, python, rtol=1e-14, atol=1e-15)


def test_compiled_kernel_takes_any_member_of_a_stack():
    """evaluate_levels reads only row ``member`` of the stacked tables and orders."""
    rng = np.random.default_rng(5)
    comps = [random_system(rng).compile() for _ in range(3)]
    tables = tuple(level_table(c) for c in comps)
    lower = tuple(c.order_lower for c in comps)
    upper = tuple(c.order_upper for c in comps)
    for i, c in enumerate(comps):
        assert evaluate_levels(tables, i, lower, upper, 0.3, -0.2, [0.0] * 5, [0.0] * 5) == (
            compiled_eval(c, 0.3, -0.2))


def test_switch_extreme_equals_the_brute_force_oracle():
    """The numpy search equals every switch point summed from scratch (brute_force_reduce),
    with zero lower firings, for z_l (ascending walk) and z_r (descending walk)."""
    rng = np.random.default_rng(7)
    for q in (1, 2, 5, 9, 20):
        fl = rng.uniform(0, 1, (300, q)) * (rng.uniform(size=(300, q)) > 0.3)
        fu = fl + rng.uniform(0, 1, (300, q))
        y = np.sort(rng.uniform(-1, 1, (300, q)), axis=1)
        z_l, z_r = brute_force_reduce(fl, fu, y, y)
        np.testing.assert_allclose(switch_extreme(fl, fu, y, minimum=True), z_l, atol=1e-12)
        np.testing.assert_allclose(switch_extreme(fl[:, ::-1], fu[:, ::-1], y[:, ::-1],
                                                  minimum=False), z_r, atol=1e-12)


def test_switch_extreme_no_positive_denominator_is_infinite():
    """All firings zero: +inf for the minimum, -inf for the maximum (callers map it to 0)."""
    zero = np.zeros((2, 4))
    y = np.tile(np.linspace(-1, 1, 4), (2, 1))
    assert (switch_extreme(zero, zero, y, minimum=True) == np.inf).all()
    assert (switch_extreme(zero, zero, y, minimum=False) == -np.inf).all()
