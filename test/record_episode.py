"""Helper process for the fault tests: record one long episode against a live axis.

Usage: python record_episode.py BAG DURATION_S [--realtime] — prints 'recording' once the bag
is open (``--realtime``: the axis runs on the wall clock, no /clock).
"""

import sys
from pathlib import Path

import rclpy

from ca_tuner.ros.episode_node import EpisodeRunner, step_profile


def main() -> int:
    bag, duration = Path(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    runner = EpisodeRunner('', use_sim_time='--realtime' not in sys.argv)
    runner.wait_for_axis(30.0)
    print('recording', flush=True)
    res = runner.run_episode(step_profile(0.0, 0.05, 0.1), duration, bag, step_size_m=0.05,
                             wall_timeout_s=600.0)
    print(res.message, flush=True)
    runner.close()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
