"""Options of the whole test session (unit tests under ``src/*/test`` and system tests in
``test/``): ``--cpu-load N`` runs N busy-loop processes beside every test, a busy machine
(``make test-stress`` uses one per core)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / 'test'))


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption('--cpu-load', type=int, default=0, metavar='N',
                     help='run N busy-loop processes beside the whole test session (a busy '
                          'machine: make test-stress uses one per core)')


@pytest.fixture(scope='session', autouse=True)
def session_cpu_load(request: pytest.FixtureRequest) -> Iterator[int]:
    """``--cpu-load N``: N busy loops for the whole session (0: none)."""
    from ros_harness import busy_loops

    n = int(request.config.getoption('--cpu-load'))
    with busy_loops(n):
        yield n
