"""The integral path of every controller type in the small-signal loop and on the plant: the
loop's Ka Ki / s term, the controller's measured frequency response, and a leaky valve under a
constant load, where the PD (and the PD-like FLCs) keeps an offset and the integral removes it."""

from __future__ import annotations

import numpy as np
import pytest

from ca_tuner.scoring.closed_loop import simulate_closed_loop
from ca_tuner.scoring.margins import (
    MarginLimits,
    linearize_controller,
    loop_margins,
    loop_tf,
    margins_at_plants,
)
from ca_tuner.scoring.profile import Profile
from it2flc_controller import CONTROLLER_TYPES, Controller, ControllerConfig
from pneu_plant_sim.disturbance import Disturbance
from pneu_plant_sim.linear import freqresp, operating_point, plant_tf
from pneu_plant_sim.params import PlantParams

NOMINAL = PlantParams.nominal()
DT = 1e-3
#: A moderate integral gain Ka Ki [V/(m s)]: the margin limits hold for every type's default
#: (scripts/integral_table.py: up to about 130-146 V/(m s)).
KA_KI = 64.0


def with_integral(kind: str, ka_ki: float = KA_KI) -> ControllerConfig:
    """The default of ``kind`` with ``Ka Ki = ka_ki``."""
    base = ControllerConfig(controller_type=kind)
    return base.replace(ki=ka_ki / base.ka)


def controller_tf(config: ControllerConfig, w: np.ndarray, dt_s: float | None = None
                  ) -> np.ndarray:
    """``C(s)`` of the linearized controller (no pressure feedback): the surface slopes, the
    filtered derivative and ``Ka Ki / s``, at ``s = j w``, or with ``dt_s`` at the backward-Euler
    image ``s = (1 - exp(-j w dt)) / dt`` (the controller's own discretization)."""
    k_e, k_de = linearize_controller(config)
    s = 1j * w if dt_s is None else (1.0 - np.exp(-1j * w * dt_s)) / dt_s
    return k_e + k_de * s / (config.tau_d * s + 1.0) + config.ka * config.ki / s


@pytest.mark.parametrize('kind', CONTROLLER_TYPES)
def test_loop_tf_has_the_integral_of_every_type(kind: str) -> None:
    """loop_tf = C(jw) G(jw) Pade(jw) with the Ka Ki / s term for the fuzzy types as for the
    PID; one more pole at s = 0 than without it; info reports Ka Ki."""
    cfg = with_integral(kind)
    assert cfg.ka * cfg.ki == pytest.approx(KA_KI)
    num, den, info = loop_tf(cfg, NOMINAL)
    num0, den0, info0 = loop_tf(cfg.replace(ki=0.0), NOMINAL)
    assert info['ki_v_per_m_s'] == pytest.approx(KA_KI) and info0['ki_v_per_m_s'] == 0.0
    assert info['du_de_v_per_m'] == info0['du_de_v_per_m']
    assert len(den) == len(den0) + 1 and den[-1] == 0.0 and den[-2] == 0.0  # s^2: G and 1/s
    w = np.array([0.5, 3.0, 13.0, 50.0, 300.0])
    s = 1j * w
    ng, dg = plant_tf(NOMINAL, operating_point(NOMINAL))
    ref = (controller_tf(cfg, w) * freqresp(ng, dg, w) * (1 - s * DT / 4) / (1 + s * DT / 4))
    np.testing.assert_allclose(freqresp(num, den, w), ref, rtol=1e-9)
    # the integral lags the loop: less phase margin than the PD-like loop, as much gain margin
    m, m0 = loop_margins(cfg, NOMINAL), loop_margins(cfg.replace(ki=0.0), NOMINAL)
    assert m.closed_loop_stable and m.phase_margin_deg < m0.phase_margin_deg - 5.0
    assert m.gain_margin_db == pytest.approx(m0.gain_margin_db, abs=0.5)


