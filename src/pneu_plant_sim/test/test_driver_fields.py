"""Tests of pneu_plant_sim.driver.fields (a published state's ActuatorState fields)."""

import numpy as np
import pytest

from pneu_plant_sim.driver.axis import Sample
from pneu_plant_sim.driver.fields import STATUS_BITS, state_fields, status_word

FLAGS = dict.fromkeys(('watchdog', 'refused', 'end_stop', 'reset', 'uncommanded'), False)
#: flag -> the name of its ActuatorState constant
CONSTANTS = {'watchdog': 'STATUS_WATCHDOG', 'refused': 'STATUS_COMMAND_REFUSED',
             'end_stop': 'STATUS_END_STOP', 'reset': 'STATUS_RESET',
             'uncommanded': 'STATUS_UNCOMMANDED', 'commanders': 'STATUS_COMMANDERS'}


def _sample(**flags: bool) -> Sample:
    state = np.array([0.012, -0.3, 4.5e5, 2.25e5, 1.5e-4])
    return Sample(state=state, disturbance_force=12.5, sequence=7, supply_pressure=6e5,
                  **{**FLAGS, **flags})


def test_status_word_sums_the_bits_of_the_set_flags() -> None:
    """No flag: 0; each flag alone: its own bit; all of them: every bit once."""
    assert status_word(_sample()) == 0
    for flag, bit in STATUS_BITS.items():
        assert status_word(_sample(**{flag: True})) == bit
    assert status_word(_sample(**dict.fromkeys(STATUS_BITS, True))) == 63
    assert sorted(STATUS_BITS.values()) == [1, 2, 4, 8, 16, 32]


def test_state_fields_are_the_sample_in_si_units() -> None:
    """The measured state by index, the supply, the load, the status and the sequence."""
    fields = state_fields(_sample(refused=True, reset=True))
    assert fields == {'position': 0.012, 'velocity': -0.3, 'pressure_1': 4.5e5,
                      'pressure_2': 2.25e5, 'spool_position': 1.5e-4, 'supply_pressure': 6e5,
                      'disturbance_force': 12.5, 'status': 10, 'sequence': 7}
    assert all(type(fields[k]) is float for k in ('position', 'velocity', 'spool_position'))


def test_bits_and_fields_match_the_message() -> None:
    """STATUS_BITS are ActuatorState's STATUS_* values; the fields are its fields but the
    header, each settable with its value."""
    msg = pytest.importorskip('pneu_msgs.msg')
    assert {f: getattr(msg.ActuatorState, c) for f, c in CONSTANTS.items()} == STATUS_BITS
    m = msg.ActuatorState()
    fields = state_fields(_sample(commanders=True))
    assert set(fields) == set(m.get_fields_and_field_types()) - {'header'}
    for name, value in fields.items():
        setattr(m, name, value)
    assert m.status == msg.ActuatorState.STATUS_COMMANDERS and m.sequence == 7
