"""Start-up, spinning and a clean shutdown for the pneu-servo executables (Ctrl-C, SIGTERM).

Why not rclpy's own signal handlers: they shut the ROS context down from inside the signal
handler, at once, while the main thread may be in the middle of a callback. That callback's next
``publish`` then raises ``RCLError: Failed to publish: publisher's context is invalid`` and the
process ends with a traceback and exit code 1 (what ``ros2 launch`` reports as "process has
died"). Here the order is fixed instead:

1. :func:`init` starts rclpy without its signal handlers and installs :class:`ShutdownSignals`.
2. The first SIGINT or SIGTERM only sets a flag. The spin loop (:func:`spin`) checks it between
   two ``spin_once`` calls, so the callback that is running finishes normally.
3. Each node's ``on_shutdown()`` (if it has one) leaves the axis safe: the plant closes its
   valve, the controller sends a last 0 V command and says why.
4. Only then are the nodes destroyed and the context shut down; the exit code is 0. This
   teardown only frees the middleware's resources (peers learn at once that the nodes left),
   and it is bounded (:class:`TeardownGuard`): should it hang, the process ends without the
   rest of it after :data:`TEARDOWN_BOUND_S`, with the exit code it would have had and a line
   that says so.

A second signal during the shutdown raises :class:`KeyboardInterrupt` (a stuck shutdown can
still be broken). Programs whose main thread blocks in plain Python (the tuner) use
``ShutdownSignals(interrupt=True)``: every signal raises :class:`KeyboardInterrupt` in the
main thread, which unwinds to the program's ``finally`` while the context is still valid.

:func:`quiet_after_shutdown` covers the remaining case, a node class used in someone else's
process whose context is shut down under it: a callback that fails because the context is gone
returns quietly instead of raising.
"""

from __future__ import annotations

import faulthandler
import functools
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterable, Sequence
from types import FrameType
from typing import Any, Protocol, TypeVar

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from . import early

__all__ = ['TEARDOWN_BOUND_S', 'ShutdownSignals', 'TeardownGuard', 'init', 'make_executor',
           'quiet_after_shutdown', 'run_nodes', 'say_goodbye', 'spin', 'teardown']

SIGNALS = (signal.SIGINT, signal.SIGTERM)
F = TypeVar('F', bound=Callable[..., Any])


class ShutdownSignals:
    """SIGINT/SIGTERM handlers that ask for a shutdown instead of tearing the context down.

    Parameters
    ----------
    interrupt : bool
        False (spinning programs): the first signal sets :attr:`requested`; a second one raises
        :class:`KeyboardInterrupt`. True (programs blocking in Python): every signal raises
        :class:`KeyboardInterrupt` in the main thread.
    """

    def __init__(self, *, interrupt: bool = False) -> None:
        self.interrupt = interrupt
        self._previous = {s: signal.signal(s, self._on_signal) for s in SIGNALS}
        # a signal recorded by pneu_util.early since the program started counts as received
        self.received: int | None = early.take_pending()

    @property
    def requested(self) -> bool:
        """True once SIGINT or SIGTERM arrived."""
        return self.received is not None

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        first = self.received is None
        self.received = signum
        if self.interrupt or not first:
            raise KeyboardInterrupt

    def restore(self) -> None:
        """Put the handlers back that were in force before."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def init(args: Sequence[str] | None = None, *, interrupt: bool = False) -> ShutdownSignals:
    """``rclpy.init`` without rclpy's signal handlers, and ours installed (see module doc)."""
    rclpy.init(args=list(args) if args is not None else None,
               signal_handler_options=SignalHandlerOptions.NO)
    return ShutdownSignals(interrupt=interrupt)


def make_executor() -> Executor:
    """The executor of the node programs.

    ``rclpy.experimental.EventsExecutor`` halves rclpy's per-message cost here;
    ``PNEU_EXECUTOR=single`` in the environment selects the standard SingleThreadedExecutor.
    """
    if os.environ.get('PNEU_EXECUTOR') == 'single':
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


def spin(executor: Executor, stop: ShutdownSignals,
         until: Callable[[], bool] | None = None, period_s: float = 0.1) -> None:
    """Spin ``executor`` until a shutdown is requested, the context ends or ``until()``.

    ``spin_once`` in a loop with a ``period_s`` [s] timeout, so that the stop flag is seen
    within that time (``spin()`` of the experimental executor was seen to hang on this build).
    """
    while rclpy.ok() and not stop.requested and not (until is not None and until()):
        executor.spin_once(timeout_sec=period_s)


#: longest time [s] the teardown after the nodes' ``on_shutdown()`` may take before
#: :class:`TeardownGuard` ends the process without the rest of it; below the 5 s a supervisor
#: (``sim_axis``, ``ros2 launch``'s ``sigterm_timeout``) waits before it escalates
TEARDOWN_BOUND_S = 2.0


