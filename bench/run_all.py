"""``make bench``: every benchmark of the suite, one after the other, each printing its table.

Each benchmark measures its baseline in the same run and prints the ratio. Options are passed
on: ``make bench ARGS=--quick`` shortens the ROS real-time runs to 10 s, runs the episodes
and warm-start benchmarks on 3 seeds instead of 10, the distributed benchmark on small
problems and the online episodes benchmark on 1 seed with a budget of 60 episodes (about 1 h
without ``--quick``: 3 seeds, budget 300).
"""

from __future__ import annotations

import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHES = ['bench_plant.py', 'bench_controller.py', 'bench_tuning.py', 'bench_episodes.py',
           'bench_warm_start.py', 'bench_moves.py', 'bench_distributed.py',
           'bench_ros.py', 'bench_soak.py', 'bench_episodes_online.py']


def main() -> int:
    quick = '--quick' in sys.argv[1:]
    print(f'# pneu-servo benchmarks, {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}, '
          f'{platform.machine()}, {platform.processor() or "cpu"}, '
          f'python {platform.python_version()}')
    failed = []
    for name in BENCHES:
        path = HERE / name
        if not path.exists():
            print(f'\n## {name}: missing')
            failed.append(name)
            continue
        print(f'\n## {name}', flush=True)
        args = [sys.executable, str(path)] + (['--quick'] if quick and name in (
            'bench_ros.py', 'bench_tuning.py', 'bench_episodes.py', 'bench_warm_start.py',
            'bench_moves.py', 'bench_distributed.py', 'bench_soak.py',
            'bench_episodes_online.py') else [])
        if subprocess.call(args) != 0:
            failed.append(name)
    if failed:
        print(f'\nfailed: {failed}')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
