"""pneu_bringup.bringup: the command lines of sim_axis and the supervision of its children."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

from pneu_bringup import bringup


def test_node_commands_default_is_plant_and_controller() -> None:
    """Supervised mode starts the installed plant_sim and controller, real time, no namespace."""
    cmds = bringup.node_commands()
    assert [label for label, _ in cmds] == ['plant_sim', 'controller']
    plant, ctrl = (argv for _, argv in cmds)
    assert plant[0].endswith('/lib/pneu_plant_sim/plant_sim')
    assert ctrl[0].endswith('/lib/it2flc_controller/controller')
    assert plant[1:] == ['--ros-args', '-p', 'clock_mode:=realtime']
    assert ctrl[1:] == ['--ros-args', '-p', 'use_sim_time:=false']


def test_node_commands_lockstep_namespace_remaps_clock() -> None:
    """Under a namespace in lockstep both nodes use ``<namespace>/clock`` and sim time."""
    cmds = bringup.node_commands('/axis1', 'lockstep', 'gains.yaml', ['-p', 'x:=1'])
    plant, ctrl = (argv for _, argv in cmds)
    ns = ['-r', '__ns:=/axis1', '-r', '/clock:=/axis1/clock']
    assert plant[1:] == ['--ros-args', *ns, '-p', 'clock_mode:=lockstep', '-p', 'x:=1']
    assert ctrl[1:] == ['--ros-args', *ns, '-p', 'use_sim_time:=true',
                        '--params-file', 'gains.yaml']


def test_node_commands_without_controller() -> None:
    """``--no-controller`` leaves only the plant."""
    assert [label for label, _ in bringup.node_commands(with_controller=False)] == ['plant_sim']


def test_node_commands_composed_is_one_sim_axis_process() -> None:
    """Composed mode is one ``sim_axis --composed`` of this package, arguments passed on."""
    cmds = bringup.node_commands('/a', 'lockstep', None, ['-p', 'x:=1'], ['-p', 'kp:=6.0'],
                                 composed=True)
    assert len(cmds) == 1
    label, argv = cmds[0]
    assert label == 'sim_axis'
    assert argv[0].endswith('/lib/pneu_bringup/sim_axis')
    assert argv[1:] == ['--composed', '--clock-mode', 'lockstep', '--namespace', '/a',
                        '--plant-arg=-p', '--plant-arg=x:=1', '--controller-arg=-p',
                        '--controller-arg=kp:=6.0']


def test_executable_unknown_name_raises() -> None:
    """A name that is not installed in the package is an error naming the path."""
    with pytest.raises(FileNotFoundError, match=r"lib/pneu_bringup/no_such_exe'.*pneu_bringup"):
        bringup.executable('pneu_bringup', 'no_such_exe')


def test_supervisor_stops_children_with_sigint(tmp_path: Path) -> None:
    """stop() sends SIGINT to each child's group and reports the exit codes by label."""
    code = ('import signal, sys, time\n'
            'signal.signal(signal.SIGINT, lambda *a: sys.exit(0))\n'
            'print("up", flush=True)\n'
            'time.sleep(30)\n')
    sup = bringup.Supervisor([('a', [sys.executable, '-c', code]),
                              ('b', [sys.executable, '-c', 'import sys; sys.exit(3)'])],
                             log_dir=tmp_path)
    with sup:
        for _ in range(200):
            if (tmp_path / 'a.log').read_text() == 'up\n' and sup.dead():
                break
            time.sleep(0.05)
        assert sup.dead() == [('b', 3)]
    assert dict(sup.stop()) == {'a': 0, 'b': 3}


def test_main_bad_option_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    """An unknown clock mode is refused by the argument parser with exit code 2."""
    with pytest.raises(SystemExit) as exc:
        bringup.main(['--clock-mode', 'fast'])
    assert exc.value.code == 2
    assert 'sim_axis: error:' in capsys.readouterr().err
