"""Fixtures of the system tests: an isolated ROS graph and supervised node processes.

Every test session takes a ROS domain of its own (an exclusive lock file per ``ROS_DOMAIN_ID``
under the temp directory) and localhost-only discovery, so that test runs on one machine can go
in parallel and never see each other's nodes. Processes started through :func:`spawn` run in
their own process group and are stopped (SIGINT, then SIGKILL) even when the test fails.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ros_harness import isolated_domain  # noqa: E402


@pytest.fixture
def cpu_load() -> Iterator[int]:
    """Saturate every core (one busy-loop process per core) while the test runs."""
    from ros_harness import busy_loops

    n = os.cpu_count() or 2
    with busy_loops(n):
        yield n


@pytest.fixture(scope='session', autouse=True)
def ros_domain() -> Iterator[int]:
    """Reserve a ROS domain for this test session and export it to every child process."""
    with isolated_domain() as domain:
        yield domain


@pytest.fixture
def spawn(tmp_path: Path) -> Iterator[object]:
    """Start installed executables as supervised processes; stop them all at teardown."""
    from ros_harness import ProcessGroup

    group = ProcessGroup(log_dir=tmp_path)
    try:
        yield group
    finally:
        group.stop_all()


@pytest.fixture
def probe() -> Iterator[object]:
    """An rclpy node in this process (background spinning) on the test's domain."""
    from ros_harness import GraphProbe

    p = GraphProbe()
    try:
        yield p
    finally:
        p.close()
