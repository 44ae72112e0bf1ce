"""Tests of ca_tuner.scoring.closed_loop: batched engines against the scalar loop, ZOH and
ordering."""

from __future__ import annotations

import numpy as np
import pytest

from ca_tuner.errors import TunerError
from ca_tuner.scoring.closed_loop import pair_members, simulate_closed_loop, simulate_scalar
from ca_tuner.scoring.metrics import step_metrics
from ca_tuner.scoring.profile import Profile
from it2flc_controller import BatchController, Controller, ControllerConfig
from pneu_plant_sim.disturbance import Disturbance
from pneu_plant_sim.integrate import simulate
from pneu_plant_sim.params import PlantParams, corners
from pneu_plant_sim.sensor import SensorModel

NOMINAL = PlantParams.nominal()
#: Configs that exercise every branch of the controller: types, derivative source, pressure
#: feedback, PID integral with anti-windup, a saturating gain and an uneven footprint.
CONFIGS = [
    ControllerConfig(),
    ControllerConfig(controller_type='t1', kp=8.0),
    # (gains pinned to the fuzzy scaling, the PID defaults before DEFAULT_GAINS['pid'])
    ControllerConfig(controller_type='pid', kp=5.0, kd=0.1, ki=20.0, ka=40.0),
    ControllerConfig(controller_type='pid', kp=5.0, kd=0.1, ka=12.0, ki=20.0,
                     antiwindup_strategy='none'),
    ControllerConfig(k_pf=0.02, kp=12.0, ka=30.0),
    ControllerConfig(derivative_on='error', kd=0.2, e_sigma_upper=(0.6, 0.9, 0.6)),
]


def _plants() -> list[PlantParams]:
    """Nominal and two Table 1 corners (stiff and soft operating positions)."""
    cs = corners()
    return [NOMINAL, cs[0][1], cs[-1][1]]


def test_batched_engines_equal_scalar_loop() -> None:
    """Fast and reference engines equal Controller + PlantStepper member by member."""
    cfgs, plants = pair_members(CONFIGS, _plants())
    prof = Profile.step(0.1, time=0.05)
    dist = Disturbance(step_time=0.3, force=40.0)
    fast = simulate_closed_loop(cfgs, plants, prof, 0.5, disturbance=dist, engine='fast')
    ref = simulate_closed_loop(cfgs, plants, prof, 0.5, disturbance=dist, engine='reference')
    # numpy.exp (reference) and math.exp (fast, scalar) round differently in the last bit;
    # the lightly damped loop carries that to ~1e-9 m over 0.5 s
    np.testing.assert_allclose(fast.position_m, ref.position_m, rtol=0, atol=1e-8)
    np.testing.assert_allclose(fast.command_v, ref.command_v, rtol=0, atol=1e-5)
    assert np.mean(fast.saturated != ref.saturated) < 1e-3
    assert fast.saturated.any() and not fast.saturated.all()
    for b in range(0, len(cfgs), 4):
        tr = simulate_scalar(cfgs[b], plants[b], prof, 0.5, disturbance=dist)
        # PlantStepper and step_batch are two numba kernels of the same equations (branchy
        # vs branch-free): equal to rounding, which the loop carries to ~1e-9 m
        np.testing.assert_allclose(tr.position_m, fast.position_m[:, b], rtol=0, atol=1e-8)
        np.testing.assert_allclose(tr.command_v, fast.command_v[:, b], rtol=0, atol=1e-5)
        np.testing.assert_allclose(tr.pressure_1_pa, fast.pressure_1_pa[:, b], rtol=1e-8)
        assert np.mean(tr.saturated != fast.saturated[:, b]) < 1e-2
        np.testing.assert_array_equal(tr.setpoint_m, fast.setpoint_m[:, b])


def test_batch_controller_input_is_reset_and_runs_its_own_engine() -> None:
    """A BatchController is reset and stepped; the result equals the configs' run."""
    bc = BatchController(CONFIGS[:3])
    bc.step(0.0, 0.3, 0.0, 4e5, 3e5)  # dirty state must be reset by the run
    a = simulate_closed_loop(bc, NOMINAL, Profile.step(0.05), 0.2)
    b = simulate_closed_loop(CONFIGS[:3], NOMINAL, Profile.step(0.05), 0.2)
    np.testing.assert_allclose(a.position_m, b.position_m, rtol=0, atol=1e-12)
    with pytest.raises(TunerError, match='engine=fast takes configs'):
        simulate_closed_loop(bc, NOMINAL, Profile.step(0.05), 0.2, engine='fast')


