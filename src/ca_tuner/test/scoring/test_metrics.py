"""Tests of ca_tuner.scoring.metrics against signals with analytic answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ca_tuner.errors import TunerError
from ca_tuner.records import StepMetrics
from ca_tuner.scoring.metrics import step_metrics, tracking_metrics

TAU = 0.4  # first-order time constant [s]


def first_order(t: np.ndarray, tau: float = TAU) -> np.ndarray:
    """Unit step response 1 - exp(-t/tau)."""
    return 1.0 - np.exp(-t / tau)


def second_order(t: np.ndarray, zeta: float, wn: float) -> np.ndarray:
    """Unit step response of wn^2 / (s^2 + 2 zeta wn s + wn^2), 0 < zeta < 1."""
    wd = wn * math.sqrt(1.0 - zeta**2)
    return 1.0 - np.exp(-zeta * wn * t) / math.sqrt(1.0 - zeta**2) * np.sin(
        wd * t + math.acos(zeta))


def uniform_grid() -> np.ndarray:
    """Uniform grid over 25 tau."""
    return np.linspace(0.0, 25.0 * TAU, 20001)


def random_grid() -> np.ndarray:
    """Non-uniform (bag-like) grid over 25 tau with the same end points."""
    rng = np.random.default_rng(0)
    inner = np.sort(rng.uniform(0.0, 25.0 * TAU, 20000))
    return np.concatenate([[0.0], inner, [25.0 * TAU]])


@pytest.mark.parametrize('grid', [uniform_grid, random_grid])
def test_first_order_analytic_values(grid) -> None:  # type: ignore[no-untyped-def]
    """Rise tau ln 9, 2 % settling tau ln 50, ISE tau/2, IAE tau, ITAE tau^2, no overshoot."""
    t = grid()
    m = step_metrics(t, np.ones_like(t), first_order(t))
    assert m.rise_time_s == pytest.approx(TAU * math.log(9.0), rel=1e-4)
    assert m.settling_time_s == pytest.approx(TAU * math.log(50.0), rel=1e-4)
    assert m.ise_m2s == pytest.approx(TAU / 2.0, rel=1e-4)
    assert m.iae_ms == pytest.approx(TAU, rel=1e-4)
    assert m.itae_ms2 == pytest.approx(TAU**2, rel=1e-4)
    assert m.overshoot_pct == 0.0
    assert m.steady_state_error_m < 1e-9
    assert (m.step_time_s, m.step_size_m) == (0.0, 1.0)


@pytest.mark.parametrize('zeta', [0.2, 0.5, 0.7])
@pytest.mark.parametrize('grid', ['uniform', 'random'])
def test_second_order_overshoot_and_peak_time(zeta: float, grid: str) -> None:
    """Overshoot 100 exp(-zeta pi / sqrt(1 - zeta^2)) %, peak time pi / wd."""
    wn = 5.0
    if grid == 'uniform':
        t = np.linspace(0.0, 10.0, 20001)
    else:
        t = np.concatenate([[0.0], np.sort(np.random.default_rng(1).uniform(0, 10, 20000)),
                            [10.0]])
    m = step_metrics(t, np.ones_like(t), second_order(t, zeta, wn))
    expected = 100.0 * math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta**2))
    assert m.overshoot_pct == pytest.approx(expected, rel=1e-4)
    wd = wn * math.sqrt(1.0 - zeta**2)
    assert m.peak_time_s == pytest.approx(math.pi / wd, abs=2e-3)
    # 2 % settling: bracketed by the envelope bound ln(50 / sqrt(1 - zeta^2)) / (zeta wn)
    assert 0.0 < m.settling_time_s <= math.log(50.0 / math.sqrt(1 - zeta**2)) / (zeta * wn)


def test_delayed_negative_step_detected_from_reference() -> None:
    """A step at t=1 s from 0.3 to 0.1 m: detected step time, size and shifted metrics."""
    t = np.concatenate([np.linspace(0.0, 1.0, 1001)[:-1],
                        1.0 + np.linspace(0.0, 25.0 * TAU, 30001)])
    after = np.clip(t - 1.0, 0.0, None)
    r = np.where(t >= 1.0, 0.1, 0.3)
    y = 0.3 - 0.2 * first_order(after)
    m = step_metrics(t, r, y)
    assert m.step_time_s == 1.0
    assert m.step_size_m == pytest.approx(-0.2, rel=1e-12)
    assert m.rise_time_s == pytest.approx(TAU * math.log(9.0), rel=1e-3)
    assert m.settling_time_s == pytest.approx(TAU * math.log(50.0), rel=1e-3)
    assert m.ise_m2s == pytest.approx(0.04 * TAU / 2.0, rel=1e-3)
    assert m.itae_ms2 == pytest.approx(0.2 * TAU**2, rel=1e-3)


def test_explicit_step_time_between_samples() -> None:
    """An explicit step time off the grid interpolates the start of every integral."""
    t = np.linspace(-1.0, 25.0 * TAU, 26001) + 0.37e-3
    r = np.ones_like(t)
    y = first_order(np.clip(t, 0.0, None))
    m = step_metrics(t, r, y, step_time=0.0)
    assert m.step_time_s == 0.0
    assert m.iae_ms == pytest.approx(TAU, rel=1e-4)


def test_never_rises_never_settles() -> None:
    """A response stuck at 50 % gives inf rise and settling times, no exception."""
    t = np.linspace(0.0, 5.0, 501)
    m = step_metrics(t, np.ones_like(t), 0.5 * first_order(t))
    assert m.rise_time_s == math.inf
    assert m.settling_time_s == math.inf
    assert m.steady_state_error_m == pytest.approx(0.5, rel=1e-3)


def test_zero_step_and_missing_command_give_nan() -> None:
    """Zero step size: NaN timing metrics; no u: NaN effort and saturation share."""
    t = np.linspace(0.0, 1.0, 11)
    m = step_metrics(t, np.zeros_like(t), np.zeros_like(t))
    assert math.isnan(m.rise_time_s) and math.isnan(m.settling_time_s)
    assert math.isnan(m.overshoot_pct) and math.isnan(m.peak_time_s)
    assert math.isnan(m.effort_v2s) and math.isnan(m.saturation_share)
    assert m.ise_m2s == 0.0


def test_diverged_output_gives_inf_cost() -> None:
    """Non-finite outputs (a diverged simulation) make the error integrals inf."""
    t = np.linspace(0.0, 1.0, 11)
    y = np.zeros_like(t)
    y[5:] = np.nan
    m = step_metrics(t, np.ones_like(t), y)
    assert m.ise_m2s == m.iae_ms == m.itae_ms2 == math.inf
    assert m.settling_time_s == math.inf
    assert tracking_metrics(t, np.ones_like(t), y) == (math.inf, math.inf)


def test_effort_and_saturation_share() -> None:
    """Effort integrals on a non-uniform grid; saturation share by limits and by flags."""
    t = np.array([0.0, 0.5, 1.5, 2.0, 4.0])
    u = np.array([2.0, 2.0, -10.0, 10.0, 0.0])
    r = np.ones_like(t)
    m = step_metrics(t, r, np.zeros_like(t), u, u_limits=(-10.0, 10.0))
    assert m.effort_v2s == pytest.approx(np.trapezoid(u**2, t))
    assert m.effort_abs_vs == pytest.approx(np.trapezoid(np.abs(u), t))
    assert m.saturation_share == pytest.approx(2 / 5)
    flags = np.array([1, 0, 0, 0, 0], dtype=bool)
    assert step_metrics(t, r, np.zeros_like(t), u, saturated=flags).saturation_share == 0.2


def test_steady_state_window() -> None:
    """Steady-state error is the time mean of |e| over the last ss_window_s seconds."""
    t = np.linspace(0.0, 10.0, 1001)
    y = np.where(t < 8.0, 0.0, 0.9)
    m = step_metrics(t, np.ones_like(t), y, ss_window_s=1.0)
    assert m.steady_state_error_m == pytest.approx(0.1)
    assert step_metrics(t, np.ones_like(t), y, ss_window_s=100.0).steady_state_error_m == (
        pytest.approx(np.trapezoid(np.abs(1 - y), t) / 10.0))


def test_tracking_metrics_sine() -> None:
    """Sine error of amplitude A over whole periods: rms A/sqrt(2), peak A."""
    t = np.linspace(0.0, 2.0, 4001)
    r = np.sin(2 * np.pi * t)
    rms, peak = tracking_metrics(t, r, r - 0.1 * np.sin(2 * np.pi * 3 * t))
    assert rms == pytest.approx(0.1 / math.sqrt(2.0), rel=1e-5)
    assert peak == pytest.approx(0.1, rel=1e-5)


def test_step_metrics_record() -> None:
    """StepMetrics is frozen and converts to a dict of floats."""
    t = np.linspace(0.0, 1.0, 11)
    m = step_metrics(t, np.ones_like(t), t)
    assert isinstance(m, StepMetrics)
    with pytest.raises(AttributeError):
        m.ise_m2s = 0.0  # type: ignore[misc]
    assert set(m.to_dict()) >= {'ise_m2s', 'rise_time_s', 'saturation_share'}


@pytest.mark.parametrize(('t', 'r', 'y', 'kw', 'match'), [
    ([0.0, 2.0, 1.0], [1, 1, 1], [0, 0, 0], {}, r't must be non-decreasing, got t\[1\]=2.0'),
    ([0.0], [1], [0], {}, 'at least 2 samples'),
    ([0.0, 1.0, np.nan], [1, 1, 1], [0, 0, 0], {}, 't must be finite'),
    ([1.0, 1.0], [1, 1], [0, 0], {}, 'positive duration'),
    ([0.0, 1.0, 2.0], [1, 1], [0, 0, 0], {}, r'r must have the shape of t \(3,\)'),
    ([0.0, 1.0, 2.0], [1, 1, 1], [[0, 0, 0]], {}, 'y must have the shape of t'),
    ([0.0, 1.0, 2.0], [1, 1, 1], [0, 0, 0], {'settle_band': 0.0}, 'settle_band'),
    ([0.0, 1.0, 2.0], [1, 1, 1], [0, 0, 0], {'ss_window_s': -1.0}, 'ss_window_s'),
    ([0.0, 1.0, 2.0], [1, 1, 1], [0, 0, 0], {'step_time': 5.0}, 'step_time must be in'),
    ([0.0, 1.0, 2.0], [1, 1, 1], [0, 0, 0], {'u_limits': (1.0, -1.0)}, 'u_min < u_max'),
    ([0.0, 1.0, 2.0], [1, 1, 1], [0, 0, 0], {'saturated': [True]}, 'saturated must have'),
])
def test_step_metrics_bad_input(t, r, y, kw, match) -> None:  # type: ignore[no-untyped-def]
    """Bad shapes, non-monotone t and bad options raise TunerError."""
    with pytest.raises(TunerError, match=match):
        step_metrics(t, r, y, **kw)
    if not kw and 'y must' not in match and 'r must' not in match:
        with pytest.raises(TunerError, match=match):
            tracking_metrics(t, r, y)
