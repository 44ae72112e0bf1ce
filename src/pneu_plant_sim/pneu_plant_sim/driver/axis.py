"""The simulated axis behind the ``plant_sim`` node (ROS-free).

A :class:`~pneu_plant_sim.integrate.PlantStepper` with the driver contract around it: the
command watchdog (:class:`~.watchdog.CommandWatchdog`), the disturbance step, the sensor model,
the command and measurement delays (:class:`~.delays.DelayLine`), the reset (with the draws of
the noisy-episode mode, :mod:`.episodes`) and the status of each published state
(:class:`Sample`). Sim time ``t_ns`` [ns] counts the periods since the
start (it keeps running forward over a reset).

One period: :meth:`SimAxis.step` decides the command (watchdog, one-commander rule), puts it
into the command delay line and holds the one that comes out over the period;
:meth:`SimAxis.sample` measures the new state (sensor model) and puts it into the measurement
delay line, and the one that comes out is published. The status flags are those of the
period itself, not delayed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..disturbance import Disturbance
from ..integrate import PlantStepper
from ..model import N_STATE, X, initial_state
from .commanders import CommanderGuard
from .config import SimConfig
from .delays import DelayLine
from .episodes import ResetDraw
from .watchdog import CommandWatchdog

__all__ = ['Sample', 'SimAxis']


@dataclass(frozen=True)
class Sample:
    """One state to publish: the measured state and its status flags."""

    #: measured state ``[x [m], v [m/s], P1 [Pa abs], P2 [Pa abs], xv [m]]``, measured
    #: ``measurement_delay_steps`` periods ago
    state: np.ndarray
    #: disturbance force in force [N]
    disturbance_force: float
    #: sequence number (1 for the first state)
    sequence: int
    watchdog: bool
    refused: bool
    end_stop: bool
    reset: bool
    uncommanded: bool
    #: more than one commander: every command refused, valve closed
    commanders: bool = False
    #: pressure at the valve's supply port, measured with ``state`` [Pa abs] (``Ps`` with the
    #: ideal supply; the supply reservoir's pressure with one)
    supply_pressure: float = float('nan')


class SimAxis:
    """The plant, its command rule and its bookkeeping, one control period per :meth:`step`.

    Parameters
    ----------
    config : SimConfig
        A validated configuration; the plant starts at ``initial_position`` at rest.
    """

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.stepper = PlantStepper(config.params, dt=config.dt_s)
        self.stepper.reset(initial_state(config.params, float(config.initial_position)))
        self.t_ns = 0
        self.watchdog = CommandWatchdog(round(config.watchdog_s * 1e9), config.params.u_max)
        self.commanders = CommanderGuard(round(config.commander_quiet_s * 1e9))
        self._rng = np.random.default_rng(int(config.noise_seed))
        self._commands: DelayLine[float] = DelayLine(config.command_delay_steps, fill=0.0)
        self._measured: DelayLine[tuple[np.ndarray, float]] = DelayLine(
            config.measurement_delay_steps)
        #: the voltage held over the last period [V] (after the command delay)
        self.applied = 0.0
        self._sequence = 0
        self._reset_pending = False
        self.uncommanded = False
        #: the last step took commands again after a conflict
        self.resumed = False
        #: resets since the start (the index of the next reset's episode draw)
        self.resets = 0
        #: what the last reset drew (None: no reset yet, or the noisy-episode mode off)
        self.episode: ResetDraw | None = None
        #: the episode load of the last reset on the sim clock (None: none)
        self._episode_load: Disturbance | None = None

    def reconfigure(self, config: SimConfig) -> None:
        """Apply a new configuration from the next step, keeping the state and the time (and
        the values in the delay lines; a changed delay: :meth:`.delays.DelayLine.resize`)."""
        state = self.stepper.state
        self.config = config
        self.stepper = PlantStepper(config.params, dt=config.dt_s)
        self.stepper.reset(state)
        self.watchdog.configure(round(config.watchdog_s * 1e9), config.params.u_max)
        self.commanders.configure(round(config.commander_quiet_s * 1e9))
        self._commands.resize(config.command_delay_steps)
        self._measured.resize(config.measurement_delay_steps)

    def step(self, now_ns: int, publishers: int | None = None) -> None:
        """Advance one period with the command in force at ``now_ns`` (the driver's clock);
        ``publishers`` matched on ``valve_command`` (None: not known, the guard keeps its
        state) decide whether any command is taken (:class:`~.commanders.CommanderGuard`).
        The command so decided is held ``command_delay_steps`` periods later."""
        u = self.watchdog.command(now_ns)
        if publishers is not None:
            self.commanders.update(publishers, now_ns)
            self.resumed = self.commanders.just_resumed()
            if self.resumed:
                self._reset_pending = True  # the remaining controller restarts its filters
        if self.commanders.blocked:
            u = 0.0
        self.applied = self._commands.push(u)
        self.stepper.step(self.applied, self.disturbance_force())
        self.t_ns += self.config.dt_ns

    def disturbance_force(self) -> float:
        """Disturbance force in force now [N]: the ``disturbance_*`` step plus the episode load
        of the last reset (noisy-episode mode)."""
        t_s = self.t_ns * 1e-9
        fd = float(self.config.disturbance.force_at(t_s))
        if self._episode_load is not None:
            fd += float(self._episode_load.force_at(t_s))
        return fd

    def sample(self) -> Sample:
        """The state to publish now: the state measured ``measurement_delay_steps`` periods ago
        (measured now, published then); the one-shot reset and uncommanded flags are
        consumed."""
        s = self.stepper.state
        if self.config.sensor.noisy:
            s = self.config.sensor.apply(s, self._rng)
        s, supply = self._measured.push((s[:N_STATE], self.stepper.supply_pressure))
        self._sequence += 1
        out = Sample(
            state=s,
            disturbance_force=self.disturbance_force(),
            sequence=self._sequence, watchdog=self.watchdog.tripped,
            refused=self.watchdog.refused,
            end_stop=bool(abs(s[X]) >= self.config.params.x_stop - 1e-12),
            reset=self._reset_pending, uncommanded=self.uncommanded,
            commanders=self.commanders.blocked, supply_pressure=supply)
        self._reset_pending = False
        self.uncommanded = False
        return out

    def reset(self, now_ns: int) -> int:
        """Back to ``initial_position`` at rest, chambers at P0, valve closed, a supply
        reservoir charged to ``Ps``; the command delay line holds 0 V again and the
        measurement delay line is emptied (no state from before the reset is published).

        In lockstep the reset state is the state of the next period (``t_ns`` advances one
        period), so that a command still in flight for the old state carries an old stamp.

        Noisy-episode mode (``config.episodes.active``): reset number :attr:`resets` draws
        (:meth:`.episodes.EpisodeVariation.draw`, seed ``noise_seed``) the reset position
        and a load step that replaces the last reset's, switched on ``load_time_s`` of sim
        time after the reset state; the draw is kept in :attr:`episode`.

        Returns
        -------
        int
            Stamp [ns] of the first state after the reset (it carries the reset flag).
        """
        cfg = self.config
        variation = cfg.episodes
        start = float(cfg.initial_position)
        self.episode = None
        if variation.active:
            self.episode = variation.draw(int(cfg.noise_seed), self.resets, start)
            start = self.episode.start_m
        self.resets += 1
        self.stepper.reset(initial_state(cfg.params, start))
        self._commands.clear()
        self._measured.clear()
        self._reset_pending = True
        if cfg.lockstep:
            self.t_ns += cfg.dt_ns
            self.watchdog.reset(self.t_ns)
            first_ns = self.t_ns
        else:
            self.watchdog.reset(now_ns)
            first_ns = now_ns + cfg.dt_ns
        # the reset state is the state at the axis time t_ns (the next step starts from it)
        self._episode_load = None if self.episode is None else Disturbance(
            self.t_ns * 1e-9 + self.episode.load_time_s, self.episode.load_force_n)
        return first_ns
