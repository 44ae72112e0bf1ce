"""Noisy episodes of the offline cost: what makes a rig's cost differ from run to run.

On a real axis the same gains never score the same twice: the position is quantized by the
encoder, the pressures are noisy, the load is not quite the same and the axis never returns to
exactly the same start. :class:`EpisodeNoise` draws these per evaluation (per member of the
batched closed loop, i.e. per episode) for :func:`ca_tuner.scoring.cost.make_cost`
(``noise=EpisodeNoise(...)``; off by default, and then the cost is exactly what it was):

* **sensor**: a :class:`pneu_plant_sim.sensor.SensorModel` between plant and controller; the
  default quantizes the position to 1 um (a typical linear encoder) and adds Gaussian noise of
  300 Pa (std) to both chamber pressures (a few tenths of a percent of the 0-10 bar range of a
  pressure transmitter). The episode is scored on the measured position, as a bag is;
* **load step**: a force uniform in ``[-F_max, F_max]`` [N] (default 15 N, 3.5 % of the static
  force range ``A (Ps - Patm)`` = 423 N) switched on at a time uniform over the run
  (``load_time='random'``) or from the start (``'start'``);
* **start jitter**: the start position uniform in ``x_init +- j`` [m] (default 5 mm); the
  setpoint profile is relative to the start, so the step size stays the same.

Randomness: candidate ``r`` (its row in the population) of call ``c`` of a cost (its
``noise_calls`` before the call) draws from
``numpy.random.default_rng(SeedSequence(seed, spawn_key=(c, r)))``: first the start offsets,
then the load forces, then the load times (one per member, i.e. per plant, each), then the
sensor noise of its members in the closed loop from the same generator. A run is therefore
reproducible from its seed and resumes exactly once the call count is restored, while the same
gains evaluated twice (in two calls, or twice in one batch) get different noise, like two
episodes on a rig. A candidate's noise depends on the seed, the call and its row only, not on
the size of the batch it runs in: a population split into chunks (evaluated on several workers,
:mod:`ca_tuner.scoring.distributed`) gets the same costs, bit for bit.

Measured spread (checked by ``test/scoring/test_noise.py``): the default IT2 gains (kp 5.5,
kd 0.04, ka 8) on the nominal plant, 0.1 m step, 3 s run, default ``CostWeights`` and default
noise: cost std / mean = **3.2 %** over 4000 evaluations (estimates from 50 evaluations: median
2.9 %, 1.9-3.9 % for 80 % of 40 seeds). The noise is one-sided: the median episode costs
+0.08 % more than the noise-free 5.17e-4 m^2 s, the mean +1.5 %, the 1 % and 99 % quantiles
are -0.5 % and +16 %: a load step after the move adds a transient error and its recovery, most
of all in the last 10 % of the run (the steady-state-error window of the cost, up to +17 %),
while one that pushes along the move while it is under way speeds it up a little (the lucky
draws, down to -3.4 %). Almost all of the spread is the load step: without it the spread is
0.04 % (the start jitter), and with ``k_pf = 0`` the pressures are not fed back, so the sensor
changes the cost only through the 1 um steps of the position (4e-7 relative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError
from pneu_plant_sim.disturbance import Disturbance
from pneu_plant_sim.sensor import SensorModel

__all__ = ['EpisodeDraw', 'EpisodeNoise', 'rig_sensor']

LOAD_TIMES = ('random', 'start')


def rig_sensor() -> SensorModel:
    """The default rig-like sensor: 1 um position steps, 300 Pa pressure noise (std)."""
    return SensorModel(q_position=1.0e-6, noise_pressure=300.0)


@dataclass(frozen=True, eq=False)
class EpisodeDraw:
    """The noise of one cost call for ``k`` candidates of ``P`` members each, ``B = k P``
    (module docstring); member ``i P + j`` is candidate ``i`` on plant ``j``.

    Attributes
    ----------
    start_m : ndarray (B,)
        Start positions [m] (``x_init`` plus the jitter).
    disturbances : list of Disturbance
        One load step per member (force [N], switch-on time [s]).
    rngs : list of numpy.random.Generator
        The generator of each candidate (``k``), to be passed on as the sensor noise sources
        of its members (``simulate_closed_loop(..., rng=rngs)``).
    """

    start_m: NDArray[np.float64]
    disturbances: list[Disturbance]
    rngs: list[np.random.Generator]


@dataclass(frozen=True)
class EpisodeNoise:
    """Noise of a rig episode, drawn per evaluation (module docstring).

    Attributes
    ----------
    sensor : SensorModel
        Measurement model between plant and controller (default :func:`rig_sensor`: 1 um
        position quantization, 300 Pa pressure noise std); ``SensorModel()`` for none.
    load_force_n : float
        ``F_max`` [N]: the load step is uniform in ``[-F_max, F_max]`` (default 15 N; 0: none).
    load_time : {'random', 'start'}
        The load switches on at a time uniform over the run, or at t = 0.
    start_jitter_m : float
        ``j`` [m]: the start position is uniform in ``x_init +- j`` (default 5 mm; 0: none).
    seed : int
        Seed of the noise stream (>= 0).
    """

    sensor: SensorModel = field(default_factory=rig_sensor)
    load_force_n: float = 15.0
    load_time: Literal['random', 'start'] = 'random'
    start_jitter_m: float = 5.0e-3
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.sensor, SensorModel):
            msg = f'EpisodeNoise.sensor={self.sensor!r} must be a SensorModel'
            raise TunerError(msg)
        for name, unit in (('load_force_n', 'N'), ('start_jitter_m', 'm')):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0.0:
                msg = f'EpisodeNoise.{name}={v!r} [{unit}] must be a finite number >= 0'
                raise TunerError(msg)
            object.__setattr__(self, name, float(v))
        if self.load_time not in LOAD_TIMES:
            msg = f'EpisodeNoise.load_time={self.load_time!r} is not one of {LOAD_TIMES!r}'
            raise TunerError(msg)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) \
                or self.seed < 0:
            msg = f'EpisodeNoise.seed={self.seed!r} must be an integer >= 0'
            raise TunerError(msg)
        object.__setattr__(self, 'seed', int(self.seed))

    def stream(self, call: int, row: int = 0) -> np.random.Generator:
        """The generator of candidate ``row`` (0, 1, ...) of cost call ``call`` (0, 1, ...):
        ``SeedSequence(seed, spawn_key=(call, row))``."""
        for name, v in (('call', call), ('row', row)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                msg = f'noise {name} index {v!r} must be an integer >= 0'
                raise TunerError(msg)
        return np.random.default_rng(
            np.random.SeedSequence(self.seed, spawn_key=(int(call), int(row))))

    def draw(self, call: int, x_init: ArrayLike, t_end_s: float, *,
             first_row: int = 0) -> EpisodeDraw:
        """The noise of cost call ``call`` for ``k`` candidates on ``P`` plants.

        Parameters
        ----------
        call : int
            Index of the cost call (the cost's ``noise_calls`` before it).
        x_init : array_like (k, P)
            Nominal start position [m] of each candidate (row) on each plant (column).
        t_end_s : float
            Run length [s]; a random load time is uniform in ``[0, t_end_s)``.
        first_row : int
            Row of ``x_init[0]`` in its population: row ``i`` here draws from
            :meth:`stream` ``(call, first_row + i)`` (a chunk of a population gets the noise
            that its rows get in the whole population).

        Returns
        -------
        EpisodeDraw
        """
        x = np.asarray(x_init, dtype=float)
        if x.ndim != 2:
            msg = f'x_init must have shape (candidates, plants), got {x.shape!r}'
            raise TunerError(msg)
        if isinstance(first_row, bool) or not isinstance(first_row, (int, np.integer)) \
                or first_row < 0:
            msg = f'first_row={first_row!r} must be an integer >= 0'
            raise TunerError(msg)
        p = int(x.shape[1])
        starts, dists, gens = [], [], []
        for i, row in enumerate(x):
            gen = self.stream(call, int(first_row) + i)
            starts.append(row + self.start_jitter_m * gen.uniform(-1.0, 1.0, p))
            force = self.load_force_n * gen.uniform(-1.0, 1.0, p)
            times = gen.uniform(0.0, float(t_end_s), p)
            if self.load_time == 'start':
                times = np.zeros(p)
            dists += [Disturbance(float(ts), float(f)) for ts, f in zip(times, force)]
            gens.append(gen)
        start = np.concatenate(starts) if starts else np.empty(0)
        return EpisodeDraw(start_m=start, disturbances=dists, rngs=gens)

    def to_dict(self) -> dict[str, object]:
        """The settings as a JSON-safe dict (the sensor's fields nested)."""
        return {'sensor': {name: float(getattr(self.sensor, name))
                           for name in self.sensor.__dataclass_fields__},
                'load_force_n': self.load_force_n, 'load_time': self.load_time,
                'start_jitter_m': self.start_jitter_m, 'seed': self.seed}
