"""Tests of ca_tuner.scoring.cost: failures are finite, robust reductions, penalties, name
mapping, margin constraints."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ca_tuner.errors import TunerError
from ca_tuner.optim.space import SearchSpace, Variable
from ca_tuner.scoring.closed_loop import simulate_scalar
from ca_tuner.scoring.cost import (
    CostWeights,
    aggregate,
    make_cost,
    resolve_variable,
    trajectory_cost,
)
from ca_tuner.scoring.margins import MarginLimits, margins_at_plants
from ca_tuner.scoring.metrics import step_metrics
from ca_tuner.scoring.profile import Profile
from it2flc_controller import DEFAULT_GAINS, ControllerConfig
from pneu_plant_sim.params import PlantParams, corners

GAINS = SearchSpace([Variable('Kp', 0.5, 50.0), Variable('Kd', 0.0, 2.0),
                     Variable('Ka', 1.0, 100.0)])
#: the shipped IT2 default gains (Kp, Kd, Ka)
DEFAULT = [DEFAULT_GAINS['it2'][k] for k in ('kp', 'kd', 'ka')]
#: A limit cycle into the end stop: no derivative action, huge gain, a 0.2 m step.
UNSTABLE = [50.0, 0.0, 100.0]
FAIL = CostWeights().failure


def _metrics(**changes: float) -> object:
    """StepMetrics of a clean 0.1 m step with some fields changed."""
    t = np.linspace(0.0, 1.0, 1001)
    m = step_metrics(t, np.full_like(t, 0.1), 0.1 * (1.0 - np.exp(-t / 0.05)), np.zeros_like(t),
                     saturated=np.zeros(t.size, dtype=bool))
    return dataclasses.replace(m, **changes)


def test_nan_and_divergence_give_finite_large_cost() -> None:
    """NaN metrics, non-finite samples, end-stop hits and divergence: finite, >= failure."""
    w = CostWeights()
    for m, kw in ((_metrics(ise_m2s=math.nan), {}), (_metrics(ise_m2s=math.inf), {}),
                  (_metrics(steady_state_error_m=math.nan), {}),
                  (_metrics(steady_state_error_m=0.08), {}),
                  (_metrics(), {'hit_stop': True}), (_metrics(), {'finite': False})):
        c, failed = trajectory_cost(m, w, run_s=1.0, **kw)  # type: ignore[arg-type]
        assert failed and math.isfinite(c) and FAIL <= c <= 2.0 * FAIL
    c, failed = trajectory_cost(_metrics(), w, run_s=1.0)  # type: ignore[arg-type]
    assert not failed and c < 1e-2


def test_unstable_and_invalid_candidates_in_a_batch() -> None:
    """A diverging and an invalid candidate cost >= failure; the others are unharmed."""
    space = SearchSpace(list(GAINS.variables) + [Variable('e_sigma_lower', 0.1, 2.0)])
    fun = make_cost(space, profile=Profile.step(0.2), t_end_s=1.0)
    x = np.array([DEFAULT + [0.4], UNSTABLE + [0.4], DEFAULT + [1.5], DEFAULT + [np.nan]])
    ev = fun.evaluate(x)
    assert np.all(np.isfinite(ev.cost))
    assert ev.cost[0] < 1e-2 and not ev.failed[0, 0]
    assert FAIL <= ev.cost[1] <= 2.0 * FAIL and ev.failed[1, 0]
    # sigma_lower 1.5 > sigma_upper 0.6 is an invalid config, a NaN row likewise
    assert ev.cost[2] == ev.cost[3] == 2.0 * FAIL and ev.configs[2] is None
    assert fun.nfev == 4


def test_worst_ge_mean_ge_min_over_corners() -> None:
    """Over the 32 corners, worst >= mean >= min of the member costs, per candidate."""
    x = np.array([DEFAULT, [8.0, 0.2, 20.0]])
    worst = make_cost(GAINS, mode='worst', t_end_s=0.6)
    mean = make_cost(GAINS, mode='mean', t_end_s=0.6)
    ev = worst.evaluate(x)
    assert ev.member_cost.shape == (2, 32) and len(worst.plant_names) == 32
    assert np.all(ev.cost == ev.member_cost.max(axis=1))
    m = mean(x)
    np.testing.assert_allclose(m, ev.member_cost.mean(axis=1), rtol=1e-12)
    assert np.all(ev.cost >= m) and np.all(m >= ev.member_cost.min(axis=1))
    assert np.all(ev.cost > m)  # the corners do differ


def test_ise_only_is_eq20_of_the_scalar_loop() -> None:
    """With no penalties the cost is the ISE of the (ROS-equivalent) scalar loop."""
    fun = make_cost(GAINS, weights=CostWeights.ise_only(), t_end_s=1.0)
    tr = simulate_scalar(ControllerConfig(), PlantParams.nominal(), Profile.step(0.1), 1.0)
    ise = step_metrics(tr.t_s, tr.setpoint_m, tr.position_m).ise_m2s
    assert fun(np.array([DEFAULT]))[0] == pytest.approx(ise, rel=1e-6)


def test_penalties_act() -> None:
    """Overshoot, saturation and steady-state error add S^2 w * measure to the ISE."""
    x = np.array([[10.0, 0.1, 80.0]])  # overshoots and saturates
    base = make_cost(GAINS, weights=CostWeights.ise_only(), t_end_s=1.0).evaluate(x)
    m = base.metrics[0][0]
    assert m is not None and m.overshoot_pct > 1.0 and m.saturation_share > 0.0
    s2 = m.step_size_m**2
    w_os = CostWeights(overshoot=1.0, overshoot_allow=0.0, saturation=0.0, sse=0.0)
    c_os = make_cost(GAINS, weights=w_os, t_end_s=1.0)(x)[0]
    assert c_os == pytest.approx(m.ise_m2s + s2 * m.overshoot_pct / 100.0, rel=1e-9)
    w_allow = dataclasses.replace(w_os, overshoot_allow=1.0)  # 100 % allowed: no penalty
    assert make_cost(GAINS, weights=w_allow, t_end_s=1.0)(x)[0] == pytest.approx(m.ise_m2s)
    w_sat = CostWeights(overshoot=0.0, saturation=0.5, sse=0.0)
    c_sat = make_cost(GAINS, weights=w_sat, t_end_s=1.0)(x)[0]
    assert c_sat == pytest.approx(m.ise_m2s + s2 * 0.5 * m.saturation_share, rel=1e-9)
    w_sse = CostWeights(overshoot=0.0, saturation=0.0, sse=2.0)
    c_sse = make_cost(GAINS, weights=w_sse, t_end_s=1.0)(x)[0]
    expect = m.ise_m2s + s2 * 2.0 * m.steady_state_error_m / abs(m.step_size_m)
    assert c_sse == pytest.approx(expect, rel=1e-9) and c_sse > m.ise_m2s


def test_resolve_variable_names() -> None:
    """Case-insensitive names, indexed tuple elements, and clear errors."""
    assert resolve_variable('Kp') == ('kp', None)
    assert resolve_variable('K_PF') == ('k_pf', None)
    assert resolve_variable('E_Sigma_Upper[1]') == ('e_sigma_upper', 1)
    assert resolve_variable('levels_lower') == ('levels_lower', None)
    with pytest.raises(TunerError, match='not a numeric ControllerConfig field'):
        resolve_variable('controller_type')
    with pytest.raises(TunerError, match='not a numeric ControllerConfig field'):
        resolve_variable('gain')
    with pytest.raises(TunerError, match='scalar field'):
        resolve_variable('kp[0]')
    with pytest.raises(TunerError, match='index 5 outside'):
        resolve_variable('e_centers[5]')


def test_config_mapping_and_duplicates() -> None:
    """Variables map onto the base config; one field set twice is refused."""
    space = SearchSpace([Variable('KA', 1.0, 50.0), Variable('de_sigma_upper[2]', 0.5, 2.0),
                         Variable('e_sigma_upper', 0.5, 2.0)])
    base = ControllerConfig(controller_type='t1', kd=0.3)
    cfg = make_cost(space, base).config_for([20.0, 1.2, 0.9])
    assert (cfg.ka, cfg.kd, cfg.controller_type) == (20.0, 0.3, 't1')
    assert cfg.de_sigma_upper == (0.6, 0.6, 1.2) and cfg.e_sigma_upper == (0.9, 0.9, 0.9)
    dup = SearchSpace([Variable('kp', 1.0, 2.0), Variable('Kp', 1.0, 2.0)])
    with pytest.raises(TunerError, match='twice'):
        make_cost(dup)


def test_bad_arguments() -> None:
    """Modes, plants, shapes and weights are checked."""
    with pytest.raises(TunerError, match='mode'):
        make_cost(GAINS, mode='median')  # type: ignore[arg-type]
    with pytest.raises(TunerError, match="'nominal' takes one plant"):
        make_cost(GAINS, plants=corners()[:2])
    with pytest.raises(TunerError, match='shape'):
        make_cost(GAINS, t_end_s=0.1)(np.zeros((2, 2)))
    with pytest.raises(TunerError, match='failure'):
        CostWeights(failure=0.0)
    with pytest.raises(TunerError, match='overshoot'):
        CostWeights(overshoot=-1.0)
    with pytest.raises(TunerError, match='shape'):
        aggregate(np.zeros(3), 'worst')


#: PD candidates of the margin tests: the shipped PD default meets every margin limit; the
#: other two have too small a gain margin at the corners (20 V/m: 4.4 dB) and, more so, an
#: unstable linearization (60 V/m, 1.2 V s/m)
PID_SPACE = SearchSpace([Variable('Kp', 1.0, 100.0), Variable('Kd', 0.0, 2.0)])
PID_BASE = ControllerConfig(controller_type='pid')
PID_X = np.array([[15.0, 0.2], [20.0, 0.05], [60.0, 1.2]])


def test_margin_constraints_are_off_by_default() -> None:
    """Without margin_limits no margin penalty is added: the cost is the aggregated member
    cost, as before the option existed."""
    fun = make_cost(PID_SPACE, PID_BASE, t_end_s=0.5)
    assert fun.margin_limits is None and fun.margin_plants == []
    ev = fun.evaluate(PID_X)
    assert ev.margin_penalty is not None and np.all(ev.margin_penalty == 0.0)
    np.testing.assert_array_equal(ev.cost, ev.member_cost[:, 0])
    assert fun.margins_wall_s == 0.0


def test_margin_constraints_penalise_violations_only() -> None:
    """With MarginLimits(): the PD default is unpenalised (same cost as without the option);
    a candidate below the gain-margin limit gets weight (1 + V) added; an unstable
    linearization more; an invalid candidate keeps its invalid cost."""
    lim = MarginLimits()
    off = make_cost(PID_SPACE, PID_BASE, t_end_s=0.5).evaluate(PID_X)
    fun = make_cost(PID_SPACE, PID_BASE, t_end_s=0.5, margin_limits=lim)
    assert len(fun.margin_plants) == 33 and fun.margin_plants[0][0] == 'nominal'
    ev = fun.evaluate(np.vstack([PID_X, [[np.nan, 0.2]]]))
    pen = ev.margin_penalty
    assert pen is not None
    np.testing.assert_array_equal(ev.member_cost[:3], off.member_cost)
    np.testing.assert_array_equal(ev.cost[:3], off.cost + pen[:3])
    assert pen[0] == 0.0 and ev.cost[0] == off.cost[0]
    assert lim.weight < pen[1] < pen[2] <= 5.0 * lim.weight
    at = [m for _, m in margins_at_plants(fun.config_for(PID_X[1]))]
    assert pen[1] == lim.penalty(at[0], at[1:])
    assert pen[3] == 0.0 and ev.cost[3] == 2.0 * FAIL
    assert np.all(np.isfinite(ev.cost)) and fun.margins_wall_s > 0.0


def test_margin_constraints_grade_the_phase_margin_in_the_cost() -> None:
    """T1-FLC: worst-corner phase margin 33.5 deg (Ka 11 V) is penalised less than 1.0 deg
    (Ka 16 V); the penalties are those of the margin module on the given margin plants."""
    space = SearchSpace([Variable('Ka', 1.0, 100.0)])
    base = ControllerConfig(controller_type='t1')
    lim = MarginLimits()
    fun = make_cost(space, base, t_end_s=0.3, margin_limits=lim)
    pen = fun.evaluate(np.array([[11.0], [16.0]])).margin_penalty
    assert pen is not None and lim.weight < pen[0] < pen[1]
    # only the nominal plant: both meet the 35 deg corner limit there, Ka 16 not the 45 deg one
    nominal = [('nominal', PlantParams.nominal())]
    one = make_cost(space, base, t_end_s=0.3, margin_limits=lim, margin_plants=nominal)
    pen1 = one.evaluate(np.array([[11.0], [16.0]])).margin_penalty
    assert pen1 is not None and pen1[1] > pen1[0]
    with pytest.raises(TunerError, match=r'margin_plants\[0\]=1 is not'):
        make_cost(space, base, margin_limits=lim, margin_plants=[1])  # type: ignore[list-item]
    with pytest.raises(TunerError, match='margin_limits must be MarginLimits'):
        make_cost(space, base, margin_limits=35.0)  # type: ignore[arg-type]
