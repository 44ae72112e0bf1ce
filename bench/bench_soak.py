"""Soak: 1 kHz real time for 10 minutes, sim + controller + recorder.

What it checks is described in doc/ros.md, section 'Real time and lockstep'.

* the axis: ``sim_axis --composed --clock-mode realtime`` (plant_sim + controller in one
  process), which logs the command latency at the plant (arrival minus the stamp of the state
  it answers) and the ticks not answered before the next tick, once per report period;
* the recorder: an ``EpisodeRunner`` process recording state, valve_command, setpoint and
  controller_state to an mcap bag for the whole run (a 0.05 m step after 0.1 s, then holding);
* this script samples the resident memory (VmRSS) of both processes every 5 s.

At the end it prints the latency per period (is p99 stable from the first to the last?), the
RSS at the start and the end of each process, and the bag's state count against the states the
plant published in the same span (from the states' ``sequence`` numbers).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))

from ros_harness import executable, isolated_domain  # noqa: E402


def rss_kib(pid: int) -> int:
    """Resident set size of a process [KiB] (0 once it has gone)."""
    try:
        text = Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return 0
    m = re.search(r'VmRSS:\s+(\d+) kB', text)
    return int(m.group(1)) if m else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--minutes', type=float, default=10.0)
    ap.add_argument('--quick', action='store_true', help='1 minute, 10 s report periods')
    args = ap.parse_args()
    minutes = 1.0 if args.quick else args.minutes
    period = 10.0 if args.quick else 60.0
    duration = minutes * 60.0
    from ca_tuner.bags.io import read_messages

    with isolated_domain(), tempfile.TemporaryDirectory() as tmp:
        tmpdir = Path(tmp)
        axis_log = open(tmpdir / 'axis.log', 'w')  # noqa: SIM115
        axis = subprocess.Popen(
            [str(executable('pneu_bringup', 'sim_axis')), '--composed', '--clock-mode',
             'realtime', f'--plant-arg=-p latency_report_period_s:={period}'],
            stdout=axis_log, stderr=subprocess.STDOUT, start_new_session=True)
        rec = subprocess.Popen(
            [sys.executable, str(ROOT / 'test' / 'record_episode.py'), str(tmpdir / 'soak'),
             str(duration), '--realtime'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, start_new_session=True)
        assert rec.stdout is not None
        line = rec.stdout.readline().strip()
        if line != 'recording':
            print(f'recorder did not start: {line!r}')
            axis.terminate()
            return 1
        samples: list[tuple[float, int, int]] = []
        t0 = time.monotonic()
        while rec.poll() is None:
            samples.append((time.monotonic() - t0, rss_kib(axis.pid), rss_kib(rec.pid)))
            time.sleep(5.0)
            if time.monotonic() - t0 > duration + 120:
                rec.kill()
        rec_out = rec.stdout.read()
        axis.send_signal(2)
        axis.wait(10)
        axis_log.close()
        log = (tmpdir / 'axis.log').read_text()
        bag = read_messages(tmpdir / 'soak')
    reports = re.findall(r'latency over ([\d.]+) s: (\d+) commands, p50 ([\d.na]+) ms, p99 '
                         r'([\d.na]+) ms, max ([\d.na]+) ms; (\d+) ticks, (\d+) not answered',
                         log)
    print(f'soak: {minutes:g} min at 1 kHz real time, sim + controller composed, recorder in '
          f'its own process ({rec_out.strip().splitlines()[-1] if rec_out.strip() else "?"})')
    print(f'{"period":>8} {"commands":>9} {"ticks":>7} {"unanswered":>11} {"p50 ms":>8} '
          f'{"p99 ms":>8} {"max ms":>8}')
    for i, (_span, n, p50, p99, mx, ticks, late) in enumerate(reports):
        print(f'{i + 1:>8} {n:>9} {ticks:>7} {late:>11} {float(p50):>8.3f} {float(p99):>8.3f} '
              f'{float(mx):>8.3f}')
    if reports:
        ticks = sum(int(r[5]) for r in reports)
        late = sum(int(r[6]) for r in reports)
        p99 = [float(r[3]) for r in reports]
        print(f'unanswered ticks: {late} of {ticks} ({100 * late / max(ticks, 1):.3f} %); '
              f'p99 first/last period: {p99[0]:.3f} / {p99[-1]:.3f} ms '
              f'(ratio {p99[-1] / p99[0]:.2f})')
    steady = [s for s in samples if s[0] >= 30.0] or samples
    for name, col in (('sim_axis (plant + controller)', 1), ('recorder', 2)):
        first, last = steady[0][col], steady[-1][col]
        growth = 100.0 * (last - first) / first if first else float('nan')
        print(f'RSS {name}: {first / 1024:.1f} MiB at {steady[0][0]:.0f} s -> {last / 1024:.1f} '
              f'MiB at {steady[-1][0]:.0f} s ({growth:+.1f} %)')
    states = bag.topics['state']
    seqs = [m.sequence for _, m in states]
    published = seqs[-1] - seqs[0] + 1 if seqs else 0
    print(f'bag: {len(states)} states recorded, {published} published in the same span '
          f'(sequence {seqs[0] if seqs else "-"}..{seqs[-1] if seqs else "-"}): '
          f'{published - len(states)} lost; commands {len(bag.topics["valve_command"])}, '
          f'controller_state {len(bag.topics["controller_state"])}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
