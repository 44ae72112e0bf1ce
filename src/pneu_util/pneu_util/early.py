"""Signal handling from a program's first line, before its heavy imports.

A console script imports its node module before ``main`` runs, and that import (numpy, numba,
rclpy, the message types) takes a second or more. A Ctrl-C in that window would raise
:class:`KeyboardInterrupt` inside some import and print a traceback. The console entry points of
the suite therefore go through :func:`run_main`: it installs its own handlers for SIGINT and
SIGTERM, then imports the program. A signal during the import ends the process at once, from
the handler, with exit code 0 (nothing had started: no context, no node); one that arrives
after the import but before the program installs :class:`pneu_util.lifecycle.ShutdownSignals`
is handed over to them (:func:`take_pending`), so the program stops at its first check.

When the program's ``main`` returns, :func:`run_main` ends the process itself (:func:`exit_now`):
the exit functions registered with :mod:`atexit` run and the standard streams are flushed, then
:func:`os._exit`. By then the nodes are destroyed and the ROS context is shut down; what is left
is the interpreter's own teardown of numpy, numba and scipy, which took 0.4-1.4 s on a loaded
2-core machine (measured: ``main`` returned 12-48 ms after SIGINT, the process was gone
0.36-1.4 s after it, and 0.03-0.12 s after it with this exit). ``ros2 launch`` and ``sim_axis``
wait for that time; a Ctrl-C should not.

This module imports only the standard library, and so does the package ``__init__``.
"""

from __future__ import annotations

import atexit
import importlib
import os
import signal
import sys
import threading
from pathlib import Path
from types import FrameType
from typing import NoReturn

__all__ = ['exit_later', 'exit_now', 'has_handlers', 'install', 'run_main', 'take_pending']

SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: time [s] :func:`exit_now` gives the :mod:`atexit` functions before it ends the process anyway
EXIT_FUNCS_BOUND_S = 2.0
_pending: int | None = None


_importing: str | None = None  # the program module while run_main imports it


def _record(signum: int, frame: FrameType | None) -> None:
    global _pending
    if _importing is not None:  # nothing has started yet: end now, without waiting for
        # the rest of the imports (they took over 10 s on a heavily loaded machine)
        _say_stopped(signum)
        os._exit(0)
    if _pending is not None:  # a second signal: the user insists
        raise SystemExit(128 + signum)
    _pending = signum


def _say_stopped(signum: int) -> None:
    try:
        sys.stderr.write(f'{sys.argv[0]}: stopped by signal {signum} during start-up\n')
        sys.stderr.flush()
    except (OSError, ValueError):
        pass


def install() -> None:
    """Install the recording handlers for SIGINT and SIGTERM."""
    for sig in SIGNALS:
        signal.signal(sig, _record)


def has_handlers(pid: int) -> bool:
    """True once process ``pid`` catches SIGTERM (its ``SigCgt`` mask in ``/proc``): Python
    alone does not, so a pneu-servo program has then installed its handlers (:func:`install`).
    True as well where ``/proc`` cannot tell (nothing to wait for)."""
    try:
        status = Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return True
    for line in status.splitlines():
        if line.startswith('SigCgt:'):
            return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    return True


def take_pending() -> int | None:
    """The signal recorded since :func:`install` (None if none), and forget it."""
    global _pending
    signum, _pending = _pending, None
    return signum


def exit_now(code: int) -> NoReturn:
    """End the process with ``code``: :mod:`atexit` functions (at most
    :data:`EXIT_FUNCS_BOUND_S`), streams flushed, ``os._exit``.

    Only for a program that has finished (its ROS context shut down): threads still running
    are not waited for.
    """
    run_exitfuncs = getattr(atexit, '_run_exitfuncs', None)  # CPython; elsewhere a plain exit
    if run_exitfuncs is None:
        sys.exit(code)
    # the exit functions (numba's, llvmlite's) get EXIT_FUNCS_BOUND_S, as the ROS teardown
    # before them (pneu_util.lifecycle.TeardownGuard): then the process ends regardless
    exit_later(EXIT_FUNCS_BOUND_S, code)
    run_exitfuncs()
    _flush_and_exit(code)


def exit_later(delay_s: float, code: int, line: str | None = None) -> threading.Timer:
    """Start a daemon timer that, ``delay_s`` [s] from now, writes ``line`` (if given) on
    stderr, flushes the standard streams and ends the process with ``code`` (:func:`os._exit`:
    nothing else is waited for); ``cancel()`` the returned timer to call it off."""
    timer = threading.Timer(delay_s, _flush_and_exit, args=(code, line))
    timer.daemon = True
    timer.start()
    return timer


def _flush_and_exit(code: int, line: str | None = None) -> NoReturn:
    try:
        if line is not None:
            sys.stderr.write(line + '\n')
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
    except (OSError, ValueError):  # closed or a broken pipe: nothing more to say
        pass
    os._exit(code)


def run_main(module: str, function: str = 'main') -> NoReturn:
    """Import ``module`` with the recording handlers in force, run ``function()`` and end the
    process with its exit code (:func:`exit_now`).

    A signal during the import ends the process at once with exit code 0 (``function``
    never runs, nothing had started); one after it is recorded for the program. An
    exception out of ``function`` (``SystemExit`` of argparse included) propagates as usual.
    """
    global _importing
    install()
    _importing = module
    try:
        target = getattr(importlib.import_module(module), function)
    finally:
        _importing = None
    if _pending is not None:
        _say_stopped(_pending)
        exit_now(0)
    code = target()
    exit_now(int(code) if code is not None else 0)
