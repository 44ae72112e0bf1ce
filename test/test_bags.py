"""Bags written with rosbags and pneu_msgs' own types read back equal (mcap and sqlite3)."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from ca_tuner.bags.io import BagWriter, pneu_typestore, read_trace
from ca_tuner.errors import BagError


def write_episode(path: Path, storage: str, n: int = 50) -> list[tuple[str, int, Any]]:
    """Write a small synthetic episode; returns what was written."""
    store = pneu_typestore()
    t = store.types
    written = []

    def header(ns: int) -> object:
        return t['std_msgs/msg/Header'](
            stamp=t['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id='')

    with BagWriter(path, storage=storage, typestore=store) as bag:
        sp = t['pneu_msgs/msg/PositionSetpoint'](header=header(0), position=0.1, velocity=0.0)
        bag.write('setpoint', sp, 0)
        written.append(('setpoint', 0, sp))
        for k in range(n):
            ns = (k + 1) * 1_000_000
            st = t['pneu_msgs/msg/ActuatorState'](
                header=header(ns), position=0.1 * (1 - np.exp(-k / 10)), velocity=0.0,
                pressure_1=3.7e5, pressure_2=3.7e5, spool_position=0.0, supply_pressure=5e5,
                disturbance_force=0.0, status=0, sequence=k)
            cmd = t['pneu_msgs/msg/ValveCommand'](header=header(ns), voltage=float(k % 7))
            bag.write('state', st, ns)
            bag.write('valve_command', cmd, ns + 1000)
            written += [('state', ns, st), ('valve_command', ns + 1000, cmd)]
    return written


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bag_reads_back_equal(tmp_path: Path, storage: str) -> None:
    """Every message written reads back equal, on its topic, at its timestamp."""
    path = tmp_path / 'episode'
    written = write_episode(path, storage)
    store = pneu_typestore()
    with AnyReader([path], default_typestore=store) as reader:
        got = [(c.topic.lstrip('/'), ts, asdict(reader.deserialize(raw, c.msgtype)))
               for c, ts, raw in reader.messages()]
    written = [(topic, ts, asdict(msg)) for topic, ts, msg in written]
    key = lambda item: (item[1], item[0])  # noqa: E731
    assert sorted(got, key=key) == sorted(written, key=key)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bag_trace_matches_commands_by_stamp(tmp_path: Path, storage: str) -> None:
    """read_trace aligns commands to states by stamp and holds the setpoint."""
    path = tmp_path / 'episode'
    write_episode(path, storage)
    trace = read_trace(path)
    assert len(trace) == 50
    assert np.allclose(trace.setpoint_m, 0.1)
    assert np.array_equal(trace.command_v, np.arange(50) % 7)
    assert np.allclose(np.diff(trace.t_s), 1e-3)


def test_bag_interrupted_is_marked_incomplete(tmp_path: Path) -> None:
    """A writer that exits with an error leaves '<name>.incomplete', which is refused."""
    path = tmp_path / 'episode'
    with pytest.raises(RuntimeError, match='boom'), BagWriter(path) as bag:
        bag.write_cdr('valve_command', b'\x00\x01\x00\x00' + bytes(20), 1)
        raise RuntimeError('boom')
    assert not path.exists()
    partial = tmp_path / 'episode.incomplete'
    assert partial.is_dir()
    with pytest.raises(BagError, match='incomplete'):
        read_trace(partial)
    with pytest.raises(BagError, match='does not exist'):
        read_trace(path)