def test_default_loop_reaches_setpoint_on_every_corner() -> None:
    """The default IT2-FLC brings a 0.1 m step into the 2 % band on all 32 corners in 1.5 s.

    (Not deeper: on the stiff corners ``b- Kf+ x_init+`` the default gains leave a slowly
    growing ~1 mm oscillation of the pneumatic spring-mass mode.)
    """
    plants = [p for _, p in corners()]
    res = simulate_closed_loop(ControllerConfig(), plants, Profile.step(0.1), 1.5,
                               record='minimal')
    assert res.n_members == 32 and not res.hit_stop.any()
    final_err = np.abs(res.setpoint_m[-1] - res.position_m[-1])
    assert final_err.max() < 2e-3
    assert np.median(final_err) < 1e-5
    for b in (0, 31):
        m = step_metrics(res.t_s, res.setpoint_m[:, b], res.position_m[:, b])
        assert 0.0 < m.settling_time_s < 1.0
    # setpoints are relative to each corner's own operating position
    np.testing.assert_allclose(res.setpoint_m[0], res.initial_position_m + 0.1)


def test_zoh_and_ordering() -> None:
    """u_k is computed from the state at t_k and held over [t_k, t_k + dt)."""
    res = simulate_closed_loop(ControllerConfig(), NOMINAL, Profile.step(0.1), 0.2)
    t, x = simulate(NOMINAL, res.command_v[:-1, 0], dt=1e-3)  # open-loop replay
    np.testing.assert_array_equal(t, res.t_s)
    np.testing.assert_array_equal(x[:, 0], res.position_m[:, 0])
    np.testing.assert_array_equal(x[:, 2], res.pressure_1_pa[:, 0])
    # the first command comes from the initial state (before any motion), no rate kick
    c = Controller(ControllerConfig())
    first = c.step(0.0, 0.1, 0.0, NOMINAL.P0, NOMINAL.P0)
    assert res.command_v[0, 0] == pytest.approx(first.command, abs=1e-12)
    assert res.position_m[0, 0] == 0.0 and res.position_m[1, 0] != 0.0
    # sample k+1 is the command computed from x_{k+1}: recompute it with the scalar controller
    c.reset()
    for k in range(5):
        out = c.step(res.t_s[k], res.setpoint_m[k, 0], res.position_m[k, 0],
                     res.pressure_1_pa[k, 0], res.pressure_2_pa[k, 0])
        assert out.command == pytest.approx(res.command_v[k, 0], abs=1e-12)
    assert len(res.t_s) == 201


def test_sensor_quantization_reaches_the_controller() -> None:
    """A quantizing sensor changes what the controller sees; scalar and batch still agree."""
    sensor = SensorModel(q_position=1e-3)
    a = simulate_closed_loop([ControllerConfig()], NOMINAL, Profile.step(0.1), 0.3,
                             sensor=sensor)
    tr = simulate_scalar(ControllerConfig(), NOMINAL, Profile.step(0.1), 0.3, sensor=sensor)
    np.testing.assert_allclose(np.round(a.measured_m[:, 0] / 1e-3) * 1e-3, a.measured_m[:, 0],
                               atol=1e-15)
    assert np.abs(a.measured_m - a.position_m).max() > 0.0
    np.testing.assert_allclose(tr.position_m, a.measured_m[:, 0], atol=1e-12)
    assert a.trace(0).position_m is not None and len(a.traces()) == 1


def test_profiles() -> None:
    """Step, minimum-jerk S-curve, sine and hold offsets and velocities."""
    t = np.array([0.0, 0.1, 0.25, 0.4, 1.0])
    np.testing.assert_array_equal(Profile.step(0.1, time=0.1).offset(t), [0, .1, .1, .1, .1])
    s = Profile.scurve(0.2, duration=0.3, time=0.1)
    off = s.offset(t)
    assert off[0] == 0.0 and off[1] == 0.0 and off[-1] == pytest.approx(0.2)
    assert off[2] == pytest.approx(0.1)  # symmetric: half way at mid time
    assert s.velocity(np.array([0.1, 0.4]))[0] == 0.0
    assert s.velocity(np.array([0.25]))[0] == pytest.approx(1.875 * 0.2 / 0.3)
    sine = Profile.sine(0.05, 2.0)
    assert sine.offset(np.array([0.125]))[0] == pytest.approx(0.05)
    assert np.all(Profile.hold().offset(t) == 0.0)
    assert Profile.step().to_dict()['kind'] == 'step'


