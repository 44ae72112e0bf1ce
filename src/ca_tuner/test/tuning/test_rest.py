"""Tests of the rest criterion of episodes without a reset service (``tuning/rest.py``)."""

from __future__ import annotations

import math

import pytest

from ca_tuner.errors import TunerError
from ca_tuner.tuning.rest import RestCriterion, RestWatch

MS = 1_000_000


def test_still_after_the_time_inside_band_and_speed() -> None:
    watch = RestWatch(0.1, RestCriterion(band_m=1e-3, speed_m_s=1e-2, time_s=0.1))
    states = [(0.1 + 0.5e-3, 0.0, k * MS) for k in range(101)]
    flags = [watch.on_state(*s) for s in states]
    assert not any(flags[:100]) and flags[100] and watch.rested_s == pytest.approx(0.1)


@pytest.mark.parametrize('bad', [(0.1 + 2e-3, 0.0), (0.1, 0.05), (math.nan, 0.0),
                                 (0.1, math.inf)])
def test_one_state_outside_restarts_the_clock(bad: tuple[float, float]) -> None:
    watch = RestWatch(0.1, RestCriterion(band_m=1e-3, speed_m_s=1e-2, time_s=0.05))
    for k in range(40):
        watch.on_state(0.1, 0.0, k * MS)
    watch.on_state(*bad, 40 * MS)
    assert watch.rested_s == 0.0 and not watch.still
    flags = [watch.on_state(0.1, 0.0, k * MS) for k in range(41, 92)]
    assert flags.index(True) == 50  # 50 ms after the first good state again (41 -> 91 ms)


def test_a_stamp_going_back_restarts_the_clock() -> None:
    watch = RestWatch(0.0, RestCriterion(time_s=0.01))
    for k in range(20):
        watch.on_state(0.0, 0.0, (1000 + k) * MS)
    assert watch.still
    assert not watch.on_state(0.0, 0.0, 5 * MS)  # the sim's clock restarted
    assert watch.rested_s == 0.0


@pytest.mark.parametrize('field', ['band_m', 'speed_m_s', 'time_s'])
@pytest.mark.parametrize('value', [0.0, -1.0, math.nan, math.inf, True])
def test_bad_criterion_is_refused_naming_the_field(field: str, value: float) -> None:
    with pytest.raises(TunerError, match=f'RestCriterion.{field}='):
        RestCriterion(**{field: value})
