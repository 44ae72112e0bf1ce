"""``make demo``: the closed loop on the simulated axis, over ROS, with a report.

1. Brings up plant_sim + controller in lockstep (supervised processes, as ``sim_axis``).
2. Runs a 0.1 m step from mid-stroke (hold 0.2 s, step, 1.5 s in all) with the default gains,
   records the episode's topics to an mcap bag, scores the bag with the metrics module.
3. Prints rise time, settling time, overshoot, steady-state error and ISE, and the output
   folder (default ``out/demo``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', type=Path, default=ROOT / 'out' / 'demo')
    ap.add_argument('--step', type=float, default=0.1, help='step size [m]')
    ap.add_argument('--duration', type=float, default=1.5, help='episode length [s, sim]')
    ap.add_argument('--params-file', help='controller parameter YAML to use')
    args = ap.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', '42')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

    import rclpy

    from ca_tuner.bag import read_trace
    from ca_tuner.episode_node import EpisodeRunner, step_profile
    from ca_tuner.metrics import step_metrics
    from it2flc_controller.bringup import Supervisor, node_commands

    out: Path = args.out
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    cmds = node_commands('', 'lockstep', args.params_file)
    print(f'[demo] bringing up plant_sim + controller in lockstep (logs in {out}/logs)')
    with Supervisor(cmds, log_dir=out / 'logs') as sup:
        rclpy.init()
        runner = EpisodeRunner('', use_sim_time=True)
        try:
            runner.wait_for_axis(30.0)
            print(f'[demo] {runner.reset_axis()}')
            wall = time.monotonic()
            res = runner.run_episode(step_profile(0.0, args.step, 0.2), args.duration,
                                     out / 'step_bag', step_size_m=args.step)
            wall = time.monotonic() - wall
        finally:
            runner.close()
            rclpy.try_shutdown()
        dead = sup.dead()
        if dead:
            print(f'[demo] error: {dead[0][0]} died (code {dead[0][1]}); see {out}/logs')
            return 1
    if not res.completed:
        print(f'[demo] episode {res.message}')
        return 1
    trace = read_trace(res.bag)
    m = step_metrics(trace.t_s, trace.setpoint_m, trace.position_m, trace.command_v,
                     u_limits=(-10.0, 10.0))
    speed = res.duration_s / wall
    rows = [('rise time 10-90%', m.rise_time_s * 1e3, 'ms'),
            ('settling time 2%', m.settling_time_s * 1e3, 'ms'),
            ('overshoot', m.overshoot_pct, '%'),
            ('steady-state error', m.steady_state_error_m * 1e3, 'mm'),
            ('ISE (eq 20)', m.ise_m2s * 1e6, 'mm^2 s'),
            ('saturated commands', m.saturation_share * 100, '%')]
    print(f'[demo] {args.step} m step from mid-stroke over ROS (lockstep, {res.n_states} states,'
          f' {res.duration_s:.2f} s sim in {wall:.2f} s wall = {speed:.1f}x real time)')
    for name, value, unit in rows:
        print(f'  {name:<22} {value:10.3f} {unit}')
    (out / 'step_metrics.json').write_text(json.dumps(
        {'bag': str(res.bag), 'metrics': m.to_dict(), 'lockstep_speedup': speed}, indent=2))
    print(f'[demo] bag: {res.bag}\n[demo] output folder: {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
