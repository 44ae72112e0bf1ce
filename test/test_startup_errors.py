"""A bad parameter given at start is one error line and exit code 2, for every node executable.

rclpy refuses a parameter override of the wrong type (``-p watchdog_s:=abc``) or outside its
descriptor's range before the node's own checks run; ``pneu_util.lifecycle.run_nodes`` turns
that refusal into ``<prog>: error: ...`` on stderr, like the project's own errors. (The
controller's cases, with its core's refusals, are in ``test_controller_node.py``.)
"""

from __future__ import annotations

import subprocess

import pytest
from ros_harness import executable  # test/ is on sys.path (conftest.py)


@pytest.mark.parametrize(('package', 'prog', 'arg', 'names'), [
    ('pneu_plant_sim', 'plant_sim', 'watchdog_s:=abc', ("'watchdog_s'", "'abc'")),
    ('pneu_plant_sim', 'plant_sim', 'watchdog_s:=99.0', ('watchdog_s', '99.0')),  # > 10 s
    ('pneu_plant_sim', 'plant_sim', 'clock_mode:=fast', ('clock_mode', "'fast'")),  # the core
    # the composed axis: both nodes in one process, the controller's parameter refused
    ('pneu_bringup', 'sim_axis', 'kp:=abc', ("'kp'", "'abc'")),
])
def test_bad_parameter_at_start_is_one_error_line_and_exit_2(
        package: str, prog: str, arg: str, names: tuple[str, ...]) -> None:
    argv = (['--composed', '--controller-arg=-p', f'--controller-arg={arg}']
            if prog == 'sim_axis' else ['--ros-args', '-p', arg])
    res = subprocess.run([str(executable(package, prog)), *argv],
                         capture_output=True, text=True, timeout=60)
    # the composed axis' plant may log its start before the controller is refused
    lines = [line for line in res.stderr.strip().splitlines() if not line.startswith('[INFO]')]
    assert res.returncode == 2, res.stderr
    assert len(lines) == 1 and lines[0].startswith(f'{prog}: error: '), res.stderr
    assert all(name in lines[0] for name in names), lines[0]
    assert 'Traceback' not in res.stderr + res.stdout
