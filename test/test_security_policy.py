"""The shipped SROS2 policy (pneu_bringup/security/policy.xml) against what the nodes create.

Each executable is started with its axis in a namespace, its publishers, subscriptions,
services and clients are read from the ROS graph, and they must equal, both ways, what the
profiles of the executable's enclave allow (resolved for that namespace): a node that gains a
topic or a service without the policy, or a policy entry that no node uses, fails here. This
machine's ROS build has DDS security compiled out, so the policy is checked against the
graph, not enforced.
"""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest
from ament_index_python.packages import get_package_share_directory

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / 'src' / 'pneu_bringup' / 'security' / 'policy.xml'
KINDS = ('publish', 'subscribe', 'reply', 'request')

#: executable -> its enclave in the policy
ENCLAVE = {'plant_sim': '/pneu_servo/plant_sim', 'controller': '/pneu_servo/controller',
           'tuner': '/pneu_servo/tuner', 'replay_bag': '/pneu_servo/replay_bag',
           'sim_axis': '/pneu_servo/sim_axis'}


def read_policy(path: Path) -> dict[str, dict[str, dict[str, set[str]]]]:
    """Enclave path -> node name -> kind (publish, subscribe, reply, request) -> expressions
    (every profile of the file has ns="/")."""
    policy: dict[str, dict[str, dict[str, set[str]]]] = {}
    root = ET.parse(path).getroot()
    assert root.tag == 'policy' and root.get('version') == '0.2.0'
    for enclave in root.iterfind('enclaves/enclave'):
        nodes = policy.setdefault(enclave.get('path', ''), {})
        for profile in enclave.iterfind('profiles/profile'):
            assert profile.get('ns') == '/', ET.tostring(profile)
            rules = nodes.setdefault(profile.get('node', ''), {k: set() for k in KINDS})
            for group in profile:
                items = {e.text or '' for e in group}
                for kind in KINDS:
                    if group.get(kind) == 'ALLOW':
                        rules[kind] |= items
    return policy


def resolve(expression: str, ns: str, node: str) -> str:
    """The absolute name of a policy expression for ``node`` in namespace ``ns``."""
    if expression.startswith('/'):
        return expression
    if expression.startswith('~'):
        return f'{ns.rstrip("/")}/{node}/{expression[1:].lstrip("/")}'
    return f'{ns.rstrip("/")}/{expression}'


def allowed(rules: dict[str, set[str]], ns: str, node: str) -> dict[str, set[str]]:
    return {kind: {resolve(e, ns, node) for e in exprs} for kind, exprs in rules.items()}


def created(graph: Any, node: str, ns: str) -> dict[str, set[str]]:
    """What ``node`` in ``ns`` has on the graph, by the policy's kinds."""
    def names(query: Any) -> set[str]:
        try:
            return {name for name, _ in query(node, ns)}
        except Exception as err:  # noqa: BLE001 - rclpy's NodeNameNonExistentError: not up yet
            if 'nonexistent node' not in str(err):
                raise
            return set()
    return {'publish': names(graph.get_publisher_names_and_types_by_node),
            'subscribe': names(graph.get_subscriber_names_and_types_by_node),
            'reply': names(graph.get_service_names_and_types_by_node),
            'request': names(graph.get_client_names_and_types_by_node)}


def test_policy_is_installed_and_well_formed() -> None:
    """The installed policy is the source file; every executable has its enclave."""
    installed = Path(get_package_share_directory('pneu_bringup')) / 'security' / 'policy.xml'
    assert installed.read_bytes() == SOURCE.read_bytes()
    policy = read_policy(SOURCE)
    assert set(policy) == set(ENCLAVE.values())
    # the composed sim_axis process holds exactly the plant's and the controller's profiles
    assert policy['/pneu_servo/sim_axis'] == {
        'plant_sim': policy['/pneu_servo/plant_sim']['plant_sim'],
        'controller': policy['/pneu_servo/controller']['controller']}


def test_resolve_names() -> None:
    """Relative, private and absolute expressions resolve as rcl resolves names."""
    assert resolve('state', '/axis1', 'plant_sim') == '/axis1/state'
    assert resolve('~reset', '/axis1', 'plant_sim') == '/axis1/plant_sim/reset'
    assert resolve('/clock', '/axis1', 'plant_sim') == '/clock'
    assert resolve('state', '/', 'plant_sim') == '/state'


def _bag(path: Path) -> Path:
    """A bag of 1 s with setpoints and states (what ``replay_bag --topics both`` replays)."""
    from rclpy.serialization import serialize_message

    from ca_tuner.bags.io import BagWriter
    from pneu_msgs.msg import ActuatorState, PositionSetpoint

    writer = BagWriter(path, storage='mcap')
    for k in range(100):
        t_ns = k * 10_000_000
        for topic, msg in (('setpoint', PositionSetpoint(position=0.01)),
                           ('state', ActuatorState(position=0.001 * k))):
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
            writer.write_cdr(topic, serialize_message(msg), t_ns)
    writer.close()
    return path


@pytest.mark.parametrize('ns', ['/', '/axis1'])
def test_policy_matches_the_nodes(spawn: Any, probe: Any, tmp_path: Path, ns: str) -> None:
    """Every node of plant_sim (lockstep), controller, tuner and replay_bag creates exactly
    what its profile allows, in the root namespace and in an axis namespace."""
    policy = read_policy(SOURCE)
    ros = ['--ros-args', '-r', f'__ns:={ns}']
    sim = ['-p', 'use_sim_time:=true']
    spawn.start('pneu_plant_sim', 'plant_sim', [*ros, '-p', 'clock_mode:=lockstep'],
                label='plant_sim')
    spawn.start('it2flc_controller', 'controller', [*ros, *sim], label='controller')
    spawn.start('ca_tuner', 'tuner', [*ros, *sim, '-p', f"namespaces:=['{ns}']",
                                      '-p', f'output_dir:={tmp_path / "tuner"}',
                                      '-p', 'population:=4', '-p', 'iterations:=50',
                                      '-p', 'hold_s:=0.1', '-p', 'episode_s:=0.3'],
                label='tuner')
    # the replay in a namespace of its own, so that its states do not meet the live axis
    replay_ns = f'{ns.rstrip("/")}/replayed'
    spawn.start('ca_tuner', 'replay_bag', [str(_bag(tmp_path / 'both')), '--loop', '--topics',
                                           'both', '--wait-subscribers', '0', '--ros-args',
                                           '-r', f'__ns:={replay_ns}'], label='replay_bag')
    expected = {
        (node, node_ns): allowed(rules, node_ns, node)
        for exe, node_ns in (('plant_sim', ns), ('controller', ns), ('tuner', ns),
                             ('replay_bag', replay_ns))
        for node, rules in policy[ENCLAVE[exe]].items()}
    graph = probe.node
    seen: dict[tuple[str, str], dict[str, set[str]]] = {}

    def all_match() -> bool:
        for node, node_ns in expected:
            seen[(node, node_ns)] = created(graph, node, node_ns)
        return seen == expected

    # the graph fills in as discovery proceeds: wait until it shows everything (or time out
    # and show the difference)
    deadline = time.monotonic() + 60.0
    while not all_match() and time.monotonic() < deadline:
        time.sleep(0.5)
    diffs = {f'{n_ns}/{node}': {kind: {'created, not allowed': sorted(got[kind] - want[kind]),
                                       'allowed, not created': sorted(want[kind] - got[kind])}
                                for kind in KINDS if got[kind] != want[kind]}
             for (node, n_ns), want in expected.items()
             if (got := seen[(node, n_ns)]) != want}
    assert not diffs, diffs
