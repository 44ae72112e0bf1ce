"""Tests of ca_tuner.scoring.margins: the loop's margins at the plants, the margin limits and
their penalty, and a nonlinear check of the delay margin with a delayed command."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ca_tuner.evaluation as evaluation
import ca_tuner.evaluation.analysis as analysis
from ca_tuner.errors import TunerError
from ca_tuner.records import LoopMargins
from ca_tuner.scoring.closed_loop import simulate_scalar
from ca_tuner.scoring.margins import (
    MarginLimits,
    linearize_controller,
    loop_margins,
    loop_tf,
    margin_plants,
    margins_at_plants,
    margins_of_tf,
)
from ca_tuner.scoring.metrics import step_metrics
from ca_tuner.scoring.profile import Profile
from it2flc_controller import ControllerConfig
from pneu_plant_sim.linear import stability_margins
from pneu_plant_sim.params import PlantParams, corners

NOMINAL = PlantParams.nominal()
PID = ControllerConfig(controller_type='pid')


def _m(pm: float = 60.0, gm: float = 10.0, dm: float = 0.02, stable: bool = True) -> LoopMargins:
    return LoopMargins(gain_margin_db=gm, phase_margin_deg=pm, delay_margin_s=dm,
                       gain_crossover_rad_s=20.0, phase_crossover_rad_s=50.0,
                       closed_loop_stable=stable)


def test_the_loop_lives_here_and_evaluation_uses_it() -> None:
    """linearize_controller and loop_tf are defined once, here; evaluation re-exports them."""
    assert evaluation.loop_tf is loop_tf and analysis.loop_tf is loop_tf
    assert evaluation.linearize_controller is linearize_controller
    assert loop_tf.__module__ == 'ca_tuner.scoring.margins'
    assert 'linearize_controller' not in vars(analysis)


def test_margin_plants_are_nominal_then_the_32_corners() -> None:
    """Default plants: nominal first, then corners() in its order."""
    plants = margin_plants()
    assert len(plants) == 33 and plants[0] == ('nominal', NOMINAL)
    assert plants[1:] == corners()


def test_margins_at_plants_equal_the_loop_of_each_plant() -> None:
    """The shared linearization gives what loop_margins gives plant by plant."""
    cfg = ControllerConfig(k_pf=0.01)
    at = margins_at_plants(cfg)
    assert [n for n, _ in at] == [n for n, _ in margin_plants()]
    for (_, p), (_, m) in zip(margin_plants()[:5], at[:5], strict=True):
        assert m == loop_margins(cfg, p)
        num, den, _ = loop_tf(cfg, p)
        ref = stability_margins(num, den)
        assert m.phase_margin_deg == ref.phase_margin_deg
        assert m.delay_margin_s == ref.delay_margin_s
        assert m.gain_margin_db == pytest.approx(20.0 * math.log10(ref.gain_margin), rel=1e-12)
    with pytest.raises(TunerError, match=r"plants\[0\]=3 is not a \(name, PlantParams\)"):
        margins_at_plants(cfg, [3])  # type: ignore[list-item]
    with pytest.raises(TunerError, match='plants is empty'):
        margins_at_plants(cfg, [])


def test_shipped_pid_margins_are_its_documented_design() -> None:
    """The PD default (kp 15 V/m, kd 0.2 V s/m) was designed to GM 10.3 dB at 52 rad/s and
    PM 81.6 deg at 13.6 rad/s on the nominal loop; its delay margin is PM / w_gc."""
    m = loop_margins(PID, NOMINAL)
    assert m.closed_loop_stable
    assert m.gain_margin_db == pytest.approx(10.3, abs=0.05)
    assert m.phase_crossover_rad_s == pytest.approx(52.0, abs=0.05)
    assert m.phase_margin_deg == pytest.approx(81.6, abs=0.05)
    assert m.gain_crossover_rad_s == pytest.approx(13.6, abs=0.05)
    assert m.delay_margin_s == pytest.approx(
        math.radians(m.phase_margin_deg) / m.gain_crossover_rad_s, rel=1e-12)


def test_an_unstable_loop_is_flagged() -> None:
    """The former PD defaults (60 V/m, 1.2 V s/m) are linearly unstable (PM -5.7 deg)."""
    m = loop_margins(ControllerConfig(controller_type='pid', kp=60.0, kd=1.2), NOMINAL)
    assert not m.closed_loop_stable and m.phase_margin_deg < 0.0 and m.gain_margin_db < 0.0
    assert margins_of_tf(np.array([2.0]), np.array([1.0, 3.0, 2.0, 0.0])).closed_loop_stable


def test_margin_limits_defaults_and_validation() -> None:
    """Defaults as specified; a negative, infinite or boolean limit is refused by name."""
    lim = MarginLimits()
    assert (lim.min_phase_margin_deg, lim.min_gain_margin_db, lim.min_delay_margin_s,
            lim.min_nominal_phase_margin_deg) == (35.0, 6.0, 0.003, 45.0)
    assert lim.weight == 100.0
    for name, bad in (('min_phase_margin_deg', -1.0), ('min_delay_margin_s', math.inf),
                      ('min_gain_margin_db', True)):
        with pytest.raises(TunerError, match=rf'MarginLimits\.{name}={bad!r}'):
            MarginLimits(**{name: bad})
    with pytest.raises(TunerError, match=r'MarginLimits\.weight=0\.0 \[m\^2 s\]'):
        MarginLimits(weight=0.0)


def test_violation_is_graded_and_bounded() -> None:
    """V = 0 when every limit holds; each shortfall is relative to its limit and capped at 1;
    an unstable plant or a NaN margin is a full violation; infinite margins are met."""
    lim = MarginLimits()
    ok = _m()
    assert lim.violation(ok, [ok, _m(pm=35.0, gm=6.0, dm=0.003)]) == 0.0
    assert lim.penalty(ok, [ok]) == 0.0
    assert lim.violation(_m(pm=math.inf, gm=math.inf, dm=math.inf), []) == 0.0
    slight = lim.violation(ok, [_m(pm=33.0)])
    tiny = lim.violation(ok, [_m(pm=2.0)])
    assert slight == pytest.approx(2.0 / 35.0) and tiny == pytest.approx(33.0 / 35.0)
    assert lim.violation(ok, [_m(pm=-90.0)]) == 1.0
    assert lim.violation(ok, [_m(gm=3.0)]) == pytest.approx(0.5)
    assert lim.violation(ok, [_m(dm=0.0015)]) == pytest.approx(0.5)
    # the nominal limit (45 deg) applies to the nominal plant only
    assert lim.violation(_m(pm=40.0), []) == pytest.approx(5.0 / 45.0)
    assert lim.violation(ok, [_m(pm=40.0)]) == 0.0
    assert lim.violation(ok, [_m(pm=math.nan)]) == 1.0
    assert lim.violation(ok, [_m(stable=False)]) == 3.0
    assert lim.violation(_m(stable=False), []) == 4.0
    # the penalty: weight (1 + V), monotone, finite, at most 5 weight
    pens = [lim.penalty(ok, [_m(pm=pm)]) for pm in (34.9, 30.0, 20.0, 10.0, 0.0, -50.0)]
    assert pens[0] > lim.weight and all(a < b for a, b in zip(pens, pens[1:-1], strict=False))
    assert pens[-1] == pens[-2] == 2.0 * lim.weight
    assert lim.penalty(_m(stable=False), []) == 5.0 * lim.weight
    # a zero limit is met by any non-negative margin
    assert MarginLimits(min_delay_margin_s=0.0).violation(ok, [_m(dm=0.0)]) == 0.0


def test_penalty_of_real_loops_grades_the_phase_margin() -> None:
    """On nominal and the 32 corners: the PD default meets every limit; a T1-FLC whose worst
    corner has a slightly too small phase margin (kp 5, kd 0.1, Ka 11 V: 33.5 deg) costs less
    than one with a tiny phase margin (Ka 16 V: 1.0 deg)."""
    lim = MarginLimits()

    def worst(cfg: ControllerConfig) -> tuple[float, float]:
        at = [m for _, m in margins_at_plants(cfg)]
        return min(m.phase_margin_deg for m in at), lim.penalty(at[0], at[1:])

    pm_ok, pen_ok = worst(PID)
    pm_slight, pen_slight = worst(ControllerConfig(controller_type='t1', kp=5.0, kd=0.1, ka=11.0))
    pm_tiny, pen_tiny = worst(ControllerConfig(controller_type='t1', kp=5.0, kd=0.1, ka=16.0))
    assert pen_ok == 0.0 and pm_ok > 45.0
    assert 30.0 < pm_slight < 35.0 and 0.0 < pm_tiny < 3.0
    assert lim.weight < pen_slight < pen_tiny < 5.0 * lim.weight


def test_default_it2_tolerates_3_ms_of_command_delay_as_its_delay_margin_predicts() -> None:
    """Nonlinear cross-check of the delay margin on the shipped IT2 default (nominal plant).

    Its nominal linear delay margin is about 98 ms (> 3 ms). With 3 ms of extra command delay
    (``command_delay_steps=3`` at 1 ms) the 0.1 m step still settles into the 2 % band within
    the 3 s run (measured: 0.34 s, 1.7 % overshoot; 0.33 s and 0.7 % without the delay). The
    margin also predicts the nonlinear loop's limit: half of it settles, 1.25 times it does
    not (measured: 60 ms settles in 1.25 s, 98 ms no longer settles).
    """
    cfg = ControllerConfig()
    dm = loop_margins(cfg, NOMINAL).delay_margin_s
    assert 0.09 < dm < 0.11, dm
    assert dm > 0.003

    def settling(delay_steps: int) -> float:
        tr = simulate_scalar(cfg, NOMINAL, Profile.step(0.1), 3.0,
                             command_delay_steps=delay_steps)
        assert np.all(np.isfinite(tr.position_m))
        m = step_metrics(tr.t_s, tr.setpoint_m, tr.position_m, tr.command_v,
                         saturated=tr.saturated, settle_band=0.02)
        return m.settling_time_s

    base, delayed = settling(0), settling(3)
    assert base < delayed < 1.0, (base, delayed)
    assert settling(round(0.5 * dm / 1e-3)) < 3.0
    assert settling(round(1.25 * dm / 1e-3)) == math.inf


def test_failures_name_what_the_violation_counts() -> None:
    """failures() is empty exactly when violation() is 0 and names each missed limit at its
    worst plant (an unstable plant, a NaN margin as such)."""
    lim = MarginLimits()
    assert lim.failures([('nominal', _m()), ('c1', _m())]) == []
    assert lim.failures([('nominal', _m(pm=40.0)), ('c1', _m(gm=4.0)), ('c2', _m(dm=0.001))]) \
        == ['nominal phase margin 40 deg < 45 deg at nominal',
            'gain margin 4 dB < 6 dB at c1', 'delay margin 1 ms < 3 ms at c2']
    assert lim.failures([('nominal', _m()), ('c1', _m(stable=False))]) == [
        'closed loop unstable at c1']
    assert lim.failures([('nominal', _m(gm=math.nan))]) == ['gain margin undefined at nominal']
    for cfg in (ControllerConfig(), PID, ControllerConfig(kp=13.07, kd=0.1515, ka=3.86),
                ControllerConfig(controller_type='t1')):
        named = margins_at_plants(cfg)
        v = lim.violation(named[0][1], [m for _, m in named[1:]])
        assert (v == 0.0) == (lim.failures(named) == []), cfg
    with pytest.raises(TunerError, match='no margins given'):
        lim.failures([])
