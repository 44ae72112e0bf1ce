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

Randomness: call ``c`` of a cost (its ``noise_calls`` before the call) draws from
``numpy.random.default_rng(SeedSequence(seed, spawn_key=(c,)))``: first the start offsets,
then the load forces, then the load times (one per member each), then the sensor noise of the
closed loop from the same generator. A run is therefore reproducible from its seed and resumes
exactly once the call count is restored, while the same gains evaluated twice (in two calls,
or twice in one batch) get different noise, like two episodes on a rig.

Measured spread (checked by ``test/scoring/test_noise.py``): the default IT2 gains (kp 5.5,
kd 0.04, ka 8) on the nominal plant, 0.1 m step, 3 s run, default ``CostWeights`` and default
noise: cost std / mean = **3.2 %** over 4000 evaluations (estimates from 50 evaluations: median
3.2 %, 2.2-3.9 % for 80 % of the seeds). The noise is one-sided: the median episode costs
+0.09 % more than the noise-free 5.17e-4 m^2 s, the mean +1.6 %, the 1 % and 99 % quantiles
are -0.5 % and +16 %: a load step after the move adds a transient error and its recovery, most
of all in the last 10 % of the run (the steady-state-error window of the cost, up to +17 %),
while one that pushes along the move while it is under way speeds it up a little (the lucky
draws, down to -4 %). Almost all of the spread is the load step: without it the spread is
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
    """The noise of one cost call for ``B`` members (module docstring).

    Attributes
    ----------
    start_m : ndarray (B,)
        Start positions [m] (``x_init`` plus the jitter).
    disturbances : list of Disturbance
        One load step per member (force [N], switch-on time [s]).
    rng : numpy.random.Generator
        The call's generator, to be passed on as the sensor noise source.
    """

    start_m: NDArray[np.float64]
    disturbances: list[Disturbance]
    rng: np.random.Generator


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

    def stream(self, call: int) -> np.random.Generator:
        """The generator of cost call ``call`` (0, 1, ...): ``SeedSequence(seed, (call,))``."""
        if isinstance(call, bool) or not isinstance(call, (int, np.integer)) or call < 0:
            msg = f'noise call index {call!r} must be an integer >= 0'
            raise TunerError(msg)
        return np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(int(call),)))

    def draw(self, call: int, x_init: ArrayLike, t_end_s: float) -> EpisodeDraw:
        """The noise of cost call ``call`` for members starting nominally at ``x_init``.

        Parameters
        ----------
        call : int
            Index of the cost call (the cost's ``noise_calls`` before it).
        x_init : array_like (B,)
            Nominal start position of each member [m].
        t_end_s : float
            Run length [s]; a random load time is uniform in ``[0, t_end_s)``.

        Returns
        -------
        EpisodeDraw
        """
        x = np.asarray(x_init, dtype=float).reshape(-1)
        b = x.shape[0]
        gen = self.stream(call)
        start = x + self.start_jitter_m * gen.uniform(-1.0, 1.0, b)
        force = self.load_force_n * gen.uniform(-1.0, 1.0, b)
        times = gen.uniform(0.0, float(t_end_s), b)
        if self.load_time == 'start':
            times = np.zeros(b)
        dists = [Disturbance(float(ts), float(f)) for ts, f in zip(times, force)]
        return EpisodeDraw(start_m=start, disturbances=dists, rng=gen)

    def to_dict(self) -> dict[str, object]:
        """The settings as a JSON-safe dict (the sensor's fields nested)."""
        return {'sensor': {name: float(getattr(self.sensor, name))
                           for name in self.sensor.__dataclass_fields__},
                'load_force_n': self.load_force_n, 'load_time': self.load_time,
                'start_jitter_m': self.start_jitter_m, 'seed': self.seed}
