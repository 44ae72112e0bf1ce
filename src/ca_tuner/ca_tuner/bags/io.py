"""rosbag2 bags of pneu-servo runs, written and read with ``rosbags`` (no ROS needed).

The custom types are registered from ``pneu_msgs``' own ``.msg`` files (found through the ament
index, or a directory given explicitly), never from a copy, so a bag written here carries the
same definitions and RIHS01 hashes as the generated types and real ``ros2 bag`` reads it.

A bag being written lives in ``<name>.incomplete/`` and is renamed to ``<name>/`` only when the
writer closes cleanly: a recording that was killed is never mistaken for a complete one.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ca_tuner.errors import BagError
from ca_tuner.records import Trace

PACKAGE = 'pneu_msgs'
#: relative topic name -> message type of an episode
#: (doc/ros.md, section 'Topics, QoS and namespaces')
TOPIC_TYPES: dict[str, str] = {
    'state': 'pneu_msgs/msg/ActuatorState',
    'valve_command': 'pneu_msgs/msg/ValveCommand',
    'setpoint': 'pneu_msgs/msg/PositionSetpoint',
    'controller_state': 'pneu_msgs/msg/ControllerState',
}
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
INCOMPLETE_SUFFIX = '.incomplete'


def msg_dir() -> Path:
    """Directory of ``pneu_msgs``' installed ``.msg`` files, found through the ament index."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError as err:  # pragma: no cover - ament_index_python ships with ROS
        msg = 'ament_index_python is not importable: pass msg_dir explicitly'
        raise BagError(msg) from err
    try:
        share = Path(get_package_share_directory(PACKAGE))
    except PackageNotFoundError as err:
        msg = f'package {PACKAGE!r} is not in the ament index: source the workspace first'
        raise BagError(msg) from err
    return share / 'msg'


def pneu_types(directory: Path | None = None) -> dict[str, Any]:
    """Parse every ``.msg`` file of ``pneu_msgs`` into rosbags type definitions."""
    directory = msg_dir() if directory is None else Path(directory)
    files = sorted(directory.glob('*.msg'))
    if not files:
        msg = f'no .msg files in {str(directory)!r}'
        raise BagError(msg)
    types: dict[str, Any] = {}
    for path in files:
        types.update(get_types_from_msg(path.read_text(), f'{PACKAGE}/msg/{path.stem}'))
    return types


def pneu_typestore(directory: Path | None = None) -> Typestore:
    """A ROS 2 Jazzy typestore with the ``pneu_msgs`` types registered."""
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(pneu_types(directory))
    return store