class TeardownGuard:
    """Bound the middleware teardown that follows a clean stop (a context manager).

    Once the nodes have made the axis safe, what is left (shutting the executor down,
    destroying the nodes, shutting the context down) only frees resources, inside rclpy and the
    DDS implementation. A CI run once saw ``plant_sim`` print its shutdown line and then stay
    alive until its supervisor killed it 5 s later; where it waited was not captured. If the
    block has not ended after ``bound_s`` [s], a timer thread writes ``prog: ...`` on stderr and
    ends the process with ``code`` (:func:`os._exit`: nothing of the teardown is waited for).
    That thread needs the interpreter lock; should the teardown hold it while blocked, the
    fallback is :func:`faulthandler.dump_traceback_later` at ``2 bound_s``: every thread's
    Python stack on stderr, then exit code 1, so that such a hang is at least seen where it is.

    Parameters
    ----------
    prog : str
        Program name for the line on stderr.
    code : int
        Exit code if the teardown is cut short (the one the program would have returned).
    bound_s : float
        Time [s] the block may take.
    """

    def __init__(self, prog: str, code: int, bound_s: float = TEARDOWN_BOUND_S) -> None:
        self.prog, self.code, self.bound_s = prog, int(code), float(bound_s)
        self._timer: threading.Timer | None = None

    def __enter__(self) -> TeardownGuard:
        self._timer = early.exit_later(
            self.bound_s, self.code, f'{self.prog}: the ROS teardown did not end within '
            f'{self.bound_s} s after the nodes stopped; ending the process without it')
        faulthandler.dump_traceback_later(2.0 * self.bound_s, exit=True)
        return self

    def __exit__(self, *exc: object) -> None:
        faulthandler.cancel_dump_traceback_later()
        if self._timer is not None:
            self._timer.cancel()


def say_goodbye(nodes: Iterable[Node]) -> None:
    """Give each node its ``on_shutdown()`` (the axis safe: the plant closes its valve, the
    controller sends a last 0 V command); a failing one is reported, the others still run."""
    for node in nodes:
        hook = getattr(node, 'on_shutdown', None)
        if hook is not None and rclpy.ok():
            try:
                hook()
            except Exception as err:  # noqa: BLE001 - a failed goodbye must not hide the exit
                print(f'{node.get_name()}: on_shutdown failed: {err}', file=sys.stderr)


def teardown(nodes: Iterable[Node], executor: Executor | None = None) -> None:
    """Shut ``executor`` down, then destroy the nodes; the context stays up.

    The executor is shut down explicitly: left to the interpreter's exit, the experimental
    EventsExecutor was seen to keep the process alive for seconds after ``main`` returned.
    """
    if executor is not None:
        executor.shutdown(timeout_sec=1.0)
    for node in nodes:
        node.destroy_node()


def run_nodes(prog: str, make_nodes: Callable[[], list[Node]],
              errors: tuple[type[BaseException], ...] = (),
              args: Sequence[str] | None = None,
              until: Callable[[], bool] | None = None) -> int:
    """Run the nodes ``make_nodes()`` builds on one executor until Ctrl-C/SIGTERM.

    Returns the exit code: 0 after a signal (or ``until()``), 2 with a one-line
    ``prog: error: ...`` on stderr when building the nodes raises one of ``errors`` (a bad
    parameter, named in the message) or rclpy refuses a parameter given at start (a wrong type
    such as ``-p kp:=abc``, or a value outside its descriptor's range).
    """
    refused: tuple[type[BaseException], ...] = (
        InvalidParameterTypeException, InvalidParameterValueException, *errors)
    stop = init(args)
    nodes: list[Node] = []
    executor: Executor | None = None
    code = 0
    try:
        nodes = make_nodes()
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        spin(executor, stop, until)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except refused as err:
        print(f'{prog}: error: {err}', file=sys.stderr, flush=True)
        code = 2
    finally:
        say_goodbye(nodes)
        # cut short, the teardown ends the process with the code it would have had (1 while
        # an unexpected exception is on its way out)
        with TeardownGuard(prog, code if sys.exc_info()[0] is None else 1):
            try:
                teardown(nodes, executor)
            finally:
                rclpy.try_shutdown()
                stop.restore()
    return code


class _HasContext(Protocol):
    @property
    def context(self) -> Any: ...


def quiet_after_shutdown(method: F) -> F:
    """Decorate a node callback: if it fails because the node's context is gone (shut down
    under it by another party), return None quietly; any other failure propagates."""

    @functools.wraps(method)
    def wrapper(self: _HasContext, *args: Any, **kwargs: Any) -> Any:
        try:
            return method(self, *args, **kwargs)
        except Exception:
            if self.context.ok():
                raise
            return None

    return wrapper  # type: ignore[return-value]
