"""ROS benchmark: lockstep speed-up and real-time state-to-command latency (plant + controller).

Run inside the workspace (``make bench`` or ``source scripts/env.sh; python bench/bench_ros.py``).

* Lockstep: plant_sim (lockstep) + controller (use_sim_time) on a 0.05 m step; speed-up =
  simulated seconds per wall second, with the EventsExecutor (default) and the standard
  SingleThreadedExecutor (``PNEU_EXECUTOR=single``, the baseline), and with /clock every step.
* Real time at 1 kHz, separate processes: a probe node records every state and command;
  latency = arrival of the command at the probe minus its stamp (= the stamp of the state it
  answers, set by plant_sim when it published that state, same machine clock): plant ->
  controller -> probe. A missed cycle is a state with no command carrying its stamp.
* Composed (both nodes in one process on one EventsExecutor, as ``sim_axis --composed``):
  lockstep speed-up, and real-time latency measured at the plant (command arrival minus the
  stamp of the state it answers).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))

from ros_harness import ProcessGroup, isolated_domain  # noqa: E402


def _axis(group: ProcessGroup, mode: str, executor: str, clock_period: float = 0.01) -> None:
    env = {'PNEU_EXECUTOR': executor}
    group.start('pneu_plant_sim', 'plant_sim',
                ['--ros-args', '-p', f'clock_mode:={mode}',
                 '-p', f'clock_period_s:={clock_period}'],
                env=env, label=f'plant-{mode}-{executor}')
    group.start('it2flc_controller', 'controller',
                ['--ros-args', '-p', f"use_sim_time:={'true' if mode == 'lockstep' else 'false'}"],
                env=env, label=f'ctrl-{mode}-{executor}')


def lockstep_speedup(executor: str, seconds: float, clock_period: float = 0.01) -> float:
    """Simulated seconds per wall second over ``seconds`` of wall time."""
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, qos_profile_sensor_data

    from pneu_msgs.msg import ActuatorState, PositionSetpoint

    with tempfile.TemporaryDirectory() as tmp:
        group = ProcessGroup(Path(tmp))
        try:
            _axis(group, 'lockstep', executor, clock_period)
            rclpy.init()
            node = Node('bench_probe')
            pub = node.create_publisher(PositionSetpoint, 'setpoint', 10)
            last = [0.0]
            qos = QoSProfile(depth=1, reliability=qos_profile_sensor_data.reliability)
            node.create_subscription(
                ActuatorState, 'state',
                lambda m: last.__setitem__(0, m.header.stamp.sec + m.header.stamp.nanosec * 1e-9),
                qos)
            deadline = time.monotonic() + 30
            while (pub.get_subscription_count() == 0 or last[0] == 0.0) \
                    and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.05)
            pub.publish(PositionSetpoint(position=0.05))
            time.sleep(0.5)  # let the loop lock in
            for _ in range(3):
                rclpy.spin_once(node, timeout_sec=0.05)
            s0, w0 = last[0], time.monotonic()
            time.sleep(seconds)
            for _ in range(3):
                rclpy.spin_once(node, timeout_sec=0.05)
            speed = (last[0] - s0) / (time.monotonic() - w0)
            node.destroy_node()
            rclpy.try_shutdown()
            return speed
        finally:
            group.stop_all()


def realtime_latency(executor: str, seconds: float) -> dict[str, float]:
    """Latency p50/p99/max [ms] and missed cycles at 1 kHz real time."""
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, qos_profile_sensor_data

    from pneu_msgs.msg import ActuatorState, PositionSetpoint, ValveCommand

    with tempfile.TemporaryDirectory() as tmp:
        group = ProcessGroup(Path(tmp))
        try:
            _axis(group, 'realtime', executor)
            rclpy.init()
            node = Node('bench_probe')
            pub = node.create_publisher(PositionSetpoint, 'setpoint', 10)
            states: list[int] = []
            lat: dict[int, float] = {}
            recording = [False]
            clock = node.get_clock()
            qos = QoSProfile(depth=1000, reliability=qos_profile_sensor_data.reliability)

            def on_state(m: ActuatorState) -> None:
                if recording[0]:
                    states.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)

            def on_cmd(m: ValveCommand) -> None:
                stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                lat[stamp] = (clock.now().nanoseconds - stamp) * 1e-6

            node.create_subscription(ActuatorState, 'state', on_state, qos)
            node.create_subscription(ValveCommand, 'valve_command', on_cmd, qos)
            deadline = time.monotonic() + 30
            while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.05)
            pub.publish(PositionSetpoint(position=0.05))
            t_end = time.monotonic() + 1.0
            while time.monotonic() < t_end:
                rclpy.spin_once(node, timeout_sec=0.01)
            recording[0] = True
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                rclpy.spin_once(node, timeout_sec=0.01)
            recording[0] = False
            t_end = time.monotonic() + 0.5
            while time.monotonic() < t_end:
                rclpy.spin_once(node, timeout_sec=0.01)
            node.destroy_node()
            rclpy.try_shutdown()
        finally:
            group.stop_all()
    got = np.array([lat[s] for s in states if s in lat])
    missed = sum(1 for s in states if s not in lat)
    span = (states[-1] - states[0]) * 1e-9 if len(states) > 1 else 0.0
    return {'states': len(states), 'rate_hz': (len(states) - 1) / span if span else 0.0,
            'p50_ms': float(np.percentile(got, 50)) if got.size else float('nan'),
            'p99_ms': float(np.percentile(got, 99)) if got.size else float('nan'),
            'max_ms': float(got.max()) if got.size else float('nan'), 'missed': missed}


def composed(mode: str, seconds: float) -> dict[str, float]:
    """plant_sim + controller composed in this process (as ``sim_axis --composed``).

    Lockstep: speed-up. Real time: latency measured where it matters, at the plant: arrival of
    each command minus the stamp of the state it answers; missed = ticks without a command.
    """
    import numpy as np
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import qos_profile_sensor_data

    from it2flc_controller.node import ControllerNode
    from pneu_msgs.msg import PositionSetpoint, ValveCommand
    from pneu_plant_sim.node import PlantSimNode

    rclpy.init()
    plant = PlantSimNode(parameter_overrides=[Parameter('clock_mode', value=mode)])
    ctrl = ControllerNode(parameter_overrides=[
        Parameter('use_sim_time', value=mode == 'lockstep')])
    lat: list[int] = []
    stamps: set[int] = set()
    forward = plant._on_command

    def on_cmd(msg: ValveCommand) -> None:  # the plant's own callback, timed
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        lat.append(plant.get_clock().now().nanoseconds - stamp)
        stamps.add(stamp)
        forward(msg)

    for sub in list(plant.subscriptions):
        plant.destroy_subscription(sub)
    plant.create_subscription(ValveCommand, 'valve_command', on_cmd, qos_profile_sensor_data)
    published: list[int] = []
    publish = plant._state_pub.publish

    def on_state(msg) -> None:
        published.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        publish(msg)

    plant._state_pub.publish = on_state
    pub = ctrl.create_publisher(PositionSetpoint, 'setpoint', 10)
    ex = EventsExecutor()
    ex.add_node(plant)
    ex.add_node(ctrl)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 1.0:
        ex.spin_once(timeout_sec=0.01)
    pub.publish(PositionSetpoint(position=0.05))
    lat.clear()
    n_pub = len(published)
    s0, w0 = plant._t_ns, time.monotonic()
    while time.monotonic() - w0 < seconds:
        ex.spin_once(timeout_sec=0.01)
    wall = time.monotonic() - w0
    sim = (plant._t_ns - s0) * 1e-9
    window = published[n_pub:-5]
    missed = sum(1 for s in window if s not in stamps)
    ex.shutdown()
    plant.destroy_node()
    ctrl.destroy_node()
    rclpy.try_shutdown()
    a = np.array(lat) * 1e-6
    return {'speedup': sim / wall, 'states': len(window), 'missed': missed,
            'p50_ms': float(np.percentile(a, 50)), 'p99_ms': float(np.percentile(a, 99)),
            'max_ms': float(a.max()), 'rate_hz': len(window) / wall}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=60.0, help='real-time run length [s]')
    ap.add_argument('--lockstep-seconds', type=float, default=5.0)
    ap.add_argument('--quick', action='store_true', help='10 s real-time runs')
    args = ap.parse_args()
    seconds = 10.0 if args.quick else args.seconds
    with isolated_domain():
        rows = []
        ev = lockstep_speedup('events', args.lockstep_seconds)
        ev1 = lockstep_speedup('events', args.lockstep_seconds, clock_period=0.0)
        st = lockstep_speedup('single', args.lockstep_seconds)
        rows.append(('lockstep speed-up, EventsExecutor, /clock 100 Hz', f'{ev:.2f}x',
                     f'{ev / st:.2f}x vs SingleThreadedExecutor ({st:.2f}x)'))
        rows.append(('lockstep speed-up, EventsExecutor, /clock every step', f'{ev1:.2f}x', ''))
        comp = composed('lockstep', args.lockstep_seconds)
        rows.append(('lockstep speed-up, composed (sim_axis --composed)',
                     f"{comp['speedup']:.2f}x",
                     f"{comp['speedup'] / ev:.2f}x vs separate processes"))
        rt = realtime_latency('events', seconds)
        rs = realtime_latency('single', min(seconds, 10.0))
        rows.append((f'1 kHz real time, {seconds:.0f} s: state rate', f"{rt['rate_hz']:.0f} Hz",
                     f"{rt['states']} states"))
        rows.append(('  latency p50 / p99 / max', f"{rt['p50_ms']:.3f} / {rt['p99_ms']:.3f} / "
                     f"{rt['max_ms']:.3f} ms",
                     f"single executor: {rs['p50_ms']:.3f} / {rs['p99_ms']:.3f} / "
                     f"{rs['max_ms']:.3f} ms"))
        rows.append(('  missed cycles', f"{rt['missed']} of {rt['states']}",
                     f"single executor: {rs['missed']} of {rs['states']}"))
        cr = composed('realtime', seconds)
        rows.append((f'1 kHz real time composed, {seconds:.0f} s: tick rate',
                     f"{cr['rate_hz']:.0f} Hz", f"{cr['states']} states"))
        rows.append(('  latency at the plant p50 / p99 / max',
                     f"{cr['p50_ms']:.3f} / {cr['p99_ms']:.3f} / {cr['max_ms']:.3f} ms",
                     'state publish -> command arrival, same process'))
        rows.append(('  missed cycles (state without command)',
                     f"{cr['missed']} of {cr['states']}", ''))
    print(f'{"ROS (plant_sim + controller processes)":<55} {"ours":>26}  baseline / note')
    for name, value, note in rows:
        print(f'{name:<55} {value:>26}  {note}')
    return 0


if __name__ == '__main__':
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    sys.exit(main())
