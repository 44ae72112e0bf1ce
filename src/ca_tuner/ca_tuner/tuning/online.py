"""Online tuning core (no ``rclpy``): episodes scored from their bags, checkpoints, summary.

The ``tuner`` node (:mod:`ca_tuner.ros.tuner_node`) is a thin ROS shell around
:class:`OnlineTuning` (through :class:`~ca_tuner.tuning.tuner_run.TunerRun`). One generation of
the cultural algorithm, or of another method (:func:`ca_tuner.optim.methods.optimize`,
ask/tell), is one batch of episodes; the batch is spread over ``n_workers`` axes in threads,
and each episode is run by a caller-supplied ``evaluate(worker, generation, candidate, x, bag)``
that sets the gains, runs the episode, records it to ``bag`` and returns an
:class:`EpisodeRecord` whose cost was computed **from the bag** (:func:`bag_cost`).

Files in ``output_dir``:

* ``episodes/gen{g:03d}_cand{i:02d}/``: the bag of candidate i of generation g (generation 0 is
  the initial population), every one kept;
* ``episodes.jsonl``: one JSON line per finished episode (appended and fsynced at once);
* ``checkpoint.json``: the solver state after every generation (tmp file + ``os.replace``).

A tuner restarted on the same ``output_dir`` resumes from the checkpoint; the episodes of the
interrupted generation that are already in the log (same generation, candidate and gains) are
not run again, so at most the episodes that were running when it stopped are repeated (one per
axis). Their partial bags are deleted first.

Cost of an episode (:func:`trace_cost`), the same function as offline
(:func:`ca_tuner.scoring.cost.trajectory_cost` over :func:`ca_tuner.bags.score.score_trace`, i.e.
:func:`ca_tuner.scoring.metrics.step_metrics` from the step time): ``'ise'`` is the paper's eq 20
(``CostWeights.ise_only()``), ``'penalized'`` adds the overshoot, saturation and
steady-state-error penalties of ``CostWeights()``. A failed episode (aborted by the safety
limits or a timeout, an end stop reached, a non-finite position, divergence) costs
``failure (1 + min(ISE / (S^2 T), 1))``, and a candidate the controller refused (no bag)
costs ``2 failure``: large, finite, graded. So does a candidate that a ``precheck`` refuses
(e.g. the margin pre-check, :mod:`ca_tuner.tuning.warm_start`): it is never run.

This module is longer than 400 lines: one concept (the online tuning run), its episode
records and their log and checkpoint, which only this run writes and reads.

Length: about 520 lines, 40 of them the description above; the episode record, its log and the
tuning loop that writes them share one file format and are kept together.
"""

from __future__ import annotations

import json
import math
import os
import queue
import shutil
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ca_tuner.bags.io import INCOMPLETE_SUFFIX, read_trace
from ca_tuner.bags.score import score_trace
from ca_tuner.errors import TunerError
from ca_tuner.jsonio import write_json_atomic
from ca_tuner.optim.methods import check_method, optimize
from ca_tuner.optim.space import SearchSpace
from ca_tuner.records import StepMetrics, Trace, TuneResult
from ca_tuner.scoring.cost import CostWeights, trajectory_cost
from ca_tuner.scoring.variables import VariableMap

__all__ = [
    'CHECKPOINT_NAME', 'COSTS', 'LOG_NAME', 'EpisodeRecord', 'EpisodeScore', 'OnlineTuning',
    'bag_cost', 'candidate_params', 'cost_weights', 'episode_name', 'refused_cost',
    'trace_cost', 'write_json_atomic',
]

CHECKPOINT_NAME = 'checkpoint.json'
LOG_NAME = 'episodes.jsonl'
EPISODES_DIR = 'episodes'
_CHECKPOINT_VERSION = 1
#: cost names -> weights factory
COSTS: dict[str, Callable[[], CostWeights]] = {'ise': CostWeights.ise_only,
                                              'penalized': CostWeights}

#: evaluate(worker, generation, candidate, x by name, bag path) -> EpisodeRecord
Evaluate = Callable[[int, int, int, dict[str, float], Path], 'EpisodeRecord']


