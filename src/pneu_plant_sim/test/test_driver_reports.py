"""The plant node's log lines and the conflict-report throttle (ROS-free)."""

from __future__ import annotations

import doctest

import pytest

from pneu_plant_sim.driver import CommanderGuard, SimConfig, parameter_table, reports
from pneu_plant_sim.errors import PlantError


def _values(**changes: object) -> dict[str, object]:
    values = {name: default for name, default, *_ in parameter_table()}
    values.update(changes)
    return values


def test_doctests() -> None:
    assert doctest.testmod(reports, raise_on_error=True).attempted > 0


def test_lines_name_the_values() -> None:
    cfg = SimConfig.from_values(_values())
    assert '1000 Hz' in reports.startup_line(cfg)
    assert 'nan V' in reports.refused_line(float('nan'), 10.0)
    assert '<= 10.0 V' in reports.refused_line(11.0, 10.0)
    assert '0.25 s' in reports.watchdog_line(0.25)
    line = reports.lockstep_timeout_line(1_500_000_000, 2.0, 3)
    assert 't = 1.500000 s' in line and 'lockstep_timeout_s = 2.0 s' in line
    assert 'timeout 3' in line
    assert 'first state t_ns=42' in reports.reset_message(cfg, 42)
    assert 'no publisher' in reports.lockstep_open_line('no publisher')


def test_conflict_line_sorted_names_and_count() -> None:
    guard = CommanderGuard(quiet_ns=0)
    guard.update(2, now_ns=0)
    line = reports.conflict_line(guard, '/valve_command', ['/b', '/a'], 0.5)
    assert line.startswith("2 publishers on /valve_command ['/a', '/b']")
    assert 'for 0.5 s (conflict 1)' in line


def test_conflict_report_throttle() -> None:
    r = reports.ConflictReport()
    assert not r.due(blocked=False, publishers=2, new_conflict=True, now_s=0.0)
    assert not r.due(blocked=True, publishers=1, new_conflict=False, now_s=0.0)
    assert r.due(blocked=True, publishers=2, new_conflict=False, now_s=0.0)
    r.reported(['/a', '/_NODE_NAME_UNKNOWN_'], now_s=0.0)  # a node not discovered yet
    assert not r.due(blocked=True, publishers=2, new_conflict=False, now_s=0.05)
    assert r.due(blocked=True, publishers=2, new_conflict=False, now_s=0.1)
    r.reported(['/a', '/b'], now_s=0.1)
    assert not r.due(blocked=True, publishers=2, new_conflict=False, now_s=1.0)
    assert r.due(blocked=True, publishers=2, new_conflict=True, now_s=1.0)  # a new conflict
    assert r.due(blocked=True, publishers=2, new_conflict=False, now_s=1.1)


def test_changed_refuses_fixed_and_invalid() -> None:
    cfg = SimConfig.from_values(_values())
    assert cfg.changed(_values(watchdog_s=0.5)).watchdog_s == 0.5
    with pytest.raises(PlantError, match='cannot change while running'):
        cfg.changed(_values(rate_hz=500.0))
    with pytest.raises(PlantError):
        cfg.changed(_values(watchdog_s=-1.0))