@pytest.mark.parametrize('kind', CONTROLLER_TYPES)
def test_controller_frequency_response_matches_its_linearization(kind: str) -> None:
    """A small sinusoidal error through the scalar controller: the fundamental of its command
    is C of the linearization (slopes, derivative filter, Ka Ki / s) at the backward-Euler
    image of j w, and within the 1 ms discretization error of C(j w) (what loop_tf uses)."""
    cfg = with_integral(kind)
    amp = 1e-5  # [m]: Kp e far inside the universe, the surface linear
    for w in (4.0 * np.pi, 20.0 * np.pi):
        c = Controller(cfg)
        n = round(2.5 * 2.0 * np.pi / w / DT) * 2  # 5 periods
        t = np.arange(n) * DT
        e = amp * np.sin(w * t)
        u = np.array([c.step(tk, 0.0, -ek, 3.7e5, 3.7e5).command for tk, ek in zip(t, e)])
        keep = t >= 2.0 * np.pi / w  # after the first period (filter start, no dt at t = 0)
        basis = np.stack([np.sin(w * t[keep]), np.cos(w * t[keep]), np.ones(keep.sum())], 1)
        (a, b, _), *_ = np.linalg.lstsq(basis, u[keep], rcond=None)
        measured = (a + 1j * b) / amp
        expected = controller_tf(cfg, np.array([w]), DT)[0]
        assert abs(measured - expected) < 1e-4 * abs(expected), (w, measured, expected)
        continuous = controller_tf(cfg, np.array([w]))[0]
        assert abs(measured - continuous) < 0.5 * w * DT * abs(continuous), (w, measured)
        pd = controller_tf(cfg.replace(ki=0.0), np.array([w]))[0]
        assert abs(measured - pd) > 0.05 * abs(pd)  # the integral term is visible


@pytest.mark.parametrize('kind', CONTROLLER_TYPES)
def test_moderate_integral_meets_the_margin_limits_everywhere(kind: str) -> None:
    """Ka Ki = 64 V/(m s) on every type's default: MarginLimits() at the nominal plant and
    the 32 corners; four times as much (256 V/(m s)) misses them."""
    lim = MarginLimits()
    for ka_ki, ok in ((KA_KI, True), (4.0 * KA_KI, False)):
        named = margins_at_plants(with_integral(kind, ka_ki))
        assert (lim.failures(named) == []) is ok, (ka_ki, lim.failures(named))


def test_integral_removes_the_offset_of_a_leaky_valve_under_load() -> None:
    """Paper plant with a leaky valve (every metering edge open 50 um at null): holding the
    start against 40 N needs a steady opening, so every PD-like controller keeps an error of
    about 1.5 mm; the same controller with the integral (Ka Ki = 64 V/(m s)) removes it."""
    plant = NOMINAL.replace(x_leak=5e-5)
    configs = [ControllerConfig(controller_type=k) for k in CONTROLLER_TYPES]
    configs += [with_integral(k) for k in CONTROLLER_TYPES]
    t_end = 4.0
    res = simulate_closed_loop(configs, plant, Profile.step(0.0), t_end,
                               disturbance=Disturbance(0.2, 40.0), record='minimal')
    tail = res.t_s > t_end - 0.5
    err = np.abs(res.setpoint_m[tail] - res.position_m[tail]).max(axis=0)
    pd, pid_like = err[:3], err[3:]
    assert np.all((1.3e-3 < pd) & (pd < 1.8e-3)), pd
    assert np.all(pid_like < 1e-5), pid_like
    # on the paper's plant (no leakage) the PD-like controllers keep no offset either
    ideal = simulate_closed_loop(configs[:3], NOMINAL, Profile.step(0.0), t_end,
                                 disturbance=Disturbance(0.2, 40.0), record='minimal')
    e0 = np.abs(ideal.setpoint_m[tail] - ideal.position_m[tail]).max(axis=0)
    assert np.all(e0 < 1e-5), e0