def test_pair_members_order() -> None:
    """Member i * P + j is config i on plant j."""
    pl = _plants()
    cfgs, plants = pair_members(CONFIGS[:2], pl)
    assert len(cfgs) == len(plants) == 6
    assert cfgs[3] is CONFIGS[1] and cfgs[2] is CONFIGS[0]
    assert plants[4] is pl[1] and plants[2] is pl[2]
    with pytest.raises(TunerError, match='at least one config'):
        pair_members([], _plants())


def test_command_delay_applies_the_command_of_d_periods_before() -> None:
    """command_delay_steps = d: the valve gets 0 V over the first d periods, then the command
    computed d periods before (an open-loop replay of the shifted commands gives the same
    states); the recorded commands are the computed ones; batched and scalar loops agree;
    d = 0 is the undelayed loop bit for bit."""
    prof = Profile.step(0.1)
    plain = simulate_closed_loop(ControllerConfig(), NOMINAL, prof, 0.3)
    zero = simulate_closed_loop(ControllerConfig(), NOMINAL, prof, 0.3, command_delay_steps=0)
    np.testing.assert_array_equal(zero.position_m, plain.position_m)
    d = 3
    res = simulate_closed_loop(ControllerConfig(), NOMINAL, prof, 0.3, command_delay_steps=d)
    applied = np.concatenate([np.zeros(d), res.command_v[:-1 - d, 0]])
    t, x = simulate(NOMINAL, applied, dt=1e-3)
    np.testing.assert_array_equal(x[:, 0], res.position_m[:, 0])
    assert np.all(res.position_m[:d + 1, 0] == 0.0) and res.position_m[d + 2, 0] != 0.0
    assert res.command_v[0, 0] == plain.command_v[0, 0]   # computed from the same sample
    assert not np.allclose(res.position_m, plain.position_m)
    for cfg, p in ((ControllerConfig(), corners()[0][1]), (CONFIGS[2], NOMINAL)):
        bat = simulate_closed_loop(cfg, p, prof, 0.3, command_delay_steps=d)
        tr = simulate_scalar(cfg, p, prof, 0.3, command_delay_steps=d)
        np.testing.assert_allclose(tr.position_m, bat.position_m[:, 0], rtol=0, atol=1e-8)
        np.testing.assert_allclose(tr.command_v, bat.command_v[:, 0], rtol=0, atol=1e-5)
    for bad in (-1, 1.5, True):
        with pytest.raises(TunerError, match=rf'command_delay_steps={bad!r} must be an integer'):
            simulate_closed_loop(ControllerConfig(), NOMINAL, prof, 0.1,
                                 command_delay_steps=bad)  # type: ignore[arg-type]
        with pytest.raises(TunerError, match=rf'command_delay_steps={bad!r}'):
            simulate_scalar(ControllerConfig(), NOMINAL, prof, 0.1,
                            command_delay_steps=bad)  # type: ignore[arg-type]


def test_command_delay_is_the_plant_sims_command_delay() -> None:
    """The offline loop's command_delay_steps and plant_sim's (its ROS-free axis in lockstep,
    the controller answering each published state) give the same trajectory bit for bit: the
    command computed from the state at t_k is held over period k + d."""
    from pneu_plant_sim.driver.axis import SimAxis
    from pneu_plant_sim.driver.config import SimConfig, parameter_table

    d, n = 3, 250
    prof = Profile.step(0.1)
    tr = simulate_scalar(ControllerConfig(), NOMINAL, prof, n * 1e-3, command_delay_steps=d)
    values = {name: default for name, default, _, _ in parameter_table()}
    axis = SimAxis(SimConfig.from_values({**values, 'clock_mode': 'lockstep',
                                          'command_delay_steps': d}))
    ctrl = Controller(ControllerConfig())
    ctrl.reset()
    pos = []
    for k in range(n + 1):
        s = axis.sample().state
        pos.append(s[0])
        out = ctrl.step(k * 1e-3, float(prof.offset(np.array([k * 1e-3]))[0]), s[0], s[2], s[3])
        assert out.command == tr.command_v[k]
        axis.watchdog.offer(out.command, axis.t_ns)
        axis.step(axis.t_ns)
    np.testing.assert_array_equal(pos, tr.position_m)
    assert abs(pos[-1] - 0.1) < 0.02


