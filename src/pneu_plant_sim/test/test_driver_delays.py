"""Tests of pneu_plant_sim.driver.delays and of the axis's command and measurement delays."""

import numpy as np
import pytest

from pneu_plant_sim.driver.axis import SimAxis
from pneu_plant_sim.driver.config import NODE_PARAMS, SimConfig, parameter_table
from pneu_plant_sim.driver.delays import MAX_DELAY_STEPS, DelayLine, check_delay_steps
from pneu_plant_sim.errors import PlantError
from pneu_plant_sim.integrate import PlantStepper
from pneu_plant_sim.model import PR, XV, X, initial_state

NAMES = ('measurement_delay_steps', 'command_delay_steps')


def _values(**changes):
    values = {name: default for name, default, _, _ in parameter_table()}
    values.update(changes)
    return values


def _axis(**changes):
    return SimAxis(SimConfig.from_values(_values(clock_mode='lockstep', **changes)))


def _script(k: int) -> float:
    """A valve voltage per period: a step at period 5, then a varying command."""
    return 0.0 if k < 5 else 2.0 + np.sin(0.15 * k)


# --- the delay line ---

def test_delay_line_gives_back_the_value_of_n_pushes_before():
    """With a fill the line starts full of it; without, it gives back its oldest value until
    full; clear restarts it; 0 is no delay."""
    for n in range(0, 6):
        line = DelayLine(n, fill=-1.0)
        assert [line.push(float(k)) for k in range(10)] == [-1.0] * n + list(range(10 - n))
        line.clear()
        assert line.push(99.0) == (-1.0 if n else 99.0)
        meas = DelayLine(n)
        assert [meas.push(k) for k in range(10)] == [0] * n + list(range(10 - n))
        meas.clear()
        assert meas.push(7) == 7 and line.steps == meas.steps == n


def test_delay_line_resize_never_gives_back_a_newer_value_than_before():
    """Longer: the last value given back is repeated until the new length has passed;
    shorter: the oldest values are dropped."""
    line = DelayLine(1, fill=0.0)
    out = [line.push(float(k)) for k in range(1, 5)]    # 0, 1, 2, 3
    line.resize(3)
    out += [line.push(float(k)) for k in range(5, 10)]  # 3 twice more, then 4 = push 7 - 3
    assert out == [0.0, 1.0, 2.0, 3.0, 3.0, 3.0, 4.0, 5.0, 6.0]
    line.resize(0)
    assert line.push(10.0) == 10.0
    grown = DelayLine(0, fill=0.0)
    grown.resize(2)
    assert [grown.push(1.0), grown.push(2.0), grown.push(3.0)] == [0.0, 0.0, 1.0]
    assert np.all(np.diff(out) >= 0.0)


@pytest.mark.parametrize('bad', [-1, MAX_DELAY_STEPS + 1, 1.5, True, '2', None])
def test_delay_steps_are_validated_integers(bad):
    """A delay is an integer number of periods in [0, 50], refused naming the value; the
    plant_sim parameters are checked the same way."""
    with pytest.raises(PlantError, match=r'must be an integer in \[0, 50\]'):
        check_delay_steps('steps', bad)
    with pytest.raises(PlantError):
        DelayLine(bad)  # type: ignore[arg-type]
    for name in NAMES:
        with pytest.raises(PlantError, match=rf'^{name} = {bad!r}'.replace('(', r'\(')):
            SimConfig.from_values(_values(**{name: bad}))


def test_delay_parameters_of_plant_sim():
    """Two integer parameters, default 0 (off), range [0, 50] periods in the descriptor."""
    table = {name: (default, rng) for name, default, rng, _ in parameter_table()}
    for name in NAMES:
        default, rng = table[name]
        assert type(default) is int and default == 0 and rng == (0, MAX_DELAY_STEPS)
        assert '[control periods]' in NODE_PARAMS[name][2]
    cfg = SimConfig.from_values(_values(measurement_delay_steps=2, command_delay_steps=5))
    assert (cfg.measurement_delay_steps, cfg.command_delay_steps) == (2, 5)
    assert MAX_DELAY_STEPS >= 5  # at least 5 ms at the 1 ms period


# --- the axis ---