def cost_weights(name: str, failure: float | None = None) -> CostWeights:
    """Weights of the cost ``name`` (``'ise'`` or ``'penalized'``), optional failure cost."""
    if name not in COSTS:
        msg = f'cost {name!r} is not one of {sorted(COSTS)!r}'
        raise TunerError(msg)
    weights = COSTS[name]()
    if failure is not None:
        weights = CostWeights(**{**weights.to_dict(), 'failure': float(failure)})
    return weights


def episode_name(generation: int, candidate: int) -> str:
    """Folder name of an episode's bag: ``gen{g:03d}_cand{i:02d}``."""
    return f'gen{generation:03d}_cand{candidate:02d}'


def refused_cost(weights: CostWeights) -> float:
    """Cost of a candidate that never ran (refused by the controller) [m^2 s]: 2 failure."""
    return 2.0 * weights.failure


def _json_float(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


# ------------------------------------------------------------------------------ scoring
@dataclass(frozen=True)
class EpisodeScore:
    """Cost of one recorded episode and what it was computed from.

    Attributes
    ----------
    cost : float
        The cost told to the optimizer [m^2 s], finite.
    failed : bool
        The episode failed (see the module docstring).
    hit_stop : bool
        The position reached an end stop.
    metrics : StepMetrics
        Step metrics of the trace (from the step time).
    """

    cost: float
    failed: bool
    hit_stop: bool
    metrics: StepMetrics


def trace_cost(trace: Trace, weights: CostWeights, *, completed: bool = True,
               end_stop_m: float = 0.25) -> EpisodeScore:
    """Cost of a recorded episode (the function online and offline tuning share).

    Parameters
    ----------
    trace : Trace
        The episode, e.g. from :func:`ca_tuner.bags.io.read_trace`.
    weights : CostWeights
        Cost weights (:func:`cost_weights`).
    completed : bool
        False if the episode was aborted (safety limits, timeout): then it counts as failed.
    end_stop_m : float
        End stops at +-end_stop_m [m]; a position at or beyond them is a crash (failed).

    Returns
    -------
    EpisodeScore
    """
    step, _ = score_trace(trace)
    position = trace.position_m
    finite = bool(np.all(np.isfinite(position)))
    hit_stop = bool(np.any(np.abs(position[np.isfinite(position)]) >= end_stop_m - 1e-9))
    run_s = float(trace.t_s[-1] - trace.t_s[0])
    # an aborted episode is graded like a non-finite run: failure (1 + min(grade, 1))
    cost, failed = trajectory_cost(step, weights, run_s=run_s, hit_stop=hit_stop,
                                   finite=finite and completed)
    return EpisodeScore(cost=float(cost), failed=bool(failed), hit_stop=hit_stop, metrics=step)


def bag_cost(path: Path | str, weights: CostWeights, *, completed: bool = True,
             end_stop_m: float = 0.25, namespace: str | None = None) -> EpisodeScore:
    """Read an episode's bag and score it with :func:`trace_cost`.

    Raises
    ------
    BagError
        Unreadable bag, or too few states after the first setpoint.
    """
    return trace_cost(read_trace(path, namespace=namespace), weights, completed=completed,
                      end_stop_m=end_stop_m)


def candidate_params(x: Mapping[str, float], base: Mapping[str, Any]) -> dict[str, Any]:
    """Controller parameters that set candidate ``x`` (decision variables by name).

    Names and mapping are those of :class:`ca_tuner.scoring.variables.VariableMap` (the
    batched cost's): ``'kp'`` (case-insensitive) sets a scalar parameter,
    ``'e_sigma_upper[1]'`` one element of an array parameter (the others from ``base``, the
    controller's current values), ``'e_sigma_upper'`` every element, a set-shape variable
    (``'e_spread'``, ``'e_sigma'``, ``'e_fou'``, ...) the arrays it shapes.

    Raises
    ------
    TunerError
        An unknown name, two variables that set the same value, an array parameter that
        ``base`` holds as a scalar.
    """
    return VariableMap(list(x)).changes(list(x.values()), base)


# ------------------------------------------------------------------------------ records
@dataclass(frozen=True)
class EpisodeRecord:
    """One finished episode (a line of ``episodes.jsonl``).

    Attributes
    ----------
    generation, candidate : int
        Generation (0: initial population) and index in the batch.
    x : dict
        The candidate by variable name.
    cost : float
        Cost told to the optimizer [m^2 s].
    completed : bool
        The episode ran its full length (not aborted, not refused).
    failed : bool
        Scored as failed.
    message : str
        Outcome, e.g. ``'completed'``, the abort or refusal reason.
    bag : str or None
        Path of the bag (None if the candidate never ran).
    namespace : str
        Axis it ran on.
    wall_s : float
        Wall time of the episode including set-up and scoring [s].
    metrics : dict
        Step metrics (non-finite as None).
    """

    generation: int
    candidate: int
    x: dict[str, float]
    cost: float
    completed: bool
    failed: bool
    message: str
    bag: str | None = None
    namespace: str = ''
    wall_s: float = 0.0
    metrics: dict[str, float | None] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return asdict(self)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> EpisodeRecord:
        """Inverse of :meth:`to_json`."""
        return cls(**dict(d))

    @classmethod
    def scored(cls, generation: int, candidate: int, x: Mapping[str, float],
               score: EpisodeScore, *, completed: bool, message: str, bag: Path | str,
               namespace: str = '', wall_s: float = 0.0) -> EpisodeRecord:
        """The record of an episode that ran and was scored from its bag."""
        return cls(generation, candidate, dict(x), score.cost, completed, score.failed,
                   message, str(bag), namespace, float(wall_s),
                   {k: _json_float(v) for k, v in score.metrics.to_dict().items()})


class _EpisodeLog:
    """``episodes.jsonl``: append-only, one fsynced line per episode, thread-safe."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._lock = threading.Lock()

    def load(self) -> list[EpisodeRecord]:
        if not self.path.exists():
            return []
        records = []
        lines = self.path.read_text(encoding='utf-8').splitlines()
        for n, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                records.append(EpisodeRecord.from_json(json.loads(line)))
            except (json.JSONDecodeError, TypeError) as err:
                if n == len(lines):
                    break  # the last line cut by a kill: that episode runs again
                msg = f'{str(self.path)!r} line {n} is not an episode record: {err}'
                raise TunerError(msg) from err
        return records

    def append(self, record: EpisodeRecord) -> None:
        line = json.dumps(record.to_json(), allow_nan=False) + '\n'
        with self._lock, open(self.path, 'a', encoding='utf-8') as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())


# ------------------------------------------------------------------------------ the run
class OnlineTuning:
    """The cultural algorithm (or another method) over episodes on ``n_workers`` axes,
    resumable.

    Parameters
    ----------
    space : SearchSpace
        Decision variables (named as the controller's parameters).
    output_dir : Path
        Run folder (created); a checkpoint in it is resumed.
    evaluate : callable
        ``evaluate(worker, generation, candidate, x, bag) -> EpisodeRecord``; ``worker`` in
        ``range(n_workers)`` names the axis; ``bag`` does not exist when called. Exceptions
        stop the run (after the other workers finish their current episode).
    n_workers : int
        Axes used in parallel (one thread each).
    ca_kwargs : mapping
        Keywords of the method's solver (:func:`ca_tuner.optim.methods.make_solver`; for the
        CA those of :class:`~ca_tuner.optim.ca.CulturalAlgorithm`) for a new run (ignored when
        resuming: the checkpoint holds them).
    log : callable
        Progress lines (e.g. a ROS logger's ``info``).
    method : str
        One of :data:`ca_tuner.optim.methods.METHODS` (default ``'ca'``); a checkpoint of
        another method in ``output_dir`` is refused.
    precheck : callable, optional
        ``precheck(x) -> reason or None``, asked for every candidate before its episode
        (e.g. :class:`ca_tuner.tuning.warm_start.MarginCheck`): a reason refuses the candidate
        without running it: ``evaluate`` is not called, the record (no bag, message
        ``'refused: <reason>'``) costs ``refused`` and is logged like an episode.
    refused : float
        Cost of a refused candidate [m^2 s] (default :func:`refused_cost` of the default
        weights, 2e3).
    """

    def __init__(self, space: SearchSpace, output_dir: Path | str, evaluate: Evaluate,
                 n_workers: int = 1, *, ca_kwargs: Mapping[str, Any] | None = None,
                 log: Callable[[str], None] = print, method: str = 'ca',
                 precheck: Callable[[dict[str, float]], str | None] | None = None,
                 refused: float | None = None) -> None:
        if n_workers < 1:
            msg = f'n_workers must be >= 1, got {n_workers!r}'
            raise TunerError(msg)
        self.method = check_method(method)
        self.space = space
        self.output_dir = Path(output_dir)
        self.episodes_dir = self.output_dir / EPISODES_DIR
        self.episodes_dir.mkdir(parents=True, exist_ok=True)
        self._evaluate = evaluate
        self._n_workers = int(n_workers)
        self._ca_kwargs = dict(ca_kwargs or {})
        self._log = log
        self._precheck = precheck
        self._refused = refused_cost(CostWeights()) if refused is None else float(refused)
        self._episode_log = _EpisodeLog(self.output_dir / LOG_NAME)
        self.records: list[EpisodeRecord] = self._episode_log.load()
        self._generation = 0
        self.resumed = False

    @property
    def checkpoint_path(self) -> Path:
        """``output_dir/checkpoint.json``."""
        return self.output_dir / CHECKPOINT_NAME

    def _load_state(self) -> dict[str, Any] | None:
        if not self.checkpoint_path.exists():
            return None
        try:
            data = json.loads(self.checkpoint_path.read_text(encoding='utf-8'))
        except (OSError, json.JSONDecodeError) as err:
            msg = f'cannot read checkpoint {str(self.checkpoint_path)!r}: {err}'
            raise TunerError(msg) from err
        if data.get('version') != _CHECKPOINT_VERSION:
            msg = (f'checkpoint {str(self.checkpoint_path)!r} has version '
                   f'{data.get("version")!r}, expected {_CHECKPOINT_VERSION}')
            raise TunerError(msg)
        state = data['ca']
        stored = state.get('method', 'ca')  # checkpoints before methods: ca
        if stored != self.method:
            msg = (f'checkpoint {str(self.checkpoint_path)!r} was written by method {stored!r}, '
                   f'not {self.method!r}: set method to {stored!r} to resume it, or use '
                   'another output_dir')
            raise TunerError(msg)
        if SearchSpace.from_list(state['space']) != self.space:
            msg = (f'checkpoint {str(self.checkpoint_path)!r} tunes {state["space"]!r}, not '
                   f'{self.space.to_list()!r}: use another output_dir')
            raise TunerError(msg)
        self._generation = int(data['next_generation'])
        return dict(state)

    def _checkpoint(self, state: dict[str, Any]) -> None:
        self._generation += 1
        write_json_atomic(self.checkpoint_path, {
            'version': _CHECKPOINT_VERSION, 'next_generation': self._generation, 'ca': state})

    def _logged(self, g: int, i: int, x: dict[str, float]) -> EpisodeRecord | None:
        for rec in reversed(self.records):
            if rec.generation == g and rec.candidate == i and rec.x.keys() == x.keys() and all(
                    math.isclose(rec.x[k], x[k], rel_tol=1e-12, abs_tol=0.0) for k in x):
                return rec
        return None

    def _batch(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        """Evaluate one generation (the ``fun_batch`` of
        :func:`ca_tuner.optim.methods.optimize`)."""
        g = self._generation
        t0 = time.monotonic()
        costs = np.full(X.shape[0], np.nan)
        todo: queue.Queue[tuple[int, dict[str, float]]] = queue.Queue()
        reused = 0
        for i, row in enumerate(X):
            x = self.space.to_dict(row)
            rec = self._logged(g, i, x)
            if rec is not None:
                costs[i] = rec.cost
                reused += 1
            elif (rec := self._refuse(g, i, x)) is not None:
                costs[i] = rec.cost
            else:
                todo.put((i, x))
        if reused:
            self._log(f'generation {g}: {reused} episode(s) taken from the log (resumed)')
        errors: list[BaseException] = []
        lock = threading.Lock()

        def work(worker: int) -> None:
            while not errors:
                try:
                    i, x = todo.get_nowait()
                except queue.Empty:
                    return
                bag = self.episodes_dir / episode_name(g, i)
                for stale in (bag, bag.with_name(bag.name + INCOMPLETE_SUFFIX)):
                    if stale.exists():  # left by an interrupted run
                        shutil.rmtree(stale)
                try:
                    rec = self._evaluate(worker, g, i, x, bag)
                except BaseException as err:  # noqa: BLE001 - re-raised in the caller
                    with lock:
                        errors.append(err)
                    return
                self._episode_log.append(rec)
                with lock:
                    self.records.append(rec)
                    costs[i] = rec.cost
                self._log(f'gen {g} cand {i} [{rec.namespace or "/"}] cost {rec.cost:.6g} '
                          f'({rec.message}) x={_fmt_x(x)}')

        threads = [threading.Thread(target=work, args=(w,), name=f'tuner-axis-{w}', daemon=True)
                   for w in range(min(self._n_workers, max(1, todo.qsize())))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        if errors:
            raise errors[0]
        done = [r for r in self.records if r.generation == g]
        self._log(f'generation {g}: best {float(np.min(costs)):.6g} of {X.shape[0]} in '
                  f'{time.monotonic() - t0:.1f} s wall ({len(done)} episodes logged)')
        return costs

    def _refuse(self, g: int, i: int, x: dict[str, float]) -> EpisodeRecord | None:
        """The logged record of candidate ``x`` if the pre-check refuses it, else None."""
        if self._precheck is None:
            return None
        t0 = time.monotonic()
        why = self._precheck(x)
        if why is None:
            return None
        rec = EpisodeRecord(g, i, dict(x), self._refused, False, True, f'refused: {why}',
                            None, '', time.monotonic() - t0)
        self._episode_log.append(rec)
        self.records.append(rec)
        self._log(f'gen {g} cand {i} refused without an episode, cost {rec.cost:.6g} '
                  f'({why}) x={_fmt_x(x)}')
        return rec

    def run(self) -> TuneResult:
        """Run (or resume) to the end of the budget; returns the method's result."""
        state = self._load_state()
        if state is not None:
            self.resumed = True
            self._log(f'resuming {str(self.checkpoint_path)!r} ({state.get("method", "ca")}) '
                      f'at generation {self._generation} ({len(self.records)} episodes logged)')
            return optimize(self._batch, self.space, method=self.method,
                            checkpoint=self._checkpoint, state=state)
        return optimize(self._batch, self.space, method=self.method,
                        checkpoint=self._checkpoint, **self._ca_kwargs)

    def summary(self, result: TuneResult) -> dict[str, Any]:
        """The run as a JSON-ready dict (``summary.json``).

        Keys: ``best_x`` (by name), ``best_cost``, ``history`` (best so far after each
        generation), ``generation_best`` (best of each generation's own episodes),
        ``nfev``, ``nit``, ``message``, ``episodes`` (every episode: generation, candidate,
        namespace, bag, cost, completed, failed, message, x, wall_s, metrics).
        """
        gens = sorted({r.generation for r in self.records})
        return {
            'method': self.method,
            'best_x': dict(result.x_dict),
            'best_cost': _json_float(result.fun),
            'history': [_json_float(h) for h in result.history],
            'generation_best': [min(r.cost for r in self.records if r.generation == g)
                                for g in gens],
            'nfev': result.nfev,
            'nit': result.nit,
            'success': result.success,
            'message': result.message,
            'space': self.space.to_list(),
            'episodes': [r.to_json() for r in _unique(self.records)],
        }


def _unique(records: Sequence[EpisodeRecord]) -> list[EpisodeRecord]:
    """The last record of each (generation, candidate), in (generation, candidate) order."""
    last = {(r.generation, r.candidate): r for r in records}
    return [last[k] for k in sorted(last)]


def _fmt_x(x: Mapping[str, float]) -> str:
    return '{' + ', '.join(f'{k}: {v:.4g}' for k, v in x.items()) + '}'

