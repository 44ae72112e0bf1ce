"""``make demo``: tuning, the closed loop on the simulated axis over ROS, and a report.

1. Offline tuning (``tune_offline``, the paper-sized CA run: population 20, 50 iterations, a
   3 s 0.1 m step, nominal plant) of the IT2-FLC with pressure feedback (Kp, Kd, Ka, k_pf).
2. Brings up plant_sim + controller in lockstep (supervised processes, as ``sim_axis``), once
   with the default gains and once with the tuned ``controller.yaml``.
3. Each time runs a 0.1 m step from mid-stroke (hold 0.2 s, step, 1.5 s in all), records the
   episode's topics to an mcap bag, scores the bag with the metrics module, and compares it
   with the core loop's prediction for the same gains.
4. Prints rise time, settling time, overshoot, steady-state error and ISE, and writes a short
   report (``report.md`` + PNG) into the output folder it prints (default ``out/demo``).
5. Runs the small-budget evaluation (``evaluate --quick``: the paper's experiments, baselines,
   corners, the plant's physical limit) into ``out/demo/evaluation``; ``--full-evaluate`` runs
   the full budgets instead (as ``make evaluate``; about 21 minutes on 2 cores),
   ``--no-evaluate`` skips it.

The whole demo takes well under 3 minutes once the workspace is set up; it prints a line per
stage and, at the end, how to run the full evaluation.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
#: runs of one ROS episode before the demo gives up on an invalid one
EPISODE_ATTEMPTS = 3


def run_step_over_ros(out: Path, label: str, params_file: Path | None, step: float,
                      duration: float) -> tuple[object, float, float]:
    """Bring up the axis, run the step, return (trace, sim seconds, wall seconds)."""
    import rclpy

    from ca_tuner.bags.io import read_trace
    from ca_tuner.errors import TunerError
    from ca_tuner.ros.episode_node import EpisodeRunner
    from ca_tuner.tuning.settings import Invalid, retry_invalid
    from pneu_bringup.bringup import Supervisor, node_commands

    # paced lockstep so that this recorder loses nothing; the episode is the deterministic one
    # the tuner uses (reset-flagged start, setpoints scheduled on the state stamps)
    cmds = node_commands('', 'lockstep', str(params_file) if params_file else None,
                         plant_args=['-p', 'lockstep_max_rtf:=1.5'])
    bags = (out / (f'{label}_bag' if n == 1 else f'{label}_bag_{n}')
            for n in range(1, EPISODE_ATTEMPTS + 1))
    failure = None
    with Supervisor(cmds, log_dir=out / 'logs' / label) as sup:
        rclpy.init()
        runner = EpisodeRunner('', use_sim_time=True)

        def attempt() -> tuple[Any, float] | Invalid:
            wall = time.monotonic()
            res = runner.run_reset_step(0.0, step, 0.2, duration - 0.2, next(bags))
            if not (res.completed and res.valid):
                return Invalid(res.message)
            return res, time.monotonic() - wall

        def rerun(why: str, n: int) -> None:
            print(f'[demo]   episode {label} invalid ({why}): run again '
                  f'({n}/{EPISODE_ATTEMPTS - 1})', flush=True)

        try:
            runner.wait_for_axis(30.0)  # each episode confirms its start setpoint itself
            # an invalid episode (e.g. this process starved and lost states on a busy
            # machine) is detected and run again, as the tuner does
            try:
                res, wall = retry_invalid(attempt, EPISODE_ATTEMPTS - 1,
                                          where=f'episode {label}', on_retry=rerun)
            except TunerError as err:
                failure = str(err)
        finally:
            runner.close()
            rclpy.try_shutdown()
        dead = sup.dead()
        if dead:
            raise RuntimeError(f'{dead[0][0]} died (code {dead[0][1]}); see {out}/logs')
    if failure is not None:
        raise RuntimeError(failure)
    return read_trace(res.bag), res.duration_s, wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', type=Path, default=ROOT / 'out' / 'demo')
    ap.add_argument('--step', type=float, default=0.1, help='step size [m]')
    ap.add_argument('--duration', type=float, default=1.5, help='episode length [s, sim]')
    ap.add_argument('--iterations', type=int, default=50, help='CA generations (Table 3: 50)')
    ap.add_argument('--no-evaluate', action='store_true', help='skip the evaluation report')
    ap.add_argument('--full-evaluate', action='store_true',
                    help='the full-budget evaluation (as make evaluate; about 21 minutes)')
    ap.add_argument('--quick-evaluate', action='store_true',
                    help='the small-budget evaluation (the default; kept for old scripts)')
    args = ap.parse_args()
    demo_start = time.monotonic()
    os.environ.setdefault('ROS_DOMAIN_ID', '42')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import yaml

    from ca_tuner.cli import tune_offline
    from ca_tuner.scoring.closed_loop import simulate_scalar
    from ca_tuner.scoring.metrics import step_metrics
    from ca_tuner.scoring.profile import Profile
    from it2flc_controller import ControllerConfig
    from pneu_plant_sim.params import PlantParams

    out: Path = args.out
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    print('[demo] 1/4 offline tuning (CA, population 20, '
          f'{args.iterations} iterations, 3 s step, nominal plant) ...', flush=True)
    wall = time.monotonic()
    code = tune_offline.main(['--out', str(out / 'tune'), '--vars', 'Kp,Kd,Ka,k_pf',
                              '--iterations', str(args.iterations), '--no-progress'])
    tune_wall = time.monotonic() - wall
    if code != 0:
        print(f'[demo] error: tune_offline exited {code}')
        return 1
    tuned_yaml = out / 'tune' / 'controller.yaml'
    tuned_params = yaml.safe_load(tuned_yaml.read_text())['/**']['ros__parameters']
    tuned = ControllerConfig.from_params(tuned_params)
    print(f'[demo]   tuned in {tune_wall:.1f} s: kp={tuned.kp:.4g} 1/m, kd={tuned.kd:.4g} s/m, '
          f'ka={tuned.ka:.4g} V, k_pf={tuned.k_pf:.4g} V/N  ({tuned_yaml})')

    rows = {}
    for n, (label, cfg, pfile) in enumerate((('default', ControllerConfig(), None),
                                             ('tuned', tuned, tuned_yaml)), start=2):
        print(f'[demo] {n}/4 {args.step} m step over ROS with the {label} gains '
              '(plant_sim + controller, lockstep) ...', flush=True)
        trace, sim_s, wall_s = run_step_over_ros(out, label, pfile, args.step, args.duration)
        ros = step_metrics(trace.t_s, trace.setpoint_m, trace.position_m, trace.command_v,
                           u_limits=(cfg.u_min, cfg.u_max))
        core_trace = simulate_scalar(cfg, PlantParams.nominal(),
                                     Profile.step(args.step, 0.2), args.duration)
        core = step_metrics(core_trace.t_s, core_trace.setpoint_m, core_trace.position_m,
                            core_trace.command_v, u_limits=(cfg.u_min, cfg.u_max))
        rows[label] = (ros, core, trace, core_trace, sim_s / wall_s)
    names = [('rise time 10-90%', 'rise_time_s', 1e3, 'ms'),
             ('settling time 2%', 'settling_time_s', 1e3, 'ms'),
             ('overshoot', 'overshoot_pct', 1.0, '%'),
             ('steady-state error', 'steady_state_error_m', 1e3, 'mm'),
             ('ISE (eq 20)', 'ise_m2s', 1e6, 'mm^2 s'),
             ('saturated commands', 'saturation_share', 100.0, '%')]
    head = f'  {"":<22} {"default ROS":>12} {"(core)":>10} {"tuned ROS":>12} {"(core)":>10}'
    print(f'[demo] {args.step} m step from mid-stroke; ROS = scored from the recorded bag, '
          'core = the same gains on the core loop')
    print(head)
    lines = []
    for title, key, scale, unit in names:
        vals = [getattr(rows[lab][i], key) * scale for lab in ('default', 'tuned')
                for i in (0, 1)]
        line = f'  {title:<22} ' + ' '.join(f'{v:>11.3f}' for v in vals) + f'  {unit}'
        print(line)
        lines.append(f'| {title} [{unit}] | ' + ' | '.join(f'{v:.3f}' for v in vals) + ' |')
    speed = [rows[lab][4] for lab in ('default', 'tuned')]
    print(f'[demo] lockstep ran at {speed[0]:.1f}x / {speed[1]:.1f}x real time '
          '(paced at 1.5x so that the recorder keeps up)')

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for lab, style in (('default', '--'), ('tuned', '-')):
        ros, core, trace, core_trace, _ = rows[lab]
        axes[0].plot(trace.t_s, trace.position_m * 1e3, style, label=f'{lab} (ROS bag)')
        axes[0].plot(core_trace.t_s, core_trace.position_m * 1e3, ':', label=f'{lab} (core)')
        axes[1].plot(trace.t_s, trace.command_v, style, label=lab)
    axes[0].plot(rows['tuned'][2].t_s, rows['tuned'][2].setpoint_m * 1e3, 'k-', lw=0.8,
                 label='setpoint')
    axes[0].set_ylabel('position [mm]')
    axes[1].set_ylabel('valve command [V]')
    axes[1].set_xlabel('time [s]')
    axes[0].legend(fontsize=8)
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / 'step_response.png', dpi=110)
    report = [
        '# pneu-servo demo', '',
        f'{args.step} m step from mid-stroke on the simulated axis (nominal Table 1 plant), '
        'over ROS in lockstep (plant_sim + controller processes), scored from the recorded '
        'bags; "core" is the same controller on the core loop without ROS.', '',
        f'Tuned offline by the CA in {tune_wall:.1f} s (population 20, {args.iterations} '
        f'iterations): kp = {tuned.kp:.4g} 1/m, kd = {tuned.kd:.4g} s/m, ka = {tuned.ka:.4g} '
        f'V, k_pf = {tuned.k_pf:.4g} V/N. Convergence: `tune/convergence.png`.', '',
        '| metric | default (ROS) | default (core) | tuned (ROS) | tuned (core) |',
        '|---|---|---|---|---|', *lines, '',
        f'Lockstep speed: {speed[0]:.1f}x and {speed[1]:.1f}x real time (paced at 1.5x so that '
        'the recorder keeps up).', '',
        '![step response](step_response.png)', '',
        'Bags: `default_bag/`, `tuned_bag/` (score them with `score_bag`).']
    (out / 'report.md').write_text('\n'.join(report) + '\n')
    (out / 'step_metrics.json').write_text(json.dumps(
        {lab: {'ros': rows[lab][0].to_dict(), 'core': rows[lab][1].to_dict(),
               'lockstep_speedup': rows[lab][4]} for lab in rows}, indent=2))
    print(f'[demo] report: {out / "report.md"}')
    if not args.no_evaluate:
        from ca_tuner.cli import evaluate

        print('[demo] 4/4 evaluation report (evaluate'
              f"{'' if args.full_evaluate else ' --quick'}) ...", flush=True)
        code = evaluate.main(['--out', str(out / 'evaluation'), '--no-progress']
                             + ([] if args.full_evaluate else ['--quick']))
        if code != 0:
            print(f'[demo] error: evaluate exited {code}')
            return 1
        print(f'[demo] evaluation: {out / "evaluation" / "report.md"}')
    print(f'[demo] output folder: {out}  ({time.monotonic() - demo_start:.0f} s)')
    if not args.full_evaluate:
        print('[demo] the full evaluation (the paper-sized budgets, about 21 minutes on 2 cores): '
              'make evaluate  (or: evaluate --out out/evaluation)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
