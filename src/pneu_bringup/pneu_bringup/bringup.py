"""``sim_axis``: bring up plant_sim + controller without ``launch``.

The same two nodes as ``launch/sim_axis.launch.py``, for machines where ``ros2 launch`` is
missing (ROS 2 from PyPI wheels: doc/ros.md, section 'What is missing and how the project copes').

* Default: two supervised processes. The installed executables are found through the ament
  index (where ``ros2 run`` finds them), started in their own process groups, Ctrl-C / SIGTERM
  is forwarded to them, and if one of them dies the others are stopped and ``sim_axis`` exits
  non-zero saying which one died.
* ``--composed``: both nodes in this one process on one executor (manual composition, as ROS 2's
  ``composition`` demo does). They still talk over their ROS topics, but the middleware delivers
  within the process, which cuts the per-message cost several times: use it for fast lockstep
  tuning and for low-latency real time.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pneu_util.early import has_handlers


def executable(package: str, name: str) -> str:
    """Installed path of ``package``'s executable ``name`` (``lib/<package>/<name>``)."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(package)) / 'lib' / package / name
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{str(path)!r} is not an executable of {package!r}')
    return str(path)


def node_commands(namespace: str = '', clock_mode: str = 'realtime',
                  params_file: str | None = None, plant_args: Sequence[str] = (),
                  controller_args: Sequence[str] = (), with_controller: bool = True,
                  composed: bool = False) -> list[tuple[str, list[str]]]:
    """The command lines of the nodes: ``[(label, argv), ...]``.

    In lockstep under a namespace, ``/clock`` is remapped to ``<namespace>/clock`` for both
    nodes, so several simulated axes (each its own clock) can share one ROS graph.
    """
    if composed:
        argv = [executable('pneu_bringup', 'sim_axis'), '--composed',
                '--clock-mode', clock_mode]
        if namespace:
            argv += ['--namespace', namespace]
        if params_file:
            argv += ['--params-file', params_file]
        argv += [f'--plant-arg={a}' for a in plant_args]
        argv += [f'--controller-arg={a}' for a in controller_args]
        return [('sim_axis', argv)]
    ns = _ns_args(namespace, clock_mode)
    plant = [executable('pneu_plant_sim', 'plant_sim'), '--ros-args', *ns,
             '-p', f'clock_mode:={clock_mode}', *plant_args]
    cmds = [('plant_sim', plant)]
    if with_controller:
        ctrl = [executable('it2flc_controller', 'controller'), '--ros-args', *ns,
                '-p', f"use_sim_time:={'true' if clock_mode == 'lockstep' else 'false'}"]
        if params_file:
            ctrl += ['--params-file', params_file]
        cmds.append(('controller', ctrl + list(controller_args)))
    return cmds


def _ns_args(namespace: str, clock_mode: str) -> list[str]:
    """ROS arguments placing a node in ``namespace`` (with its own /clock in lockstep)."""
    ns = ['-r', f'__ns:={namespace}'] if namespace else []
    if namespace and clock_mode == 'lockstep':
        ns += ['-r', f"/clock:={namespace.rstrip('/')}/clock"]
    return ns


def run_composed(namespace: str, clock_mode: str, params_file: str | None,
                 plant_args: Sequence[str], controller_args: Sequence[str],
                 with_controller: bool, duration_s: float) -> int:
    """Run plant_sim and controller in this process on one executor; the exit code (0 on
    Ctrl-C/SIGTERM or after ``duration_s`` [s], 2 on a bad parameter)."""
    from it2flc_controller.errors import FuzzyError
    from it2flc_controller.node import ControllerNode
    from pneu_plant_sim.errors import PlantError
    from pneu_plant_sim.node import PlantSimNode
    from pneu_util.lifecycle import run_nodes

    ns = _ns_args(namespace, clock_mode)

    def make_nodes() -> list[Any]:
        nodes: list[Any] = [PlantSimNode(cli_args=['--ros-args', *ns, '-p',
                                                   f'clock_mode:={clock_mode}', *plant_args])]
        if with_controller:
            ctrl = ['--ros-args', *ns, '-p',
                    f"use_sim_time:={'true' if clock_mode == 'lockstep' else 'false'}"]
            if params_file:
                ctrl += ['--params-file', params_file]
            nodes.append(ControllerNode(cli_args=[*ctrl, *controller_args]))
        return nodes

    start = time.monotonic()
    return run_nodes('sim_axis', make_nodes, (PlantError, FuzzyError),
                     until=lambda: bool(duration_s) and time.monotonic() - start >= duration_s)


def die_with_parent() -> None:
    """In a child process: get SIGTERM when the parent dies (Linux ``PR_SET_PDEATHSIG``), so
    that a supervisor that is killed leaves no node running behind it."""
    import ctypes

    pr_set_pdeathsig = 1
    ctypes.CDLL('libc.so.6', use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)