def test_closed_loop_with_a_supply_reservoir() -> None:
    """A plant whose supply sags (a sixth state) runs in the batched and the scalar loop, from
    the initial position or a 5-column x0 (reservoir charged); they agree."""
    plant = NOMINAL.replace(supply_volume=2e-3, supply_conductance=2e-6)
    prof = Profile.step(0.1)
    bat = simulate_closed_loop(ControllerConfig(), [plant, NOMINAL], prof, 0.3)
    tr = simulate_scalar(ControllerConfig(), plant, prof, 0.3)
    np.testing.assert_allclose(tr.position_m, bat.position_m[:, 0], rtol=0, atol=1e-8)
    ideal = simulate_scalar(ControllerConfig(), NOMINAL, prof, 0.3)
    np.testing.assert_allclose(ideal.position_m, bat.position_m[:, 1], rtol=0, atol=1e-8)
    assert np.max(np.abs(tr.position_m - ideal.position_m)) > 1e-5   # the sag shows
    x0 = [0.0, 0.0, NOMINAL.P0, NOMINAL.P0, 0.0]
    again = simulate_closed_loop(ControllerConfig(), plant, prof, 0.3, x0=x0)
    np.testing.assert_array_equal(again.position_m[:, 0], bat.position_m[:, 0])
def test_one_disturbance_per_member_equals_each_member_alone() -> None:
    """A sequence of B disturbances gives member b the run it has with disturbance b alone
    (bit for bit: the members of a batch do not interact); a shared one is the old path."""
    cfgs = [ControllerConfig(), ControllerConfig(kp=8.0), ControllerConfig(ka=12.0)]
    dists = [Disturbance(0.1, 30.0), Disturbance(0.0, -15.0), Disturbance(0.25, 0.0)]
    prof = Profile.step(0.1)
    res = simulate_closed_loop(cfgs, NOMINAL, prof, 0.4, disturbance=dists)
    for b, (c, d) in enumerate(zip(cfgs, dists)):
        alone = simulate_closed_loop([c], NOMINAL, prof, 0.4, disturbance=d)
        np.testing.assert_array_equal(res.position_m[:, b], alone.position_m[:, 0])
        np.testing.assert_array_equal(res.command_v[:, b], alone.command_v[:, 0])
    shared = simulate_closed_loop(cfgs, NOMINAL, prof, 0.4, disturbance=dists[0])
    same = simulate_closed_loop(cfgs, NOMINAL, prof, 0.4, disturbance=[dists[0]] * 3)
    np.testing.assert_array_equal(shared.position_m, same.position_m)
    assert not np.array_equal(res.position_m[:, 1], shared.position_m[:, 1])
    with pytest.raises(TunerError, match='sequence of 3 Disturbance records.*got 2 items'):
        simulate_closed_loop(cfgs, NOMINAL, prof, 0.1, disturbance=dists[:2])


