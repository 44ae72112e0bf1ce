"""Noisy episodes of the simulated axis (ROS-free): what differs from one ``~/reset`` to the next.

A rig never repeats an episode exactly: the load is not quite the same and the axis never
returns to exactly the same start. With :class:`EpisodeVariation` on (any of its three values
positive; all 0, the default, is off and the sim behaves bit for bit as without it), every
reset ``r`` (0 for the first reset since the start, counted by
:class:`~pneu_plant_sim.driver.axis.SimAxis`) draws from its own generator
``numpy.random.default_rng(SeedSequence(noise_seed, spawn_key=(r, 0)))``, in this order:

* the **start**: ``initial_position + start_jitter_m * U(-1, 1)`` [m], the reset position;
* the **load force**: ``load_force_n * U(-1, 1)`` [N] (opposes extension, as the
  ``disturbance_*`` step, to which it adds);
* the **load time**: ``U(0, load_window_s)`` [s of sim time after the reset state]; with
  ``load_window_s = 0`` the load is on from the reset state.

The load stays on until the next reset draws the next one. These are the draws of the offline
``ca_tuner.scoring.noise.EpisodeNoise(seed=noise_seed, load_force_n=..., start_jitter_m=...)``
for its call ``r`` and its first member (row 0) on a run of ``load_window_s``
(``load_time='random'``; a window of 0 is ``load_time='start'``), value for value (tested in
``ca_tuner``). The sensor noise (``noise.*``) is not part of it: it keeps its own stream,
seeded by ``noise_seed`` alone, so its sequence is the same with the variation on or off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import PlantError

__all__ = ['EpisodeVariation', 'ResetDraw']


@dataclass(frozen=True)
class ResetDraw:
    """What one reset drew (module docstring).

    Attributes
    ----------
    index : int
        The reset's number ``r`` since the start (0 for the first) [-].
    start_m : float
        Reset position [m] (``initial_position`` plus the jitter).
    load_force_n : float
        Episode load force [N], opposing extension.
    load_time_s : float
        Time the load switches on, after the reset state [s of sim time].
    """

    index: int
    start_m: float
    load_force_n: float
    load_time_s: float

    def text(self, initial_position: float) -> str:
        """One line for the log: the drawn values with their units."""
        return (f'episode {self.index}: start {self.start_m:.6f} m (jitter '
                f'{self.start_m - initial_position:+.6f} m), load {self.load_force_n:+.3f} N '
                f'from {self.load_time_s:.4f} s after the reset')


@dataclass(frozen=True)
class EpisodeVariation:
    """Per-reset start jitter and load step of the sim (module docstring).

    Attributes
    ----------
    load_force_n : float
        The load force is uniform in ``+-load_force_n`` [N] (>= 0; 0: no load).
    load_window_s : float
        The load time is uniform in ``[0, load_window_s)`` [s] after the reset state (>= 0;
        0: from the reset state on).
    start_jitter_m : float
        The reset position is uniform in ``initial_position +- start_jitter_m`` [m] (>= 0).

    Examples
    --------
    >>> v = EpisodeVariation(load_force_n=15.0, load_window_s=1.2, start_jitter_m=5e-3)
    >>> d = v.draw(seed=0, index=0, initial_position=0.0)
    >>> abs(d.start_m) <= 5e-3 and abs(d.load_force_n) <= 15.0 and 0.0 <= d.load_time_s < 1.2
    True
    >>> EpisodeVariation().active
    False
    """

    load_force_n: float = 0.0
    load_window_s: float = 0.0
    start_jitter_m: float = 0.0

    def __post_init__(self) -> None:
        for name, unit in (('load_force_n', 'N'), ('load_window_s', 's'),
                           ('start_jitter_m', 'm')):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0.0:
                raise PlantError(f'EpisodeVariation.{name} = {value!r} [{unit}] must be a '
                                 'finite number >= 0')

    @property
    def active(self) -> bool:
        """Whether a reset draws anything (some value is positive)."""
        return self.load_force_n > 0.0 or self.load_window_s > 0.0 or self.start_jitter_m > 0.0

    def draw(self, seed: int, index: int, initial_position: float) -> ResetDraw:
        """The draw of reset ``index`` (0, 1, ...) with seed ``seed`` (module docstring).

        Raises
        ------
        PlantError
            ``index`` or ``seed`` is not an integer >= 0.
        """
        for name, value in (('seed', seed), ('index', index)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                raise PlantError(f'episode draw: {name} = {value!r} must be an integer >= 0')
        gen = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(index), 0)))
        # size-1 draws in the order and arithmetic of EpisodeNoise.draw for one member
        start = float(initial_position) + self.start_jitter_m * gen.uniform(-1.0, 1.0, 1)
        force = self.load_force_n * gen.uniform(-1.0, 1.0, 1)
        time_s = gen.uniform(0.0, self.load_window_s, 1)
        return ResetDraw(int(index), float(start[0]), float(force[0]), float(time_s[0]))
