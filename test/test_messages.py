"""pneu_msgs: generated types, rclpy serialization, and the rosbags types from the same .msg."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import pytest
from ament_index_python.packages import get_package_share_directory
from rclpy.serialization import deserialize_message, serialize_message

from ca_tuner.bags.io import pneu_typestore

SHARE = Path(get_package_share_directory('pneu_msgs'))
VALUES: dict[str, dict[str, Any]] = {
    'ActuatorState': dict(position=0.1234, velocity=-0.5, pressure_1=3.7e5, pressure_2=2.9e5,
                          spool_position=1.25e-4, supply_pressure=5.0e5,
                          disturbance_force=-12.5, status=5, sequence=123456789),
    'ValveCommand': dict(voltage=-3.25),
    'PositionSetpoint': dict(position=0.1, velocity=0.02),
    'ControllerState': dict(setpoint=0.1, position=0.09, error=0.01, error_rate=-0.2,
                            z_lower=-0.3, z_upper=0.4, pressure_feedback=0.1,
                            command_unsaturated=12.0, command=10.0, saturated=True,
                            safe_reason=2, fault_count=7, refused_setpoints=3,
                            command_publishers=2, setpoint_publishers=3),
}
DESIGN_FIELDS = {
    'ActuatorState': ['header', 'position', 'velocity', 'pressure_1', 'pressure_2',
                      'spool_position', 'supply_pressure'],
    'ValveCommand': ['header', 'voltage'],
    'PositionSetpoint': ['header', 'position', 'velocity'],
    'ControllerState': ['header', 'setpoint', 'error', 'error_rate', 'z_lower', 'z_upper',
                        'command', 'saturated'],
}


def generated(name: str) -> Any:
    """A generated message filled with the test values and a stamp."""
    import pneu_msgs.msg

    msg = getattr(pneu_msgs.msg, name)(**VALUES[name])
    msg.header.stamp.sec = 12
    msg.header.stamp.nanosec = 345_678_901
    msg.header.frame_id = 'axis1'
    return msg


SIZES = {'double': 8, 'float': 4, 'int64': 8, 'uint64': 8, 'int32': 4, 'uint32': 4,
         'int16': 2, 'uint16': 2, 'int8': 1, 'uint8': 1,
         'boolean': 1, 'octet': 1}


def padding_bytes(msg: Any) -> set[int]:
    """Byte offsets of the alignment padding in the CDR (XCDR1) serialization of ``msg``.

    Offsets count from the start of the buffer (4-byte encapsulation header first);
    alignment is relative to the end of that header, as CDR specifies.
    """
    pads: set[int] = set()
    pos = 0

    def walk(m: Any) -> None:
        nonlocal pos
        for field, kind in m.get_fields_and_field_types().items():
            value = getattr(m, field)
            if kind in SIZES:
                size = SIZES[kind]
            elif kind == 'string':
                size = 4
            else:
                walk(value)
                continue
            while pos % size:
                pads.add(4 + pos)
                pos += 1
            pos += size + (len(value.encode()) + 1 if kind == 'string' else 0)

    walk(msg)
    return pads


@pytest.mark.parametrize('name', sorted(VALUES))
def test_message_has_design_fields(name: str) -> None:
    """Each message has at least the fields of DESIGN §5, with those names."""
    import pneu_msgs.msg

    fields = getattr(pneu_msgs.msg, name).get_fields_and_field_types()
    assert set(DESIGN_FIELDS[name]) <= set(fields)


@pytest.mark.parametrize('name', sorted(VALUES))
def test_message_fields_are_commented_with_units(name: str) -> None:
    """Every field line of the .msg file has a comment; float fields give a unit in brackets."""
    for line in (SHARE / 'msg' / f'{name}.msg').read_text().splitlines():
        code = line.split('#', 1)[0].strip()
        if not code or '=' in code:
            continue
        assert '#' in line, f'{name}: field without comment: {line!r}'
        if code.startswith('float64'):
            assert re.search(r'\[[^\]]+\]', line), f'{name}: float field without unit: {line!r}'


@pytest.mark.parametrize('name', sorted(VALUES))
def test_message_round_trips_through_rclpy(name: str) -> None:
    """serialize_message / deserialize_message give back an equal message."""
    msg = generated(name)
    back = deserialize_message(serialize_message(msg), type(msg))
    assert back == msg


@pytest.mark.parametrize('name', sorted(VALUES))
def test_rosbags_type_gives_same_cdr_bytes(name: str) -> None:
    """The rosbags type from the .msg file serializes to rclpy's bytes (padding aside).

    CDR leaves the contents of alignment padding unspecified and Fast-CDR does not clear it,
    so the bytes may differ only where rosbags wrote a zero padding byte; both sides decode
    each other's bytes to equal messages.
    """
    store = pneu_typestore()
    msgtype = f'pneu_msgs/msg/{name}'
    cls = store.types[msgtype]
    header = store.types['std_msgs/msg/Header'](
        stamp=store.types['builtin_interfaces/msg/Time'](sec=12, nanosec=345_678_901),
        frame_id='axis1')
    ours = bytes(store.serialize_cdr(cls(header=header, **VALUES[name]), msgtype))
    theirs = bytes(serialize_message(generated(name)))
    assert len(ours) == len(theirs)
    differing = {i for i, (a, b) in enumerate(zip(ours, theirs, strict=True)) if a != b}
    assert differing <= padding_bytes(generated(name)), sorted(differing)
    back = store.deserialize_cdr(theirs, msgtype)
    assert bytes(store.serialize_cdr(back, msgtype)) == ours
    for key, value in VALUES[name].items():
        assert getattr(back, key) == value or math.isclose(getattr(back, key), value)
    assert deserialize_message(ours, type(generated(name))) == generated(name)


@pytest.mark.parametrize('name', sorted(VALUES))
def test_rosbags_type_hash_equals_generated(name: str) -> None:
    """The RIHS01 hash rosbags computes equals the one rosidl generated for the package."""
    generated_hash = json.loads((SHARE / 'msg' / f'{name}.json').read_text())
    expected = {h['type_name']: h['hash_string'] for h in generated_hash['type_hashes']}
    store = pneu_typestore()
    assert store.hash_rihs01(f'pneu_msgs/msg/{name}') == expected[f'pneu_msgs/msg/{name}']


def test_reset_service_has_typed_first_stamp_and_comments() -> None:
    """pneu_msgs/srv/Reset: empty request; success, message and first_stamp, each commented."""
    from pneu_msgs.srv import Reset

    assert Reset.Request.get_fields_and_field_types() == {}
    assert Reset.Response.get_fields_and_field_types() == {
        'success': 'boolean', 'message': 'string', 'first_stamp': 'builtin_interfaces/Time'}
    text = (SHARE / 'srv' / 'Reset.srv').read_text()
    for line in text.splitlines():
        code = line.split('#', 1)[0].strip()
        if code and code != '---':
            assert '#' in line, f'Reset.srv: field without comment: {line!r}'
