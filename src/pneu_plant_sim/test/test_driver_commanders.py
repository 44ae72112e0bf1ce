"""Tests of pneu_plant_sim.driver.commanders and the one-commander rule of SimAxis."""

import numpy as np
import pytest

from pneu_plant_sim.driver.axis import SimAxis
from pneu_plant_sim.driver.commanders import CommanderGuard
from pneu_plant_sim.driver.config import SimConfig, parameter_table
from pneu_plant_sim.errors import PlantError
from pneu_plant_sim.integrate import PlantStepper
from pneu_plant_sim.model import initial_state

MS = 1_000_000


def _values(**changes):
    values = {name: default for name, default, _, _ in parameter_table()}
    values.update(changes)
    return values


def test_guard_refuses_while_two_commanders_then_waits_the_quiet_time():
    """Blocked at once with two publishers; taken again only after quiet_ns with one."""
    g = CommanderGuard(quiet_ns=100 * MS)
    assert g.update(1, 0) and g.update(0, MS) and not g.blocked
    assert not g.update(2, 2 * MS) and g.just_conflicted() and g.conflicts == 1
    assert not g.update(3, 3 * MS) and not g.just_conflicted() and g.conflicts == 1
    assert not g.update(1, 50 * MS)            # one left, not quiet long enough
    assert not g.update(2, 60 * MS)            # the conflict comes back: the time restarts
    assert g.conflicts == 2
    assert not g.update(1, 159 * MS)
    assert g.update(1, 160 * MS) and g.just_resumed() and not g.just_resumed()
    assert g.update(1, 161 * MS) and g.conflicts == 2


def test_guard_refuses_a_negative_quiet_time():
    with pytest.raises(ValueError, match='quiet_ns = -1'):
        CommanderGuard(-1)


def test_config_refuses_a_bad_quiet_time():
    with pytest.raises(PlantError, match=r'commander_quiet_s = -0.1 is outside'):
        SimConfig.from_values(_values(commander_quiet_s=-0.1))


def test_axis_closes_the_valve_with_two_commanders_and_resumes_with_a_reset_flag():
    """Two publishers: the valve closes at once (as if 0 V were commanded), every state is
    flagged; one again: commands apply after the quiet time, the first state flags a reset."""
    cfg = SimConfig.from_values(_values(clock_mode='lockstep', commander_quiet_s=0.01))
    axis = SimAxis(cfg)
    ref = PlantStepper(cfg.params)
    ref.reset(initial_state(cfg.params, 0.0))
    flags = []
    for k in range(60):
        axis.watchdog.offer(2.0, axis.t_ns)
        publishers = 2 if 10 <= k < 20 else 1
        axis.step(axis.t_ns, publishers)
        blocked = 10 <= k < 29                 # the conflict, then 10 ms from its last one
        ref.step(0.0 if blocked else 2.0)
        s = axis.sample()
        assert np.array_equal(s.state, ref.state), k
        flags.append((s.commanders, s.reset))
    assert flags[:10] == [(False, False)] * 10
    assert flags[10:29] == [(True, False)] * 19
    assert flags[29] == (False, True) and flags[30:] == [(False, False)] * 30
    assert axis.commanders.conflicts == 1


def test_axis_without_a_publisher_count_keeps_the_guard_state():
    axis = SimAxis(SimConfig.from_values(_values()))
    axis.step(0, 2)
    axis.step(MS)
    assert axis.sample().commanders