#: how long [s] the supervisor waits for a child to install its signal handlers before it
#: signals it anyway (Supervisor.stop)
READY_WAIT_S = 3.0


class Supervisor:
    """Start processes, forward signals, stop all when one dies."""

    def __init__(self, commands: list[tuple[str, list[str]]], log_dir: Path | None = None
                 ) -> None:
        self.commands = commands
        self.log_dir = log_dir
        self.procs: list[tuple[str, subprocess.Popen[bytes]]] = []

    def start(self) -> None:
        """Start every command, each in its own session (logs to ``log_dir`` if given)."""
        for label, argv in self.commands:
            out = None
            if self.log_dir is not None:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                out = open(self.log_dir / f'{label}.log', 'wb')  # noqa: SIM115
            self.procs.append((label, subprocess.Popen(
                argv, stdout=out, stderr=subprocess.STDOUT if out else None,
                start_new_session=True, preexec_fn=die_with_parent)))

    def dead(self) -> list[tuple[str, int]]:
        """``(label, exit code)`` of the processes that have ended."""
        return [(label, p.returncode) for label, p in self.procs if p.poll() is not None]

    def stop(self, timeout: float = 5.0) -> list[tuple[str, int]]:
        """SIGINT every process group, SIGKILL what is left after ``timeout`` [s]; returns
        ``[(label, exit code), ...]``.

        A child still in its first instants (the interpreter and the console-script wrapper,
        before :mod:`pneu_util.early` has its handlers) would turn a SIGINT into a traceback;
        it is given up to ``READY_WAIT_S`` to install them before it is signalled.
        """
        deadline = time.monotonic() + READY_WAIT_S
        for _, p in self.procs:
            while (p.poll() is None and not has_handlers(p.pid)
                   and time.monotonic() < deadline):
                time.sleep(0.005)
        for _, p in self.procs:
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + timeout
        for _, p in self.procs:
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.wait()
        return [(label, p.returncode) for label, p in self.procs]

    def __enter__(self) -> Supervisor:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sim_axis``."""
    ap = argparse.ArgumentParser(prog='sim_axis', description=__doc__.splitlines()[0])
    ap.add_argument('--namespace', default='', help='axis namespace, e.g. /axis1')
    ap.add_argument('--clock-mode', choices=('realtime', 'lockstep'), default='realtime')
    ap.add_argument('--params-file', help='controller parameter YAML (e.g. from tune_offline)')
    ap.add_argument('--no-controller', action='store_true',
                    help='only the plant (e.g. to test another controller)')
    ap.add_argument('--duration', type=float, default=0.0,
                    help='stop after this many seconds (0: until Ctrl-C)')
    ap.add_argument('--plant-arg', action='append', default=[],
                    help='extra plant_sim ROS argument, e.g. -p initial_position:=0.05')
    ap.add_argument('--controller-arg', action='append', default=[],
                    help='extra controller ROS argument, e.g. -p kp:=6.0')
    ap.add_argument('--composed', action='store_true',
                    help='both nodes in this process on one executor (faster)')
    args = ap.parse_args(argv)
    plant_args = [a for x in args.plant_arg for a in x.split(maxsplit=1)]
    controller_args = [a for x in args.controller_arg for a in x.split(maxsplit=1)]
    if args.composed:
        try:
            return run_composed(args.namespace, args.clock_mode, args.params_file, plant_args,
                                controller_args, not args.no_controller, args.duration)
        except Exception as err:  # noqa: BLE001 - a clear line instead of a traceback
            print(f'sim_axis: error: {err}', file=sys.stderr)
            return 2
    try:
        cmds = node_commands(args.namespace, args.clock_mode, args.params_file, plant_args,
                             controller_args, not args.no_controller)
    except Exception as err:  # noqa: BLE001 - a clear line instead of a traceback
        print(f'sim_axis: error: {err}', file=sys.stderr)
        return 2
    from pneu_util.early import take_pending

    stop = {'now': take_pending() is not None}  # a Ctrl-C during start-up counts

    def on_signal(signum: int, frame: object) -> None:
        stop['now'] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    sup = Supervisor(cmds)
    sup.start()
    start = time.monotonic()
    code = 0
    try:
        while not stop['now']:
            dead = sup.dead()
            if dead:
                label, rc = dead[0]
                print(f'sim_axis: error: {label} exited with code {rc}: stopping the others',
                      file=sys.stderr)
                code = 1
                break
            if args.duration and time.monotonic() - start >= args.duration:
                break
            time.sleep(0.05)
    finally:
        codes = sup.stop()
    if code == 0:
        failed = [(label, rc) for label, rc in codes if rc != 0]
        for label, rc in failed:
            print(f'sim_axis: error: {label} ended with exit code {rc} when stopped',
                  file=sys.stderr)
        code = 1 if failed else 0
    return code


if __name__ == '__main__':
    sys.exit(main())