def test_one_sensor_stream_per_group_of_members() -> None:
    """A list of G generators as rng: group g of B / G members draws its sensor noise from
    generator g, so a group's run is the one it has alone with that generator (bit for bit);
    one generator in a list is the single-generator path; a count that does not divide B is
    refused."""
    sensor = SensorModel(q_position=1e-6, noise_position=2e-6, noise_pressure=300.0)
    cfgs = [ControllerConfig(), ControllerConfig(kp=8.0), ControllerConfig(k_pf=0.02)]
    plants = [p for _, p in corners()[:2]]
    cfg_b, plant_b = pair_members(cfgs, plants)
    prof = Profile.step(0.1)
    seeds = [11, 12, 13]
    res = simulate_closed_loop(cfg_b, plant_b, prof, 0.3, sensor=sensor,
                               rng=[np.random.default_rng(s) for s in seeds])
    for g, (c, s) in enumerate(zip(cfgs, seeds)):
        alone = simulate_closed_loop([c, c], plants, prof, 0.3, sensor=sensor,
                                     rng=[np.random.default_rng(s)])
        single = simulate_closed_loop([c, c], plants, prof, 0.3, sensor=sensor,
                                      rng=np.random.default_rng(s))
        np.testing.assert_array_equal(alone.measured_m, single.measured_m)
        np.testing.assert_array_equal(res.measured_m[:, 2 * g:2 * g + 2], alone.measured_m)
        np.testing.assert_array_equal(res.command_v[:, 2 * g:2 * g + 2], alone.command_v)
    assert not np.array_equal(res.measured_m, res.position_m)
    with pytest.raises(TunerError, match='count divides the 6 members'):
        simulate_closed_loop(cfg_b, plant_b, prof, 0.1, sensor=sensor,
                             rng=[np.random.default_rng(1)] * 4)


def test_bad_arguments_raise_tuner_error() -> None:
    """Sizes, times, profiles, positions and options are checked."""
    with pytest.raises(TunerError, match='kind'):
        Profile('ramp')
    with pytest.raises(TunerError, match='duration'):
        Profile.scurve(0.1, duration=0.0)
    with pytest.raises(TunerError, match='controllers for'):
        simulate_closed_loop(CONFIGS[:2], _plants(), Profile.step(), 0.1)
    with pytest.raises(TunerError, match='t_end_s'):
        simulate_closed_loop(CONFIGS[:1], NOMINAL, Profile.step(), -1.0)
    with pytest.raises(TunerError, match='shorter than one period'):
        simulate_closed_loop(CONFIGS[:1], NOMINAL, Profile.step(), 1e-4)
    with pytest.raises(TunerError, match='end stops'):
        simulate_closed_loop(CONFIGS[:1], NOMINAL, Profile.step(), 0.1, initial_position=0.3)
    with pytest.raises(TunerError, match='engine'):
        simulate_closed_loop(CONFIGS[:1], NOMINAL, Profile.step(), 0.1, engine='gpu')
    with pytest.raises(TunerError, match='profile must be'):
        simulate_closed_loop(CONFIGS[:1], NOMINAL, 0.1, 0.1)  # type: ignore[arg-type]


def test_saturated_pd_reaches_setpoint_in_every_engine() -> None:
    """A PD (ki = 0) with back-calculation anti-windup and a +-1 V output limit saturates on
    a 0.1 m step and still ends on target, as with antiwindup_strategy='none': ki = 0 leaves
    no integral state for the back-calculation to wind (regression: it ended 38 mm short).

    Scalar loop, reference and compiled batch engines; the 'none' run is the same loop.
    """
    pd = ControllerConfig(controller_type='pid', kp=17.5, kd=0.169, ka=1.0, ki=0.0,
                          u_min=-1.0, u_max=1.0)
    none = pd.replace(antiwindup_strategy='none')
    prof, t_end = Profile.step(0.1), 3.0
    tr = simulate_scalar(pd, NOMINAL, prof, t_end)
    runs = {engine: simulate_closed_loop([pd, none], NOMINAL, prof, t_end, engine=engine)
            for engine in ('reference', 'fast')}
    finals = {'scalar': tr.setpoint_m[-1] - tr.position_m[-1],
              **{e: res.setpoint_m[-1, 0] - res.position_m[-1, 0] for e, res in runs.items()}}
    assert all(abs(err) < 1e-5 for err in finals.values()), finals  # 0.01 % of the step
    assert tr.saturated.sum() > 10  # the limit is really reached
    np.testing.assert_array_equal(tr.command_v, simulate_scalar(none, NOMINAL, prof,
                                                                t_end).command_v)
    for res in runs.values():
        assert res.saturated[:, 0].sum() > 10
        np.testing.assert_array_equal(res.command_v[:, 0], res.command_v[:, 1])
        np.testing.assert_allclose(res.position_m[:, 0], tr.position_m, rtol=0, atol=1e-8)
    m = step_metrics(tr.t_s, tr.setpoint_m, tr.position_m, tr.command_v, saturated=tr.saturated)
    assert m.settling_time_s < 1.0 and m.overshoot_pct < 1.0
