"""Helpers for tests that bring up nodes: domain isolation and process supervision."""

from __future__ import annotations

import contextlib
import fcntl
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from ament_index_python.packages import get_package_prefix

from pneu_bringup.bringup import die_with_parent


@contextlib.contextmanager
def isolated_domain(first: int = 11, last: int = 100) -> Iterator[int]:
    """Hold an exclusive ``ROS_DOMAIN_ID`` and localhost-only discovery while inside."""
    lock_dir = Path(tempfile.gettempdir()) / 'pneu-ros-domains'
    lock_dir.mkdir(exist_ok=True)
    for domain in range(first, last + 1):
        handle = open(lock_dir / f'{domain}.lock', 'w')  # noqa: SIM115 - held while inside
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        saved = {k: os.environ.get(k) for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                 'ROS_LOCALHOST_ONLY')}
        os.environ['ROS_DOMAIN_ID'] = str(domain)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ.pop('ROS_LOCALHOST_ONLY', None)
        try:
            yield domain
        finally:
            for key, value in saved.items():
                if value is None:
                    os.environ.pop(key, None)
                else:
                    os.environ[key] = value
            handle.close()
        return
    raise RuntimeError(f'no free ROS domain in {first}..{last} (lock files in {lock_dir})')


@contextlib.contextmanager
def busy_loops(n: int) -> Iterator[list[subprocess.Popen[bytes]]]:
    """Run ``n`` busy-loop processes (a loaded machine) while inside; each dies with us."""
    procs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                              preexec_fn=die_with_parent) for _ in range(max(0, n))]
    try:
        yield procs
    finally:
        for proc in procs:
            proc.kill()
        for proc in procs:
            proc.wait()


def executable(package: str, name: str) -> Path:
    """Path of an installed executable, where ``ros2 run package name`` finds it."""
    path = Path(get_package_prefix(package)) / 'lib' / package / name
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path} is not an executable of package {package!r}')
    return path


class ProcessGroup:
    """Processes started for one test; each in its own session, all stopped at the end."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = Path(log_dir)
        self.procs: list[tuple[str, subprocess.Popen[bytes]]] = []

    def start(self, package: str, name: str, args: Sequence[str] = (),
              env: dict[str, str] | None = None, label: str | None = None
              ) -> subprocess.Popen[bytes]:
        """Start ``package``'s executable ``name`` with ``args``; output goes to a log file."""
        label = label or f'{name}-{len(self.procs)}'
        log = open(self.log_dir / f'{label}.log', 'wb')  # noqa: SIM115 - closed with process
        proc = subprocess.Popen(
            [str(executable(package, name)), *args], stdout=log, stderr=subprocess.STDOUT,
            env={**os.environ, **(env or {})}, start_new_session=True,
            preexec_fn=die_with_parent)
        self.procs.append((label, proc))
        return proc

    def log(self, label: str) -> str:
        """Everything a process printed so far."""
        return (self.log_dir / f'{label}.log').read_text(errors='replace')

    def stop(self, proc: subprocess.Popen[bytes], timeout: float = 5.0) -> int:
        """SIGINT the process group, wait, then SIGKILL; returns the exit code."""
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        return proc.returncode

    def stop_all(self) -> None:
        """Stop every process of this group (also the ones that already exited)."""
        for _, proc in reversed(self.procs):
            self.stop(proc)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and any(p.poll() is None for _, p in self.procs):
            time.sleep(0.05)


