"""The move benchmark: the moves a user makes on a real axis, on a set of plants, and targets.

One 0.1 m step says little about an axis in service, so a controller is also judged on
(:func:`standard_moves`):

* steps of 2, 10, 50, 100 and 200 mm in both directions from three start positions (the ends
  of Table 1's ``x_init`` range and mid-stroke; a move whose target would come closer than
  ``end_clearance_m`` to an end stop is left out);
* a hold at mid-stroke under a load step of 15 % of the cylinder's largest static force
  ``A (Ps - Pa)`` (63.4 N on Table 1's axis), applied at ``t = 0.2 s`` against the motion (eq 2);
* an S-curve track: a minimum-jerk move of 200 mm in 0.6 s through mid-stroke.

Each runs on every plant of a set (:func:`move_plants`: a preset, its mass -30 % and +30 %,
and its Table 1 corners at one start), with the preset's sensor model, in one batched closed
loop per move (:func:`ca_tuner.scoring.closed_loop.simulate_closed_loop`). Per move and plant
(:class:`MoveMetrics`):

* rise (10-90 %), 2 % settling with a floor of ``band_floor_m`` = 0.05 mm on the band (a 2 mm
  step settles into +-0.05 mm, not +-0.04 mm), overshoot, effort and saturation share, as
  :func:`~ca_tuner.scoring.metrics.step_metrics` defines them;
* steady-state error: mean ``|r - y|`` over the last ``window_s`` of the run;
* hunting: the peak-to-peak position over that window (a settled axis holds still; a limit
  cycle of stiction and valve overlap shows here);
* peak error: the largest ``|r - y|`` after the load step (hold) or during the move (track).

:func:`summarize` gives the worst and the mean of each metric over moves and plants, and
:class:`MoveTargets` the targets a real axis is held to (:meth:`MoveTargets.check`).

The moves are independent (each with its own seeded sensor noise), so :func:`run_moves` takes a
``mapper`` to run them elsewhere: ``DaskCluster.map`` of :mod:`ca_tuner.scoring.distributed`
runs one move on every plant per task on a Dask cluster, with the same metrics, bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Literal

import numpy as np

from ca_tuner.errors import TunerError
from ca_tuner.records import Trace
from ca_tuner.scoring.closed_loop import ClosedLoopResult, simulate_closed_loop
from ca_tuner.scoring.metrics import step_metrics, tracking_metrics
from ca_tuner.scoring.profile import Profile
from it2flc_controller import ControllerConfig
from pneu_plant_sim.disturbance import Disturbance
from pneu_plant_sim.params import V_TABLE_MIN, PlantParams, corners
from pneu_plant_sim.sensor import SensorModel

__all__ = ['Move', 'MoveMetrics', 'MoveTargets', 'TargetResult', 'move_loops', 'move_plants',
           'run_moves', 'run_moves_batch', 'standard_moves', 'summarize']

#: step sizes of the benchmark [m]
STEP_SIZES_M = (0.002, 0.010, 0.050, 0.100, 0.200)
#: share of the largest static force ``A (Ps - Pa)`` taken as the load step of the hold
LOAD_SHARE = 0.15

MoveKind = Literal['step', 'hold', 'track']
#: ``mapper(fn, items)``: ``fn`` applied to every item, the results in order (``map``, or
#: ``DaskCluster.map`` of :mod:`ca_tuner.scoring.distributed`)
Mapper = Callable[[Callable[[Any], Any], Sequence[Any]], Iterable[Any]]


@dataclass(frozen=True)
class Move:
    """One benchmark move.

    Attributes
    ----------
    name : str
        E.g. ``'step +100 mm from -125 mm'``.
    kind : {'step', 'hold', 'track'}
    start_m : float
        Start position [m] (at rest, chambers at the plant's ``P0``).
    size_m : float
        Step or track size [m] (0 for a hold).
    t_end_s : float
        Run length [s].
    load_n : float
        Load step [N] (hold), opposing positive x.
    load_time_s : float
        Time of the load step [s].
    duration_s : float
        Duration of the track's minimum-jerk move [s].
    """

    name: str
    kind: MoveKind
    start_m: float
    size_m: float
    t_end_s: float
    load_n: float = 0.0
    load_time_s: float = 0.0
    duration_s: float = 0.0

    def profile(self) -> Profile:
        """The setpoint profile (relative to the start)."""
        if self.kind == 'step':
            return Profile.step(self.size_m)
        if self.kind == 'track':
            return Profile.scurve(self.size_m, self.duration_s, time=0.1)
        return Profile.hold()

    def disturbance(self) -> Disturbance | None:
        """The load step, if any."""
        return Disturbance(self.load_time_s, self.load_n) if self.load_n else None


def standard_moves(params: PlantParams | None = None, *, end_clearance_m: float = 0.025,
                   t_end_s: float = 3.0) -> list[Move]:
    """The benchmark moves on a plant of ``params``' geometry (module docstring).

    Parameters
    ----------
    params : PlantParams, optional
        Geometry and supply (default nominal): the start positions are ``-s, 0, +s`` with
        ``s`` the half span of Table 1's ``x_init`` (0.125 m), the load from ``A`` and ``Ps``.
    end_clearance_m : float
        Smallest distance [m] of a step's target to an end stop ``+-x_stop``.
    t_end_s : float
        Run length [s] of every move (the last ``window_s`` of :func:`run_moves` must fall
        after the settling).
    """
    p = PlantParams.nominal() if params is None else params
    half_span = abs(p.V10 - V_TABLE_MIN) / p.A  # Table 1: V1, V2 in 1.32..3.96e-4 m^3
    starts = (-half_span, 0.0, half_span)
    moves: list[Move] = []
    for start in starts:
        for size in STEP_SIZES_M:
            for sign in (1.0, -1.0):
                target = start + sign * size
                if abs(target) > p.x_stop - end_clearance_m:
                    continue
                moves.append(Move(f'step {sign * size * 1e3:+.0f} mm from {start * 1e3:+.0f} mm',
                                  'step', start, sign * size, t_end_s))
    load = LOAD_SHARE * p.A * (p.Ps - p.Patm)
    moves.append(Move(f'hold at 0 mm, {load:.0f} N load step', 'hold', 0.0, 0.0, t_end_s,
                      load_n=load, load_time_s=0.2))
    moves.append(Move('S-curve track -100 to +100 mm in 0.6 s', 'track', -0.1, 0.2, t_end_s,
                      duration_s=0.6))
    return moves


def move_plants(base: PlantParams | None = None, *, mass_share: float = 0.3
                ) -> list[tuple[str, PlantParams]]:
    """The plants of the benchmark: ``base``, its mass ``-+mass_share``, its Table 1 corners.

    The corners are taken at one ``x_init`` (the moves set their own start positions), so 16
    of the 32 remain.
    """
    p = PlantParams.nominal() if base is None else base
    if not 0.0 <= mass_share < 1.0:
        msg = f'mass_share={mass_share!r} must be in [0, 1)'
        raise TunerError(msg)
    out = [('preset', p),
           (f'M -{mass_share:.0%}', replace(p, M=p.M * (1.0 - mass_share)).validate()),
           (f'M +{mass_share:.0%}', replace(p, M=p.M * (1.0 + mass_share)).validate())]
    out += [(name.replace(' x_init-', ''), c) for name, c in corners(p)
            if name.endswith('x_init-')]
    return out


@dataclass(frozen=True)
class MoveMetrics:
    """Metrics of one move on one plant (module docstring; SI units, overshoot in %)."""

    move: str
    plant: str
    kind: str
    rise_time_s: float
    settling_time_s: float
    overshoot_pct: float
    steady_state_error_m: float
    hunting_pp_m: float
    peak_error_m: float
    tracking_rms_m: float
    effort_abs_vs: float
    saturation_share: float


#: the metrics of :class:`MoveMetrics` (all "larger is worse")
METRICS = tuple(f.name for f in fields(MoveMetrics) if f.name not in ('move', 'plant', 'kind'))


@dataclass(frozen=True)
class _MoveJob:
    """One move of every config on every plant (a task of :func:`run_moves_batch`)."""

    configs: tuple[ControllerConfig, ...]
    names: tuple[str, ...]
    plants: tuple[PlantParams, ...]
    move: Move
    seed: np.random.SeedSequence
    sensor: SensorModel | None
    dt_s: float
    window_s: float
    band_floor_m: float


def _jobs(configs: Sequence[ControllerConfig], plants: Sequence[tuple[str, PlantParams]],
          moves: Sequence[Move] | None, sensor: SensorModel | None, seed: int, dt_s: float,
          window_s: float, band_floor_m: float) -> list[_MoveJob]:
    """One job per move (default :func:`standard_moves` of the first plant), each with its
    own noise stream spawned from ``seed`` in the order of the moves."""
    if not plants:
        msg = 'run_moves needs at least one plant'
        raise TunerError(msg)
    cfgs = tuple(configs)
    if not cfgs:
        msg = 'run_moves_batch needs at least one config'
        raise TunerError(msg)
    names = tuple(n for n, _ in plants)
    plist = tuple(p for _, p in plants)
    todo = standard_moves(plist[0]) if moves is None else list(moves)
    for move in todo:
        if move.t_end_s <= window_s:
            msg = f'{move.name}: t_end_s={move.t_end_s!r} must exceed window_s={window_s!r}'
            raise TunerError(msg)
    seeds = np.random.SeedSequence(seed).spawn(len(todo))
    return [_MoveJob(cfgs, names, plist, move, ss, sensor, dt_s, window_s, band_floor_m)
            for move, ss in zip(todo, seeds, strict=True)]


def _simulate(job: _MoveJob) -> ClosedLoopResult:
    """The batched closed loop of one move: member ``i * P + j`` = config ``i`` on plant
    ``j``."""
    move = job.move
    members = [c for c in job.configs for _ in job.plants]
    member_plants = [p for _ in job.configs for p in job.plants]
    return simulate_closed_loop(members, member_plants, move.profile(), move.t_end_s,
                                job.dt_s, disturbance=move.disturbance(),
                                initial_position=np.full(len(members), move.start_m),
                                sensor=job.sensor, rng=np.random.default_rng(job.seed))


def move_loops(config: ControllerConfig, plants: Sequence[tuple[str, PlantParams]],
               moves: Sequence[Move] | None = None, *, sensor: SensorModel | None = None,
               seed: int = 0, dt_s: float = 1.0e-3,
               select: Callable[[Move], bool] | None = None
               ) -> Iterator[tuple[Move, ClosedLoopResult]]:
    """The closed loop of each move (``select``-ed ones only) of ``config`` on every plant
    (member ``j`` = plant ``j``), with the noise stream the move has in :func:`run_moves`:
    the traces behind its metrics, for a closer look at a move. Arguments as there."""
    for job in _jobs([config], plants, moves, sensor, seed, dt_s, 0.0, 0.0):
        if select is None or select(job.move):
            yield job.move, _simulate(job)


def _run_move(job: _MoveJob) -> list[list[MoveMetrics]]:
    """The metrics of one move, per config on every plant (one batched closed loop)."""
    move = job.move
    res = _simulate(job)
    out: list[list[MoveMetrics]] = [[] for _ in job.configs]
    for k, tr in enumerate(res.traces()):
        i, j = divmod(k, len(job.plants))
        out[i].append(_metrics(move, job.names[j], tr, job.window_s, job.band_floor_m))
    return out


def run_moves(config: ControllerConfig, plants: Sequence[tuple[str, PlantParams]],
              moves: Sequence[Move] | None = None, *, sensor: SensorModel | None = None,
              seed: int = 0, dt_s: float = 1.0e-3, window_s: float = 1.0,
              band_floor_m: float = 5.0e-5, mapper: Mapper | None = None
              ) -> list[MoveMetrics]:
    """Run every move on every plant with ``config``; one :class:`MoveMetrics` each.

    Parameters
    ----------
    config : ControllerConfig
    plants : sequence of (str, PlantParams)
        E.g. :func:`move_plants`.
    moves : sequence of Move, optional
        Default :func:`standard_moves` of the first plant.
    sensor : SensorModel, optional
        Measurement model (e.g. a preset's ``SimConfig.sensor``); its noise is seeded per move
        from ``seed``.
    seed : int
    dt_s : float
        Control period [s].
    window_s : float
        Final window [s] of the steady-state error and the hunting.
    band_floor_m : float
        Smallest half-width [m] of the settling band.
    mapper : callable, optional
        ``mapper(fn, jobs)`` runs the moves (one job per move, results in order); default
        ``map`` (here, one after the other); ``DaskCluster(...).map`` runs them on a cluster.
    """
    return run_moves_batch([config], plants, moves, sensor=sensor, seed=seed, dt_s=dt_s,
                           window_s=window_s, band_floor_m=band_floor_m, mapper=mapper)[0]


def run_moves_batch(configs: Sequence[ControllerConfig],
                    plants: Sequence[tuple[str, PlantParams]],
                    moves: Sequence[Move] | None = None, *, sensor: SensorModel | None = None,
                    seed: int = 0, dt_s: float = 1.0e-3, window_s: float = 1.0,
                    band_floor_m: float = 5.0e-5, mapper: Mapper | None = None
                    ) -> list[list[MoveMetrics]]:
    """:func:`run_moves` of several configs at once: per move one batched closed loop of every
    config on every plant (member ``i * P + j`` = config ``i`` on plant ``j``).

    Returns one list per config, in the order of :func:`run_moves`. Without a sensor model
    each list equals :func:`run_moves` of that config alone; with one, the noise of a move is
    drawn for the whole batch from the same seed, so a config's realization depends on its
    place in the batch (one config alone: exactly :func:`run_moves`). Arguments as there.
    """
    jobs = _jobs(configs, plants, moves, sensor, seed, dt_s, window_s, band_floor_m)
    run = map if mapper is None else mapper
    out: list[list[MoveMetrics]] = [[] for _ in configs]
    for per_move in run(_run_move, jobs):
        for i, per_config in enumerate(per_move):
            out[i].extend(per_config)
    return out


def _metrics(move: Move, plant: str, tr: Trace, window_s: float, band_floor_m: float
             ) -> MoveMetrics:
    t, r, y, u = tr.t_s, tr.setpoint_m, tr.position_m, tr.command_v
    sat = tr.saturated
    tail = t >= t[-1] - window_s
    e = r - y
    ss_err = float(np.mean(np.abs(e[tail])))
    hunting = float(np.ptp(y[tail]))
    nan = math.nan
    if move.kind == 'step':
        band = max(0.02, band_floor_m / abs(move.size_m))
        m = step_metrics(t, r, y, u, saturated=sat, settle_band=band, ss_window_s=window_s)
        return MoveMetrics(move.name, plant, move.kind, m.rise_time_s, m.settling_time_s,
                           m.overshoot_pct, ss_err, hunting, nan, nan, m.effort_abs_vs,
                           m.saturation_share)
    effort = float(np.sum(np.abs(u[:-1]) * np.diff(t)))
    share = float(np.mean(sat))
    if move.kind == 'hold':
        after = t >= move.load_time_s
        return MoveMetrics(move.name, plant, move.kind, nan, nan, nan, ss_err, hunting,
                           float(np.max(np.abs(e[after]))), nan, effort, share)
    moving = (t >= 0.1) & (t <= 0.1 + move.duration_s)
    tm = tracking_metrics(t[moving], r[moving], y[moving])
    return MoveMetrics(move.name, plant, move.kind, nan, nan, nan, ss_err, hunting,
                       tm.peak_m, tm.rms_m, effort, share)


def summarize(metrics: Sequence[MoveMetrics]) -> dict[str, tuple[float, float]]:
    """``{metric: (worst, mean)}`` over every move and plant where the metric applies.

    NaN (a metric a move kind does not have) is left out; an infinite settling time (never
    settled) makes the worst and the mean infinite.
    """
    out: dict[str, tuple[float, float]] = {}
    for name in METRICS:
        v = np.array([getattr(m, name) for m in metrics], dtype=np.float64)
        v = v[~np.isnan(v)]
        out[name] = (float(np.max(v)), float(np.mean(v))) if v.size else (math.nan, math.nan)
    return out


@dataclass(frozen=True)
class TargetResult:
    """One target: its worst value over the benchmark, its limit and whether it is met."""

    name: str
    worst: float
    limit: float
    met: bool


@dataclass(frozen=True)
class MoveTargets:
    """Targets of a real axis over the benchmark (worst over moves and plants).

    Attributes
    ----------
    hunting_pp_max_m : float
        Peak-to-peak position over the final window [m] (0.02 mm).
    steady_state_error_max_m : float
        Mean final ``|r - y|`` [m] (0.1 mm).
    overshoot_max_pct : float
        Step overshoot [%] (2 %).
    settling_100mm_max_s : float
        2 % settling of the 100 mm steps [s] (0.25 s).
    """

    hunting_pp_max_m: float = 2.0e-5
    steady_state_error_max_m: float = 1.0e-4
    overshoot_max_pct: float = 2.0
    settling_100mm_max_s: float = 0.25

    def check(self, metrics: Sequence[MoveMetrics]) -> list[TargetResult]:
        """Each target with the worst value of ``metrics``."""
        steps = [m for m in metrics if m.kind == 'step']
        big = [m for m in steps if '100 mm' in m.move]
        rows = [('hunting_pp_m', max(m.hunting_pp_m for m in metrics), self.hunting_pp_max_m),
                ('steady_state_error_m', max(m.steady_state_error_m for m in metrics),
                 self.steady_state_error_max_m),
                ('overshoot_pct', max((m.overshoot_pct for m in steps), default=math.nan),
                 self.overshoot_max_pct),
                ('settling_time_s (100 mm)',
                 max((m.settling_time_s for m in big), default=math.nan),
                 self.settling_100mm_max_s)]
        return [TargetResult(n, float(w), float(lim), bool(w <= lim)) for n, w, lim in rows]

    def to_dict(self) -> dict[str, float]:
        """The targets as a dict."""
        return {k: float(v) for k, v in asdict(self).items()}
