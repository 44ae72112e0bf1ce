"""What the ``plant_sim`` node says, free of ROS: its log lines and when to repeat them.

The node only hands these texts to its logger, so that the wording (which names the values a
user needs: the refused voltage, the timeout, the publishers) is tested without ROS. The one
rule here is :class:`ConflictReport`: while two commanders fight over the valve the error is
repeated once a second, and sooner while a new publisher's node is not known to the graph yet
(its name reads ``_NODE_NAME_UNKNOWN_``), so that the line names both commanders as soon as the
graph does.
"""

from __future__ import annotations

from collections.abc import Sequence

from .commanders import CommanderGuard
from .config import SimConfig
from .episodes import ResetDraw

__all__ = [
    'LOCKSTEP_CLOSED',
    'RESUMED',
    'ConflictReport',
    'conflict_line',
    'lockstep_open_line',
    'lockstep_timeout_line',
    'refused_line',
    'reset_message',
    'startup_line',
    'watchdog_line',
]

#: The first command that answers the current state in lockstep.
LOCKSTEP_CLOSED = ('lockstep: a command answered the current state: the loop is closed, each '
                   'step waits for its command')
#: One commander again after a conflict.
RESUMED = ('one commander again: commands taken; this state is flagged STATUS_RESET so that '
           'the controller restarts its filters')
#: Prefix of the name the graph gives a node it has not discovered yet.
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN'


def startup_line(cfg: SimConfig) -> str:
    """The node's first line: clock mode, rate [Hz], start position [m], watchdog [s], and
    the noisy-episode mode when it is on."""
    line = (f'plant_sim: {cfg.clock_mode} at {1 / cfg.dt_s:.0f} Hz, '
            f'x0 = {cfg.initial_position} m, watchdog {cfg.watchdog_s} s')
    ep = cfg.episodes
    if ep.active:
        line += (f'; noisy episodes: each reset draws a start within +-{ep.start_jitter_m} m '
                 f'and a load within +-{ep.load_force_n} N from [0, {ep.load_window_s}) s '
                 f'(noise_seed {cfg.noise_seed})')
    return line


def refused_line(voltage: float, u_max: float) -> str:
    """A command the watchdog refused (not finite, or ``|u| > u_max`` [V])."""
    return (f'refused valve command {voltage!r} V (|u| must be <= {u_max} V and finite): '
            'valve closed (0 V)')


def watchdog_line(watchdog_s: float) -> str:
    """The watchdog tripped after ``watchdog_s`` [s] without a valid command."""
    return f'no valid valve command for {watchdog_s} s: valve closed (0 V)'


def conflict_line(guard: CommanderGuard, topic: str, names: Sequence[str],
                  quiet_s: float) -> str:
    """More than one publisher on ``topic`` (the nodes ``names``): every command refused."""
    return (f'{guard.publishers} publishers on {topic} {sorted(names)}: every command refused, '
            f'valve closed (0 V) until at most one is left for {quiet_s} s '
            f'(conflict {guard.conflicts})')


def lockstep_timeout_line(t_ns: int, timeout_s: float, timeouts: int) -> str:
    """Lockstep advanced at sim time ``t_ns`` [ns] without the command it waited for."""
    return (f'lockstep: no command for the state at t = {t_ns * 1e-9:.6f} s within '
            f'lockstep_timeout_s = {timeout_s} s (timeout {timeouts}): advancing without it, '
            'states flagged STATUS_UNCOMMANDED')


def lockstep_open_line(reason: str) -> str:
    """Lockstep opened the loop (``reason``, from :class:`~.lockstep.Tick`)."""
    return (f'lockstep: {reason}: running at real-time pace (valve closed by the watchdog) '
            'until a command answers the current state')


def reset_message(cfg: SimConfig, first_ns: int, draw: ResetDraw | None = None) -> str:
    """The reset service's answer: the reset state, what the noisy-episode mode drew
    (``draw``, None: off) and the stamp [ns] of its first sample (always last)."""
    x = cfg.initial_position if draw is None else draw.start_m
    episode = '' if draw is None else f'; {draw.text(cfg.initial_position)}'
    return (f'reset to x = {x} m at rest, P1 = P2 = {cfg.params.P0:.0f} Pa, '
            f'valve closed{episode}; first state t_ns={first_ns}')


class ConflictReport:
    """When to (re)log a commander conflict; times are monotonic seconds.

    Examples
    --------
    >>> r = ConflictReport()
    >>> r.due(blocked=True, publishers=2, new_conflict=False, now_s=0.0)
    True
    >>> r.reported(['/a', '/b'], now_s=0.0)
    >>> r.due(blocked=True, publishers=2, new_conflict=False, now_s=0.5)
    False
    >>> r.due(blocked=True, publishers=2, new_conflict=False, now_s=1.0)
    True
    """

    #: repeat period [s] once every publisher's node is known, and while one is not
    PERIOD_S = 1.0
    PERIOD_UNKNOWN_S = 0.1

    def __init__(self) -> None:
        self._next_s = 0.0

    def due(self, *, blocked: bool, publishers: int, new_conflict: bool, now_s: float) -> bool:
        """Whether to log the conflict now (then look the names up and call :meth:`reported`)."""
        return blocked and publishers > 1 and (new_conflict or now_s >= self._next_s)

    def reported(self, names: Sequence[str], now_s: float) -> None:
        """The conflict was logged at ``now_s`` naming the nodes ``names``."""
        known = all(UNKNOWN_NODE not in n for n in names)
        self._next_s = now_s + (self.PERIOD_S if known else self.PERIOD_UNKNOWN_S)