class GraphProbe:
    """An in-process rclpy node spinning in a background thread, for tests to poke a graph.

    ``probe.node`` is the rclpy node; create publishers/subscriptions on it, then use
    :meth:`wait_until` to block on a condition. Close with :meth:`close`.
    """

    def __init__(self, name: str = 'probe', namespace: str = '/') -> None:
        import threading

        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        if not rclpy.ok():
            rclpy.init()
        self.node = Node(name, namespace=namespace)
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self.node)
        self._run = True
        #: what spin_once raised, in order (the thread goes on spinning)
        self.spin_errors: list[str] = []

        def spin() -> None:
            while self._run and rclpy.ok():
                try:
                    self._executor.spin_once(timeout_sec=0.02)
                except Exception as err:  # noqa: BLE001 - keep spinning, but keep the reason
                    # an entity destroyed from the test's thread while the executor waits on
                    # it raises here; without the catch the thread ended and the probe
                    # silently received nothing more for the rest of the test
                    self.spin_errors.append(repr(err))

        self._thread = threading.Thread(target=spin, daemon=True)
        self._thread.start()

    def wait_until(self, predicate, timeout_s: float, what: str = 'condition') -> None:
        """Poll ``predicate()`` until true; AssertionError naming ``what`` on timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.01)
        errors = f' (probe spin errors: {self.spin_errors[-3:]})' if self.spin_errors else ''
        raise AssertionError(f'timed out after {timeout_s} s waiting for {what}{errors}')

    def call(self, client, request, timeout_s: float = 5.0):
        """Call a service and wait for the response."""
        assert client.wait_for_service(timeout_sec=timeout_s), f'{client.srv_name} not up'
        from pneu_util.resend import call_until_answered  # an answer can be lost: resend

        return call_until_answered(lambda: client.call_async(request), timeout_s,
                                   f'response of {client.srv_name}', resend_s=2.0)

    def close(self) -> None:
        import rclpy

        self._run = False
        self._thread.join(timeout=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown()


#: episodes tried until one is valid, as many as the tuner tries by default (1 + its
#: max_retries of 3): on a loaded machine the recorder can lose states or publish the step's
#: schedule late; such an episode is reported invalid and run again; a valid one must meet the
#: test's figures
EPISODE_ATTEMPTS = 4


def lockstep_step_episode(spawn: ProcessGroup, out: Path, step_m: float, hold_s: float,
                          run_s: float, controller_args: Sequence[str] = ()) -> Any:
    """plant_sim (lockstep, paced at 1.5x real time) and a controller (``controller_args``
    after ``--ros-args``), then a reset step episode (``EpisodeRunner.run_reset_step``: hold
    ``hold_s`` [s] at 0, step to ``step_m`` [m], ``run_s`` [s] more), run again while it is
    invalid, up to EPISODE_ATTEMPTS times; returns the last episode's result."""
    return lockstep_step_episodes(spawn, out, step_m, hold_s, run_s, 1, controller_args)[0]


def lockstep_step_episodes(spawn: ProcessGroup, out: Path, step_m: float, hold_s: float,
                           run_s: float, n: int, controller_args: Sequence[str] = (),
                           plant_args: Sequence[str] = ()) -> list[Any]:
    """As :func:`lockstep_step_episode`, ``n`` episodes one after the other on the same axis
    (plant_sim with ``plant_args`` too), each run again while it is invalid (up to
    EPISODE_ATTEMPTS times); returns each episode's last result, in order (bags
    ``out/ep{i}_bag{attempt}``)."""
    import rclpy

    from ca_tuner.ros.episode_node import EpisodeRunner

    spawn.start('pneu_plant_sim', 'plant_sim', ['--ros-args', '-p', 'clock_mode:=lockstep',
                                                '-p', 'lockstep_max_rtf:=1.5', *plant_args],
                label='plant')
    spawn.start('it2flc_controller', 'controller',
                ['--ros-args', '-p', 'use_sim_time:=true', *controller_args],
                label='controller')
    rclpy.init()
    runner = EpisodeRunner('', use_sim_time=True)
    results = []
    try:
        runner.wait_for_axis(30.0)
        for i in range(n):
            for attempt in range(EPISODE_ATTEMPTS):
                name = f'bag{attempt}' if n == 1 else f'ep{i}_bag{attempt}'
                res = runner.run_reset_step(0.0, step_m, hold_s, run_s, out / name)
                if res.valid:
                    break
            results.append(res)
    finally:
        runner.close()
        rclpy.try_shutdown()
    return results
