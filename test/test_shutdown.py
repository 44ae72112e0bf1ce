"""Ctrl-C and SIGTERM while messages flow: exit code 0, no traceback, a prompt exit.

Each case signals one executable, the single process (not its group, as ``ros2 launch`` does),
ten times with SIGINT and twice with SIGTERM. The instances of a round run side by side, each
axis in a namespace of its own (lockstep axes with their own clock), and each is signalled only
once its messages are seen flowing on the graph.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.serialization import serialize_message

from ca_tuner.bags.io import BagWriter
from pneu_msgs.msg import ActuatorState, ControllerState, PositionSetpoint
from pneu_util.early import has_handlers

#: signal -> process gone [s], the bound the suite promises. Before the programs ended with
#: pneu_util.early.exit_now, the interpreter's teardown of numpy/numba/scipy after main had
#: returned took up to 3 s here on a loaded machine (main itself returned within 0.2 s)
EXIT_BOUND_S = 2.0
#: signals per case: 10 SIGINT and 2 SIGTERM
SIGNALS = [signal.SIGINT] * 10 + [signal.SIGTERM] * 2
TOPIC_TYPES = {'state': ActuatorState, 'controller_state': ControllerState,
               'setpoint': PositionSetpoint}


def ros_ns(ns: str, mode: str) -> list[str]:
    """ROS arguments of a node of the axis ``ns`` (its own /clock in lockstep)."""
    return ['-r', f'__ns:={ns}'] + (['-r', f'/clock:={ns}/clock'] if mode == 'lockstep' else [])


def plant(ns: str, mode: str) -> tuple[str, str, list[str]]:
    return ('pneu_plant_sim', 'plant_sim', ['--ros-args', *ros_ns(ns, mode), '-p',
                                            f'clock_mode:={mode}', '-p', 'lockstep_max_rtf:=1.0'])


def controller(ns: str, mode: str) -> tuple[str, str, list[str]]:
    sim_time = 'true' if mode == 'lockstep' else 'false'
    return ('it2flc_controller', 'controller',
            ['--ros-args', *ros_ns(ns, mode), '-p', f'use_sim_time:={sim_time}'])


def sim_axis(ns: str, mode: str, composed: bool) -> tuple[str, str, list[str]]:
    args = ['--namespace', ns, '--clock-mode', mode, '--plant-arg=-p lockstep_max_rtf:=1.0']
    return ('pneu_bringup', 'sim_axis', args + (['--composed'] if composed else []))


@dataclass(frozen=True)
class Case:
    """What to signal (``target``), what it needs beside it, and where its output flows."""

    target: Callable[[str, Path], tuple[str, str, list[str]]]
    partners: Callable[[str], list[tuple[str, str, list[str]]]]
    flow_topic: str
    min_messages: int = 20
    #: instances side by side in one round. Few: with six axes side by side on two cores,
    #: Fast DDS's shared-memory transport was seen to take 2-4 s to tear down after the
    #: program itself had finished (all its Python-level shutdown within 0.2 s); with the UDP
    #: transport alone it did not
    parallel: int = 3


def _replay_bag(tmp: Path) -> Path:
    bag = tmp / 'setpoints'
    if not bag.exists():
        writer = BagWriter(bag, storage='mcap')
        for k in range(100):
            msg = PositionSetpoint(position=0.001 * (k % 10))
            msg.header.stamp.sec, msg.header.stamp.nanosec = 0, k * 10_000_000
            writer.write_cdr('setpoint', serialize_message(msg), k * 10_000_000)
        writer.close()
    return bag


def _tuner(ns: str, tmp: Path) -> tuple[str, str, list[str]]:
    return ('ca_tuner', 'tuner', [
        '--ros-args', '-r', f'__ns:={ns}',
        '-p', f"namespaces:=['{ns}']", '-p', f'output_dir:={tmp / ("tuner" + ns[1:])}',
        '-p', 'population:=4', '-p', 'iterations:=50', '-p', 'hold_s:=0.1',
        '-p', 'episode_s:=0.3'])


CASES: dict[str, Case] = {
    **{f'plant_sim-{mode}': Case(lambda ns, tmp, m=mode: plant(ns, m),
                                 lambda ns, m=mode: [controller(ns, m)], 'state')
       for mode in ('realtime', 'lockstep')},
    **{f'controller-{mode}': Case(lambda ns, tmp, m=mode: controller(ns, m),
                                  lambda ns, m=mode: [plant(ns, m)], 'controller_state')
       for mode in ('realtime', 'lockstep')},
    **{f'sim_axis-{kind}-{mode}': Case(
        lambda ns, tmp, m=mode, c=(kind == 'composed'): sim_axis(ns, m, c),
        lambda ns: [], 'controller_state')
       for kind in ('supervised', 'composed') for mode in ('realtime', 'lockstep')},
    'replay_bag': Case(lambda ns, tmp: ('ca_tuner', 'replay_bag', [
        str(_replay_bag(tmp)), '--loop', '--wait-subscribers', '0', '--ros-args', '-r',
        f'__ns:={ns}']), lambda ns: [], 'setpoint'),
    'tuner': Case(_tuner, lambda ns: [plant(ns, 'lockstep'), controller(ns, 'lockstep')],
                  'setpoint', min_messages=2, parallel=2),
}


def _run_round(spawn: Any, probe: Any, tmp: Path, case: Case, tag: str,
               signals: list[signal.Signals]) -> list[tuple[str, Any, float, int]]:
    """Start one instance per signal, wait for their flow, signal each; the outcomes."""
    counts: dict[str, int] = {}
    subs = []
    targets = []
    for i, _ in enumerate(signals):
        ns = f'/sd{tag}{i}'
        counts[ns] = 0
        qos = (qos_profile_sensor_data if case.flow_topic == 'state'
               else QoSProfile(depth=100))

        def count(msg: Any, ns: str = ns) -> None:
            # a controller's diagnostics count only when they answer a state (its stale
            # timer publishes them without any): then the plant beside it is up as well
            if getattr(msg, 'safe_reason', None) != ControllerState.SAFE_STALE_STATE:
                counts[ns] += 1

        subs.append(probe.node.create_subscription(
            TOPIC_TYPES[case.flow_topic], f'{ns}/{case.flow_topic}', count, qos))
        for j, (pkg, name, args) in enumerate(case.partners(ns)):
            spawn.start(pkg, name, args, label=f'partner{tag}{i}-{j}')
        pkg, name, args = case.target(ns, tmp)
        targets.append((ns, spawn.start(pkg, name, args, label=f'target{tag}{i}')))
    try:
        probe.wait_until(lambda: all(n >= case.min_messages for n in counts.values()), 90.0,
                         f'messages on {case.flow_topic} of every instance ({counts})')
    except AssertionError as err:  # say what the programs said
        tails = {label: spawn.log(label)[-700:] for label, _ in spawn.procs}
        raise AssertionError(f'{err}; logs: {tails}') from None
    results = []
    for (ns, proc), sig in zip(targets, signals, strict=True):
        start = counts[ns]
        probe.wait_until(lambda ns=ns, start=start: counts[ns] > start, 30.0,
                         f'{ns}: messages still flowing')
        t0 = time.monotonic()
        os.kill(proc.pid, sig)  # the process alone, not its group
        try:
            code: Any = proc.wait(EXIT_BOUND_S + 5.0)
        except subprocess.TimeoutExpired:
            code = 'still running'
        elapsed = time.monotonic() - t0
        results.append((signal.Signals(sig).name, code, elapsed, -1))
    for sub in subs:
        probe.node.destroy_subscription(sub)
    return results


@pytest.mark.parametrize('name', sorted(CASES))
def test_signal_ends_cleanly_while_messages_flow(spawn, probe, tmp_path, name) -> None:
    """10x SIGINT, 2x SIGTERM: exit code 0, no traceback, within EXIT_BOUND_S each."""
    case = CASES[name]
    outcomes = []
    rounds = [SIGNALS[i:i + case.parallel] for i in range(0, len(SIGNALS), case.parallel)]
    for r, signals in enumerate(rounds):
        results = _run_round(spawn, probe, tmp_path, case, f'{r}', signals)
        for i, (sig, code, elapsed, _) in enumerate(results):
            log = spawn.log(f'target{r}{i}')
            outcomes.append((sig, code, round(elapsed, 3), log.count('Traceback'),
                             log[-600:] if code != 0 or 'Traceback' in log else ''))
        spawn.stop_all()
        spawn.procs.clear()
    bad = [o for o in outcomes if o[1] != 0 or o[2] > EXIT_BOUND_S or o[3]]
    n_int = sum(1 for o in outcomes if o[0] == 'SIGINT')
    n_term = len(outcomes) - n_int
    assert not bad, (f'{name}: {len(bad)} of {len(outcomes)} unclean '
                     f'({n_int} SIGINT, {n_term} SIGTERM): {bad}')
    assert n_int == 10 and n_term == 2


#: SIGINT this long [s] after the program has its first handlers (pneu_util.early): 0 lands
#: inside the heavy imports, the longer ones in the node set-up or once it runs
STARTUP_DELAYS_S = [0.0, 0.0, 0.1, 0.3, 0.6, 1.0, 2.0]
STARTUP_CASES: dict[str, Callable[[str, Path], tuple[str, str, list[str]]]] = {
    'plant_sim': lambda ns, tmp: plant(ns, 'lockstep'),
    'controller': lambda ns, tmp: controller(ns, 'realtime'),
    'sim_axis': lambda ns, tmp: sim_axis(ns, 'realtime', False),
    'sim_axis-composed': lambda ns, tmp: sim_axis(ns, 'lockstep', True),
    'tuner': _tuner,
    'replay_bag': CASES['replay_bag'].target,
}


@pytest.mark.parametrize('name', sorted(STARTUP_CASES))
def test_signal_during_startup_ends_cleanly(spawn, tmp_path, name) -> None:
    """SIGINT while the program imports and builds its nodes: exit 0, no traceback.

    Python itself turns a SIGINT into a KeyboardInterrupt from its first instructions on; the
    executables replace that handler with a recording one before their heavy imports, which
    the test sees as SIGTERM becoming caught (Python alone does not catch SIGTERM). The signal
    is sent from then on; the short window before it (the interpreter and the console-script
    wrapper, about 0.1 s) is outside what a program can change.
    """
    outcomes = []
    for i, delay in enumerate(STARTUP_DELAYS_S):
        pkg, exe, args = STARTUP_CASES[name](f'/su{i}', tmp_path)
        proc = spawn.start(pkg, exe, args, label=f'start{i}')
        deadline = time.monotonic() + 30.0
        while not has_handlers(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.001)
        assert has_handlers(proc.pid), f'{exe} never installed its handlers'
        time.sleep(delay)
        os.kill(proc.pid, signal.SIGINT)
        try:
            code: Any = proc.wait(EXIT_BOUND_S + 5.0)
        except subprocess.TimeoutExpired:
            code = 'still running'
        log = spawn.log(f'start{i}')
        outcomes.append((delay, code, log.count('Traceback'), 'during start-up' in log,
                         log[-400:] if code != 0 or 'Traceback' in log else ''))
        spawn.stop_all()
        spawn.procs.clear()
    bad = [o for o in outcomes if o[1] != 0 or o[2]]
    assert not bad, f'{name}: {len(bad)} of {len(outcomes)} unclean: {bad}'
    assert any(o[3] for o in outcomes), f'{name}: no signal landed in the imports: {outcomes}'