def stamp_ns(header: Any) -> int:
    """Integer nanoseconds of a ``std_msgs/Header`` (rosbags or rclpy object)."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


class BagWriter:
    """Write an episode's topics to a rosbag2 bag (mcap by default).

    Parameters
    ----------
    path : Path
        Final bag directory; must not exist. Data goes to ``path.incomplete`` until
        :meth:`close` succeeds.
    storage : {'mcap', 'sqlite3'}
        Storage plugin.
    typestore : Typestore, optional
        Store with ``pneu_msgs`` registered (:func:`pneu_typestore` by default).
    namespace : str
        Prefix of the topic names, e.g. ``'/axis1'`` (default: root namespace).
    """

    def __init__(
        self,
        path: Path | str,
        *,
        storage: str = 'mcap',
        typestore: Typestore | None = None,
        namespace: str = '',
    ) -> None:
        if storage not in STORAGES:
            msg = f'unknown bag storage {storage!r}: use one of {sorted(STORAGES)}'
            raise BagError(msg)
        self.path = Path(path)
        if self.path.exists():
            msg = f'bag {str(self.path)!r} already exists'
            raise BagError(msg)
        self.partial = self.path.with_name(self.path.name + INCOMPLETE_SUFFIX)
        if self.partial.exists():
            msg = f'an interrupted recording is in the way: {str(self.partial)!r}'
            raise BagError(msg)
        self.typestore = typestore or pneu_typestore()
        self.namespace = namespace.rstrip('/')
        self.counts: dict[str, int] = {}
        self._writer = Writer(self.partial, version=9, storage_plugin=STORAGES[storage])
        self._writer.open()
        self._conns: dict[str, Any] = {}
        for name, msgtype in TOPIC_TYPES.items():
            topic = f'{self.namespace}/{name}' if self.namespace else f'/{name}'
            self._conns[name] = self._writer.add_connection(
                topic, msgtype, typestore=self.typestore
            )
            self.counts[name] = 0
        self._open = True

    def write(self, name: str, msg: Any, log_time_ns: int) -> None:
        """Serialize a rosbags message object ``msg`` on topic ``name`` at ``log_time_ns``."""
        if name not in self._conns:
            msg_ = f'topic {name!r} is not an episode topic ({sorted(self._conns)})'
            raise BagError(msg_)
        data = self.typestore.serialize_cdr(msg, TOPIC_TYPES[name])
        self.write_cdr(name, data, log_time_ns)

    def write_cdr(self, name: str, data: bytes | memoryview, log_time_ns: int) -> None:
        """Write an already CDR-serialized message (e.g. from ``rclpy.serialization``)."""
        self._writer.write(self._conns[name], int(log_time_ns), data)
        self.counts[name] += 1

    def close(self) -> Path:
        """Finish the bag (metadata written) and move it to its final name."""
        if self._open:
            self._writer.close()
            self._open = False
            self.partial.rename(self.path)
        return self.path

    def abandon(self) -> Path:
        """Close the files but keep the bag marked incomplete (``*.incomplete``)."""
        if self._open:
            self._writer.close()
            self._open = False
        return self.partial

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abandon()


@dataclass(frozen=True)
class BagMessages:
    """The episode topics of one namespace of a bag, deserialized, in log-time order."""

    path: Path
    namespace: str
    #: topic name (relative) -> list of (log_time_ns, message)
    topics: dict[str, list[tuple[int, Any]]]


def _reason(err: BaseException) -> str:
    """One line of text for an exception from a library (rosbags, sqlite, yaml)."""
    text = ' '.join(str(err).split())
    return text or type(err).__name__


def _check_bag_path(path: Path) -> None:
    """Refuse what cannot be a complete bag before rosbags sees it.

    A bag is a directory with ``metadata.yaml``; rosbags also opens a single ``.mcap`` or
    ``.db3`` storage file, which is allowed unless it lies inside an interrupted recording.
    """
    if path.name.endswith(INCOMPLETE_SUFFIX) or (
        path.is_file() and path.parent.name.endswith(INCOMPLETE_SUFFIX)
    ):
        msg = f'bag {str(path)!r} is an interrupted recording (marked incomplete)'
        raise BagError(msg)
    if not path.exists():
        msg = f'bag {str(path)!r} does not exist'
        raise BagError(msg)
    if path.is_dir() and not (path / 'metadata.yaml').exists():
        if not any(path.iterdir()):
            msg = f'bag {str(path)!r} is an empty folder, not a rosbag2 bag'
        else:
            msg = (f'bag {str(path)!r} has no metadata.yaml: not a rosbag2 bag, '
                   'or its recording was interrupted')
        raise BagError(msg)


def _normalize_namespace(namespace: str) -> str:
    """``'axis1'``, ``'/axis1/'`` -> ``'/axis1'``; ``''`` and ``'/'`` -> ``''`` (root)."""
    inner = namespace.strip('/')
    return f'/{inner}' if inner else ''


def _namespaces(connections: Sequence[Any]) -> dict[str, dict[str, list[Any]]]:
    """Group the connections ``<ns>/<name>`` of episode topics of the right type by namespace.

    Returns namespace -> relative topic name -> connections (a recording may hold several
    connections of one topic, e.g. after a publisher restarted).
    """
    found: dict[str, dict[str, list[Any]]] = {}
    for conn in connections:
        match = re.fullmatch(r'(.*)/([^/]+)', conn.topic)
        if match and TOPIC_TYPES.get(match.group(2)) == conn.msgtype:
            found.setdefault(match.group(1), {}).setdefault(match.group(2), []).append(conn)
    return found


def _check_definition(path: Path, conn: Any, bag_store: Typestore, store: Typestore) -> None:
    """Refuse a connection whose message definition differs from ``pneu_msgs``' own.

    The bag's definition is judged by the RIHS01 hash of the definition embedded in the bag
    (mcap schema or sqlite3 ``message_definitions``) and by the recorded
    ``type_description_hash``, whichever the bag has. A bag with neither is read with
    ``pneu_msgs``' definitions.
    """
    ours = store.hash_rihs01(conn.msgtype)
    theirs: list[str] = []
    if conn.msgdef.format != MessageDefinitionFormat.NONE:
        theirs.append(bag_store.hash_rihs01(conn.msgtype))
    digest = getattr(conn, 'digest', '') or ''
    if digest.startswith('RIHS01_'):
        theirs.append(digest)
    for hash_ in theirs:
        if hash_ != ours:
            msg = (f'bag {str(path)!r}: {conn.msgtype!r} on {conn.topic!r} has a different '
                   f'message definition ({hash_} != {ours} of pneu_msgs)')
            raise BagError(msg)


def read_messages(
    path: Path | str, *, namespace: str | None = None, typestore: Typestore | None = None
) -> BagMessages:
    """Read the episode topics of a bag (ours or ``ros2 bag record``'s, mcap or sqlite3).

    Parameters
    ----------
    path : Path or str
        Bag directory (or a single ``.mcap``/``.db3`` storage file).
    namespace : str, optional
        Namespace of the episode topics, e.g. ``'/axis1'`` (``'axis1'`` is accepted; ``''`` or
        ``'/'`` is the root). Default: the only namespace holding episode topics.
    typestore : Typestore, optional
        Store with ``pneu_msgs`` registered (:func:`pneu_typestore` by default).

    Raises
    ------
    BagError
        For a missing, empty, incomplete, truncated or foreign bag, a bag without our topics,
        several namespaces and none chosen, or a message definition that differs from
        ``pneu_msgs``' own. Every message names the bag with ``!r``; rosbags may only notice
        damage while iterating, which is translated too.
    """
    from rosbags.highlevel import AnyReader

    path = Path(path)
    _check_bag_path(path)
    store = typestore or pneu_typestore()
    try:
        reader = AnyReader([path], default_typestore=store)
        reader.open()
    except Exception as err:  # rosbags raises several classes for broken files
        msg = f'cannot open bag {str(path)!r} (truncated or corrupt?): {_reason(err)}'
        raise BagError(msg) from err
    try:
        groups = _namespaces(reader.connections)
        if namespace is None:
            if not groups:
                have = sorted({f'{c.topic} [{c.msgtype}]' for c in reader.connections})
                msg = (f'bag {str(path)!r} has none of the topics {sorted(TOPIC_TYPES)} '
                       f'with their pneu_msgs types (it has {have})')
                raise BagError(msg)
            if len(groups) > 1:
                msg = (f'bag {str(path)!r} holds several axes {sorted(groups)}: '
                       'choose a namespace')
                raise BagError(msg)
            namespace = next(iter(groups))
        namespace = _normalize_namespace(namespace)
        if namespace not in groups:
            msg = (f'bag {str(path)!r} has no episode topics in namespace {namespace!r} '
                   f'(namespaces found: {sorted(groups)})')
            raise BagError(msg)
        wanted: dict[int, str] = {}
        conns = []
        for name, group in groups[namespace].items():
            for conn in group:
                _check_definition(path, conn, reader.typestore, store)
                wanted[conn.id] = name
                conns.append(conn)
        topics: dict[str, list[tuple[int, Any]]] = {name: [] for name in TOPIC_TYPES}
        for conn, log_ns, raw in reader.messages(connections=conns):
            topics[wanted[conn.id]].append((log_ns, store.deserialize_cdr(raw, conn.msgtype)))
    except BagError:
        raise
    except Exception as err:
        msg = f'bag {str(path)!r} is unreadable (truncated or corrupt?): {_reason(err)}'
        raise BagError(msg) from err
    finally:
        reader.close()
    return BagMessages(path=path, namespace=namespace, topics=topics)


def messages_to_trace(bag: BagMessages) -> Trace:
    """Turn a bag's episode topics into a :class:`~ca_tuner.records.Trace` on the state grid.

    The setpoint of a state is the one the controller used for it: ``controller_state.setpoint``
    with that state's stamp, where the bag has it. Elsewhere it is the last setpoint logged at
    or before that state (zero-order hold in log time). Over ROS a setpoint reaches the
    controller some time after it was logged, so the first rule is the exact one for our bags.
    Commands and diagnostics are matched to the state by header stamp (a command carries its
    state's stamp; doc/ros.md, section 'Real time and lockstep'). Samples with no setpoint in
    force are dropped.
    """
    states = bag.topics['state']
    if not states:
        msg = f'bag {str(bag.path)!r} has no messages on {bag.namespace}/state'
        raise BagError(msg)
    setpoints = bag.topics['setpoint']
    if not setpoints:
        msg = f'bag {str(bag.path)!r} has no messages on {bag.namespace}/setpoint'
        raise BagError(msg)
    log_s = np.array([lt for lt, _ in states], dtype=np.int64)
    t = np.array([stamp_ns(m.header) for _, m in states], dtype=np.int64)
    sp_log = np.array([lt for lt, _ in setpoints], dtype=np.int64)
    sp_pos = np.array([m.position for _, m in setpoints], dtype=float)
    idx = np.searchsorted(sp_log, log_s, side='right') - 1
    r_zoh = np.where(idx >= 0, sp_pos[np.maximum(idx, 0)], np.nan)
    diags = {stamp_ns(m.header): m for _, m in bag.topics['controller_state']}
    r_used = np.array([getattr(diags.get(int(s)), 'setpoint', np.nan) for s in t], dtype=float)
    r_all = np.where(np.isfinite(r_used), r_used, r_zoh)
    keep = np.isfinite(r_all)
    cmd_by_stamp = {stamp_ns(m.header): m.voltage for _, m in bag.topics['valve_command']}
    order = np.argsort(t[keep], kind='stable')
    t_k = t[keep][order]
    # drop repeated stamps (a re-published state) so that time is strictly increasing
    uniq = np.concatenate(([True], np.diff(t_k) > 0))
    sel = np.flatnonzero(keep)[order][uniq]
    if len(sel) < 2:
        msg = f'bag {str(bag.path)!r} has fewer than two states after the first setpoint'
        raise BagError(msg)
    msgs = [states[i][1] for i in sel]
    stamps = t[sel]
    return Trace(
        t_s=(stamps - stamps[0]) * 1e-9,
        setpoint_m=r_all[sel],
        position_m=np.array([m.position for m in msgs], dtype=float),
        command_v=np.array([cmd_by_stamp.get(int(s), np.nan) for s in stamps], dtype=float),
        velocity_m_s=np.array([m.velocity for m in msgs], dtype=float),
        pressure_1_pa=np.array([m.pressure_1 for m in msgs], dtype=float),
        pressure_2_pa=np.array([m.pressure_2 for m in msgs], dtype=float),
        saturated=np.array([bool(getattr(diags.get(int(s)), 'saturated', False))
                            for s in stamps], dtype=bool),
    )


def read_trace(path: Path | str, *, namespace: str | None = None) -> Trace:
    """Read a bag and return its run as a :class:`~ca_tuner.records.Trace`."""
    return messages_to_trace(read_messages(path, namespace=namespace))


def iter_bags(paths: Sequence[Path | str]) -> Iterator[Path]:
    """Expand arguments to bag paths (a folder of bags gives each bag inside it).

    A folder that is not itself a bag but holds bags (subfolders with ``metadata.yaml``) gives
    those bags and also its interrupted recordings (``*.incomplete`` subfolders), in name
    order, so that a reader reports them instead of silently skipping them. Any other argument
    is given as is (and refused later by :func:`read_messages` if it is not a bag).
    """
    for raw in paths:
        path = Path(raw)
        if path.is_dir() and not (path / 'metadata.yaml').exists():
            inner = {p.parent for p in path.glob('*/metadata.yaml')}
            inner.update(p for p in path.glob('*' + INCOMPLETE_SUFFIX) if p.is_dir())
            if inner:
                yield from sorted(inner)
                continue
        yield path
