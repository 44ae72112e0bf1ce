"""Tests of pneu_plant_sim.driver.config and .axis (parameters, stepping, status, reset)."""

import numpy as np
import pytest

from pneu_plant_sim.driver.axis import SimAxis
from pneu_plant_sim.driver.config import SimConfig, parameter_table
from pneu_plant_sim.errors import PlantError
from pneu_plant_sim.integrate import PlantStepper
from pneu_plant_sim.model import initial_state
from pneu_plant_sim.params import PlantParams

MS = 1_000_000


def _values(**changes):
    values = {name: default for name, default, _, _ in parameter_table()}
    values.update(changes)
    return values


def test_config_defaults_are_valid():
    """The declared defaults give the nominal plant at 1 kHz in real time."""
    cfg = SimConfig.from_values(_values())
    assert cfg.params == PlantParams.nominal() and cfg.dt_ns == MS and not cfg.lockstep
    assert not cfg.sensor.noisy and cfg.fixed_change(_values()) is None
    assert cfg.fixed_change(_values(rate_hz=500.0)) == 'rate_hz'


@pytest.mark.parametrize('changes, match', [
    ({'clock_mode': 'warp'}, r"clock_mode = 'warp' must be one of"),
    ({'watchdog_s': -1.0}, r'watchdog_s = -1.0 is outside'),
    ({'plant.M': -1.0}, r'M = -1.0 \[kg\] is outside'),
    ({'initial_position': 0.2, 'plant.x_stop': 0.1}, r'initial_position = 0.2 m lies beyond'),
    ({'noise.noise_position': -1.0}, r'SensorModel.noise_position = -1.0'),
])
def test_config_refuses_bad_values(changes, match):
    """Every bad value is refused, naming it."""
    with pytest.raises(PlantError, match=match):
        SimConfig.from_values(_values(**changes))


def test_axis_steps_like_the_stepper_with_the_watchdog_rule():
    """SimAxis applies the command in force and equals PlantStepper bit for bit."""
    cfg = SimConfig.from_values(_values(clock_mode='lockstep', initial_position=0.05))
    axis = SimAxis(cfg)
    ref = PlantStepper(cfg.params)
    ref.reset(initial_state(cfg.params, 0.05))
    for k in range(40):
        axis.watchdog.offer(1.5, axis.t_ns) if k < 10 else None
        axis.step(axis.t_ns)
        ref.step(1.5 if k < 30 else 0.0)   # the watchdog closes 20 ms after the last command
        s = axis.sample()
        assert np.array_equal(s.state, ref.state) and s.sequence == k + 1
    assert s.watchdog and axis.watchdog.watchdog_events == 1 and axis.t_ns == 40 * MS


def test_axis_reset_flags_the_next_state_and_names_its_stamp():
    """Lockstep: the reset state is one period later, flagged once; real time: now + dt."""
    axis = SimAxis(SimConfig.from_values(_values(clock_mode='lockstep')))
    axis.step(0)
    axis.sample()
    assert axis.reset(axis.t_ns) == 2 * MS and axis.t_ns == 2 * MS
    first, second = axis.sample(), axis.sample()
    assert first.reset and not second.reset
    rt = SimAxis(SimConfig.from_values(_values()))
    assert rt.reset(5 * MS) == 6 * MS and rt.t_ns == 0


def test_axis_end_stop_uncommanded_and_disturbance_flags():
    """End stop, uncommanded (one-shot) and the disturbance in force appear in the sample."""
    cfg = SimConfig.from_values(_values(initial_position=0.25, disturbance_force_n=5.0))
    axis = SimAxis(cfg)
    axis.uncommanded = True
    s = axis.sample()
    assert s.end_stop and s.uncommanded and s.disturbance_force == 5.0
    assert not axis.sample().uncommanded


def test_axis_reconfigure_keeps_the_state():
    """A parameter change applies from the next step and keeps the state."""
    axis = SimAxis(SimConfig.from_values(_values(initial_position=0.1)))
    axis.reconfigure(SimConfig.from_values(_values(**{'plant.M': 2.5})))
    assert axis.stepper.params.M == 2.5 and axis.stepper.state[0] == 0.1