@pytest.mark.parametrize('n', [0, 1, 2, 5])
def test_command_delay_applies_a_step_exactly_n_periods_later(n):
    """The command taken at period k is held over period k + n, 0 V before: the states equal
    PlantStepper fed the commands shifted by n, bit for bit, and the spool starts to move
    exactly n periods after the undelayed one."""
    axis = _axis(command_delay_steps=n, initial_position=0.03)
    ref = PlantStepper(axis.config.params)
    ref.reset(initial_state(axis.config.params, 0.03))
    applied, spool = [], []
    for k in range(60):
        axis.watchdog.offer(_script(k), axis.t_ns)
        axis.step(axis.t_ns)
        applied.append(axis.applied)
        s = axis.sample()
        spool.append(s.state[XV])
        want = ref.step(_script(k - n) if k >= n else 0.0)
        assert np.array_equal(s.state, want), k
    assert applied == [0.0] * n + [_script(k) for k in range(60 - n)]
    first = int(np.flatnonzero(np.array(spool) != 0.0)[0])
    assert first == 5 + n


@pytest.mark.parametrize('n', [1, 3, 5])
def test_measurement_delay_publishes_the_state_measured_n_periods_before(n):
    """With noise on, the delayed axis publishes at period k what the undelayed one publishes
    at k - n (the same draws), and the first state before n periods have passed; the plant
    itself is not delayed."""
    noise = {'noise.noise_position': 1e-5, 'noise.noise_pressure': 300.0,
             'noise.q_p2': 61.0, 'noise_seed': 5}
    plain, late = _axis(**noise), _axis(measurement_delay_steps=n, **noise)
    got, want = [], []
    for k in range(40):
        for axis in (plain, late):
            axis.watchdog.offer(_script(k), axis.t_ns)
            axis.step(axis.t_ns)
        want.append(plain.sample())
        got.append(late.sample())
        assert np.array_equal(late.stepper.state, plain.stepper.state)
    for k in range(40):
        earlier = want[max(k - n, 0)]
        assert np.array_equal(got[k].state, earlier.state), k
        assert got[k].supply_pressure == earlier.supply_pressure
        assert got[k].sequence == k + 1   # the flags and the count are the period's own
    assert not np.array_equal(got[-1].state, want[-1].state)


def test_delays_restart_with_the_reset():
    """After ~/reset the command line holds 0 V for n periods again (a command taken before
    the reset is not applied after it) and the first published state is the reset state."""
    axis = _axis(command_delay_steps=3, measurement_delay_steps=2, initial_position=0.0)
    for _ in range(30):
        axis.watchdog.offer(3.0, axis.t_ns)
        axis.step(axis.t_ns)
        axis.sample()
    assert axis.sample().state[X] != 0.0
    axis.reset(axis.t_ns)
    first = axis.sample()
    assert first.reset and np.array_equal(first.state, initial_state(axis.config.params))
    applied = []
    for _ in range(5):
        axis.watchdog.offer(3.0, axis.t_ns)
        axis.step(axis.t_ns)
        applied.append(axis.applied)
        s = axis.sample()
    assert applied == [0.0, 0.0, 0.0, 3.0, 3.0]
    assert s.state[X] == 0.0  # measured 2 periods ago: the valve was still closed


def test_reconfigured_delays_apply_from_the_next_step():
    """A running axis takes a new delay at once: the held command is kept (never a newer one
    jumps ahead), the state is kept."""
    axis = _axis(command_delay_steps=1)
    applied = []
    for k in range(10):
        if k == 4:
            axis.reconfigure(SimConfig.from_values(_values(clock_mode='lockstep',
                                                           command_delay_steps=3)))
        axis.watchdog.offer(float(k), axis.t_ns)
        axis.step(axis.t_ns)
        applied.append(axis.applied)
    # 2 (taken at k = 2) is held twice more, then each command 3 periods after it was taken
    assert applied == [0.0, 0.0, 1.0, 2.0, 2.0, 2.0, 3.0, 4.0, 5.0, 6.0]


def test_supply_pressure_of_the_sample():
    """The sample carries the supply pressure: Ps with the ideal supply, the reservoir's (below
    Ps while the valve draws) with one."""
    ideal = _axis()
    ideal.step(ideal.t_ns)
    assert ideal.sample().supply_pressure == ideal.config.params.Ps
    axis = _axis(**{'plant.supply_volume': 2e-3})
    for _ in range(30):
        axis.watchdog.offer(10.0, axis.t_ns)
        axis.step(axis.t_ns)
    s = axis.sample()
    assert s.supply_pressure == axis.stepper.state[PR] < axis.config.params.Ps - 1e3
    assert s.state.shape == (5,)
