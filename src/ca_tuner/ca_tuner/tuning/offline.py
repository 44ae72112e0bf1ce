"""Offline tuning (the core of ``tune_offline``): the controller gains against the plant core.

The cultural algorithm (:class:`ca_tuner.optim.ca.CulturalAlgorithm`, ask/tell), or another
method of :mod:`ca_tuner.optim.methods` (``method``: ``de``, ``random``, ``cmaes``, ``bo``),
proposes a population per generation; :func:`ca_tuner.scoring.cost.make_cost` scores it in one
batched closed-loop run (population x plants). After every generation the solver's
``state_dict`` is
written atomically to ``OUT/checkpoint.json`` (with the run's settings), so ``--resume``
continues to exactly the result of an uninterrupted run. A warm start (``--warm-start
PARAMS.yaml``, e.g. the ``controller.yaml`` of an earlier run) makes the file's values of the
tuned variables the incumbent: it is evaluated first, seeds the method and bounds every
candidate to a trust region around it (:mod:`ca_tuner.optim.trust`). At the end it writes
``controller.yaml`` (ROS parameters for the ``controller`` node, key ``/**`` so that it applies
under any namespace), ``tuning.json`` and
PNG plots (:mod:`ca_tuner.tuning.offline_plots`). With ``dask`` (``--dask local|ADDRESS``)
the populations (and the baselines' batches) are evaluated on a Dask cluster
(:class:`ca_tuner.scoring.distributed.DaskEvaluator`), with the same results bit for bit; the
final noise-free evaluation of the best and the start gains stays in this process. The command
line is :mod:`ca_tuner.cli.tune_offline`.

Default bounds (:data:`DEFAULT_BOUNDS`) are set for our plant's scaling (controller README:
``x1 = Kp e``, ``x2 = Kd de`` clipped to the universe [-1, 1], ``u = Ka z``):

* ``Kp`` in [0.5, 50] 1/m, log: the universe edge ``e = 1/Kp`` from 2 m (never clipped over the
  0.5 m stroke) down to 20 mm (a 0.1 m step deep in the clipped region, near bang-bang);
* ``Kd`` in [1e-3, 2] s/m, log: the edge from 1000 m/s (derivative action practically off) to
  0.5 m/s (below the axis' top speed of a few m/s, so the rate input saturates in a fast move);
* ``Ka`` in [1, 100] V, log: the output scale from 1 V (a tenth of the valve range, sluggish) to
  10x the +-10 V limit (the surface's outer part always saturates);
* ``k_pf`` in [0, 0.1] V/N, linear (0 is the paper's controller): 0.1 V/N turns a chamber
  pressure difference of 1 bar (106 N on the 10.6 cm^2 piston) into the full 10 V;
* ``Ki`` in [0, 200] 1/(m s) for the PID, [0, 25] 1/(m s) for the fuzzy types
  (:data:`TYPE_BOUNDS`), linear. ``Ki`` is scaled by ``Ka`` (the integral gain is ``Ka Ki``
  [V/(m s)] for every type), and the default ``Ka`` is 1 for the PID but 8 V for the fuzzy
  types, whose small-signal proportional gain (15.3 V/m) is about the PID's (15 V/m): both upper
  bounds are an integral gain of 200 V/(m s) at the default ``Ka``, somewhat beyond where the
  nominal phase margin falls below 45 deg at the default gains (129-146 V/(m s), every type;
  ``scripts/integral_table.py``).
* ``tau_d`` in [2e-4, 0.02] s, log: the derivative filter from a fifth of the 1 ms period
  (practically a plain difference) to a corner at 50 rad/s, at the pneumatic mode (45 rad/s);
* the set-shape variables (:mod:`ca_tuner.scoring.variables`, unitless, in the scaled inputs):
  ``{e,de}_spread`` in [0.25, 2], log: Low and High at a quarter of the universe edge (the
  surface saturates there, near a relay) to twice the edge (the outer sets' peaks beyond the
  clip); ``{e,de}_sigma`` (and ``_sigma_mid``, ``_sigma_outer``) in [0.1, 1.5], log:
  neighbours (spread 1) crossing at grade 4e-6 (a staircase surface) to 0.95 (flat, heavily
  overlapping sets), 0.61 at the default 0.5; ``{e,de}_fou`` in [0, 0.9], linear: no footprint
  (the type-1 sets) to a lower MF a tenth as wide as the mid (default 0.2: sigmas 0.4 / 0.6).

The defaults (it2 ``kp = 5.5``, ``kd = 0.04``, ``ka = 8``; spread 1, sigma 0.5, footprint 0.2,
``tau_d`` 2 ms) sit well inside, on a log scale.
The gains trade off along a ridge (``Ka Kp`` sets the small-signal gain), which a log scale makes
straight; a random scan of 2000 candidates on the nominal plant put every good candidate
inside these boxes, away from the edges except ``Ka`` with pressure feedback.

This module is about 590 lines: the run, its settings (with the warm start's) and outputs;
the plots are in :mod:`ca_tuner.tuning.offline_plots`, the warm-start file in
:mod:`ca_tuner.tuning.warm_start` and the command line in :mod:`ca_tuner.cli.tune_offline`.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ca_tuner.errors import TunerError
from ca_tuner.jsonio import json_safe, write_text_atomic
from ca_tuner.optim.baselines import de_search, random_search
from ca_tuner.optim.methods import check_method, make_solver, solver_from_state
from ca_tuner.optim.reevaluation import IncumbentReevaluation
from ca_tuner.optim.space import SearchSpace, Variable
from ca_tuner.optim.trust import (
    DEFAULT_RADIUS,
    DEFAULT_WIDEN,
    TrustRegionSolver,
    warm_start_solver,
)
from ca_tuner.records import TuneResult
from ca_tuner.scoring.cost import BatchCost, CostWeights, make_cost
from ca_tuner.scoring.distributed import DaskEvaluator
from ca_tuner.scoring.margins import MarginLimits
from ca_tuner.scoring.noise import EpisodeNoise
from ca_tuner.scoring.presets import read_param_file
from ca_tuner.scoring.profile import Profile
from ca_tuner.scoring.variables import SHAPE_VARIABLES, VariableMap, expand_variables, resolve
from ca_tuner.tuning.offline_plots import plot_run
from ca_tuner.tuning.warm_start import warm_start_point
from it2flc_controller import PARAM_RANGES, ControllerConfig
from it2flc_controller.errors import FuzzyError

__all__ = ['CHECKPOINT_NAME', 'DEFAULT_BOUNDS', 'RUN_KEYS', 'TYPE_BOUNDS', 'OfflineSetup',
           'load_params_yaml', 'offline_space', 'parse_bounds', 'run_offline',
           'write_params_yaml']

#: ``name: (lower, upper, log)`` default search bounds (module docstring); units of the
#: ControllerConfig field.
DEFAULT_BOUNDS: dict[str, tuple[float, float, bool]] = {
    'kp': (0.5, 50.0, True),
    'kd': (1.0e-3, 2.0, True),
    'ka': (1.0, 100.0, True),
    'k_pf': (0.0, 0.1, False),
    'ki': (0.0, 200.0, False),
    'tau_d': (2.0e-4, 0.02, True),
    # the set-shape variables, unitless (ca_tuner.scoring.variables.SHAPE_VARIABLES)
    **{name: (v.lower, v.upper, v.log) for name, v in SHAPE_VARIABLES.items()},
}
#: Per-type replacements of :data:`DEFAULT_BOUNDS` (module docstring): the fuzzy types' ``ki``
#: for their ``Ka`` of about 8 V (the same integral gain ``Ka Ki`` <= 200 V/(m s) as the PID's
#: bound at ``Ka = 1``).
TYPE_BOUNDS: dict[str, dict[str, tuple[float, float, bool]]] = {
    'it2': {'ki': (0.0, 25.0, False)},
    't1': {'ki': (0.0, 25.0, False)},
}

CHECKPOINT_NAME = 'checkpoint.json'
_CHECKPOINT_VERSION = 1


# ------------------------------------------------------------------------------- helpers
def offline_space(names: Sequence[str],
                  bounds: dict[str, tuple[float, float]] | None = None,
                  controller_type: str | None = None) -> SearchSpace:
    """The search space of ``names`` with :data:`DEFAULT_BOUNDS` and overrides ``bounds``.

    Parameters
    ----------
    names : sequence of str
        Decision variables (ControllerConfig fields and set-shape variables, case-insensitive,
        :mod:`ca_tuner.scoring.variables`; variable sets expanded first), kept as spelled.
    bounds : dict, optional
        ``name: (lower, upper)`` overrides (keys as spelled in ``names``, case-insensitive).
        A variable without a default needs one. Log scale is kept where the default has it
        and the lower bound is positive.
    controller_type : str, optional
        The tuned controller's type: its :data:`TYPE_BOUNDS` replace the defaults (None: the
        plain :data:`DEFAULT_BOUNDS`, e.g. for the tuner node, which does not know the live
        controller's type; give ``Ki``'s bounds there for a fuzzy controller).
    """
    overrides = {k.lower(): v for k, v in (bounds or {}).items()}
    unknown = sorted(set(overrides) - {n.lower() for n in names})
    if unknown:
        msg = f'bounds given for {unknown!r}, which are not decision variables {list(names)!r}'
        raise TunerError(msg)
    VariableMap(names)  # known names, none setting a value another one sets
    out = []
    for name in names:
        target = resolve(name)
        key = target.field if target.shape is None else target.shape.name
        assert key is not None
        default = TYPE_BOUNDS.get(controller_type or '', {}).get(key, DEFAULT_BOUNDS.get(key))
        if name.lower() in overrides:
            lo, hi = overrides[name.lower()]
            log = bool(default[2]) if default is not None else False
            log = log and lo > 0.0
        elif default is not None:
            lo, hi, log = default
        else:
            msg = f'no default bounds for {name!r}: give them with --bounds {name}=LO:HI'
            raise TunerError(msg)
        rng = PARAM_RANGES[key] if target.shape is None else target.shape.valid
        if lo < rng.min or hi > rng.max:
            msg = (f'bounds [{lo!r}, {hi!r}] of {name!r} leave the valid range '
                   f'[{rng.min!r}, {rng.max!r}] {rng.unit}')
            raise TunerError(msg)
        out.append(Variable(name, float(lo), float(hi), rng.unit, log))
    return SearchSpace(out)


def load_params_yaml(path: str | Path) -> dict[str, Any]:
    """The ``ros__parameters`` of a ROS 2 parameter file (the first node entry having them).

    Accepts ``{node: {ros__parameters: {...}}}`` under any key (``/**``, ``controller``,
    ``/ns/controller``) and a plain ``{name: value}`` mapping.
    """
    data = read_param_file(path)
    for value in data.values():
        if isinstance(value, dict) and isinstance(value.get('ros__parameters'), dict):
            return dict(value['ros__parameters'])
    if 'ros__parameters' in data and isinstance(data['ros__parameters'], dict):
        return dict(data['ros__parameters'])
    return dict(data)


def write_params_yaml(path: Path, config: ControllerConfig, comment: str = '') -> None:
    """Write ``config`` as a ROS 2 parameter file for the ``controller`` node (key ``/**``)."""
    import yaml

    body = yaml.safe_dump({'/**': {'ros__parameters': config.to_params()}},
                           default_flow_style=None, sort_keys=False)
    head = ''.join(f'# {line}\n' for line in comment.splitlines())
    write_text_atomic(path, head + body)


def _clean(obj: Any) -> Any:
    """JSON-safe copy: non-finite floats become None, numpy scalars and arrays plain."""
    return json_safe(obj, keep_inf=False)


def parse_bounds(items: Sequence[str]) -> dict[str, tuple[float, float]]:
    """``['Kp=1:20', ...]`` (``--bounds``, stored so in the checkpoint) as ``{name: (lo, hi)}``."""
    out: dict[str, tuple[float, float]] = {}
    for item in items:
        try:
            name, rng = item.split('=', 1)
            lo_s, hi_s = rng.split(':', 1)
            lo, hi = float(lo_s), float(hi_s)
        except ValueError as err:
            msg = f'--bounds item {item!r} is not NAME=LO:HI'
            raise TunerError(msg) from err
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            msg = f'--bounds item {item!r} needs finite LO < HI'
            raise TunerError(msg)
        out[name.strip()] = (lo, hi)
    return out


#: The settings of a run (stored in the checkpoint, so ``--resume`` reuses them), named as the
#: ``tune_offline`` options.
RUN_KEYS = ('controller_type', 'mode', 'method', 'population', 'iterations', 'alpha', 'beta',
            'acceptance', 'seed', 'step', 't_end', 'bounds', 'vars', 'base_params',
            'ise_only', 'w_overshoot', 'overshoot_allow', 'w_saturation', 'w_sse',
            'warm_start', 'trust_region', 'trust_widen', 'margins', 'noisy_episodes',
            'reevaluate')


class OfflineSetup:
    """Everything a run needs, derived from the settings.

    Parameters
    ----------
    s : dict
        The run's settings (:data:`RUN_KEYS`; those added later may be absent, as in an older
        checkpoint).
    base_params : dict or None
        Controller parameters to start from (``--base-params``, else the warm-start file's).
    warm_params : dict or None
        The warm-start file's parameters (``--warm-start``): its values of the tuned variables
        are the incumbent (:attr:`incumbent`).
    """

    def __init__(self, s: dict[str, Any], base_params: dict[str, Any] | None,
                 warm_params: dict[str, Any] | None = None) -> None:

        try:
            self.method = check_method(s.get('method', 'ca'))  # checkpoints before methods: ca
        except TunerError as err:
            msg = f'--method: {err}'
            raise TunerError(msg) from err
        for k, lo in (('population', 2), ('iterations', 1)):
            if s[k] < lo:
                msg = f'--{k} must be at least {lo}, got {s[k]!r}'
                raise TunerError(msg)
        if not (math.isfinite(s['step']) and s['step'] != 0.0 and abs(s['step']) <= 0.4):
            msg = f'--step must be a nonzero size within +-0.4 m, got {s["step"]!r}'
            raise TunerError(msg)
        if not (math.isfinite(s['t_end']) and 0.01 <= s['t_end'] <= 60.0):
            msg = f'--t-end must be within [0.01, 60] s, got {s["t_end"]!r}'
            raise TunerError(msg)
        names = [v.strip() for v in s['vars'].split(',') if v.strip()]
        if not names:
            msg = f'--vars {s["vars"]!r} names no variable'
            raise TunerError(msg)
        params = dict(base_params or {})
        if s['controller_type'] is not None:
            params['controller_type'] = s['controller_type']
        try:
            self.base = ControllerConfig.from_params(params)
        except FuzzyError as err:
            msg = f'bad base parameters: {err}'
            raise TunerError(msg) from err
        # variable sets (it2_shapes, shapes, ...) expanded for the base's type; the variables
        # checked against it (no e_fou for t1)
        names = expand_variables(names, self.base.controller_type)
        VariableMap(names, self.base.controller_type)
        self.space = offline_space(names, parse_bounds(s['bounds']),
                                   controller_type=self.base.controller_type)
        if s['ise_only']:
            weights = CostWeights.ise_only()
        else:
            weights = CostWeights(overshoot=s['w_overshoot'],
                                  overshoot_allow=s['overshoot_allow'],
                                  saturation=s['w_saturation'], sse=s['w_sse'])
        self.profile = Profile.step(s['step'])
        limits = MarginLimits() if s.get('margins') else None
        # --noisy-episodes: rig-like noise drawn per evaluation, seeded by --seed
        self.noise = EpisodeNoise(seed=int(s['seed'])) if s.get('noisy_episodes') else None
        self.cost: BatchCost = make_cost(self.space, self.base, profile=self.profile,
                                         t_end_s=s['t_end'], mode=s['mode'], weights=weights,
                                         margin_limits=limits, noise=self.noise)
        self.nominal_cost: BatchCost | None = None
        if s['mode'] != 'nominal':
            self.nominal_cost = make_cost(self.space, self.base, profile=self.profile,
                                          t_end_s=s['t_end'], mode='nominal', weights=weights,
                                          margin_limits=limits)
        # A cold start begins at the base gains (the CA's and DE's first individual, the first
        # candidate of random and bo, the CMA-ES mean), clipped into the box; a warm start at
        # the incumbent, inside its trust region.
        self.incumbent: NDArray[np.float64] | None = None
        self.trust: dict[str, float] = {}
        warm = s.get('warm_start')
        if warm is not None:
            assert warm_params is not None, 'a warm start needs the file it names'
            self.incumbent = warm_start_point(warm_params, self.space, str(warm))
            radius, widen = s.get('trust_region'), s.get('trust_widen')
            self.trust = {'radius': DEFAULT_RADIUS if radius is None else float(radius),
                          'widen': DEFAULT_WIDEN if widen is None else float(widen)}
        elif s.get('trust_region') is not None or s.get('trust_widen') is not None:
            msg = '--trust-region and --trust-widen need --warm-start'
            raise TunerError(msg)
        if self.incumbent is not None:
            self.x_base = self.incumbent
        else:
            try:
                x_base = VariableMap(self.space.names).values(self.base.to_params())
            except TunerError as err:
                msg = f'the base parameters cannot start the run: {err}'
                raise TunerError(msg) from err
            self.x_base = self.space.clip(np.asarray(x_base, dtype=float))
        self.reevaluate = int(s.get('reevaluate') or 0)
        if self.reevaluate < 0:
            msg = f'--reevaluate must be >= 0, got {self.reevaluate!r}'
            raise TunerError(msg)
        self.population = int(s['population'])
        self.solver_kw: dict[str, Any] = dict(population=s['population'],
                                              iterations=s['iterations'])
        if self.method == 'ca':
            self.solver_kw.update(alpha=s['alpha'], beta=s['beta'], acceptance=s['acceptance'])


def run_offline(out: Path, settings: dict[str, Any] | None, *, resume: bool = False,
                base_params_file: str | None = None, baselines: bool = False,
                plots: bool = True, progress: bool = True, stop_after: int | None = None,
                dask: str | None = None, dask_workers: int | None = None) -> int:
    """The ``tune_offline`` run: generations of the method with a checkpoint each, then the
    outputs.

    Parameters
    ----------
    out : Path
        Output folder (``checkpoint.json``, ``tuning.json``, ``controller.yaml``, PNG plots).
    settings : dict or None
        The run's settings (keys :data:`RUN_KEYS`, as the command line spells them); ignored
        with ``resume``, which takes them from the checkpoint.
    resume : bool
        Continue from ``out/checkpoint.json``.
    base_params_file : str, optional
        Controller parameter file to start from (not with ``resume``); with a warm start and
        no such file, the warm-start file is the base.
    baselines, plots, progress : bool
        Also run random search and DE; write the PNG plots; show a progress bar on stderr.
    stop_after : int, optional
        Stop after this many generations of this call, keeping the checkpoint.
    dask : str, optional
        Evaluate the populations on a Dask cluster (:mod:`ca_tuner.scoring.distributed`):
        ``'local'`` (a LocalCluster of ``dask_workers`` processes) or a scheduler address;
        default None: in this process. The results are the same, bit for bit; not part of the
        settings, so a resumed run may choose again.
    dask_workers : int, optional
        Workers of ``dask='local'`` (default: every local core).

    Returns
    -------
    int
        The exit code (0). Bad settings or an unreadable checkpoint raise :class:`TunerError`.
    """
    t_start = time.perf_counter()
    _check_dask(dask, dask_workers)
    ckpt_path = out / CHECKPOINT_NAME
    generations: list[dict[str, Any]] = []
    wall_before = 0.0
    if resume:
        try:
            ckpt = json.loads(ckpt_path.read_text(encoding='utf-8'))
        except (OSError, ValueError) as err:
            msg = f'--resume: cannot read checkpoint {str(ckpt_path)!r}: {err}'
            raise TunerError(msg) from err
        if ckpt.get('version') != _CHECKPOINT_VERSION or 'settings' not in ckpt:
            msg = f'--resume: {str(ckpt_path)!r} is not a tune_offline checkpoint'
            raise TunerError(msg)
        settings = ckpt['settings']
        base_params = ckpt.get('base_params')
        warm_params = ckpt.get('warm_start_params')
        generations = list(ckpt.get('generations', []))
        wall_before = float(ckpt.get('ca_wall_s', 0.0))
    else:
        assert settings is not None, 'settings are needed unless resuming'
        base_params = load_params_yaml(base_params_file) if base_params_file else None
        warm_params = None
        if settings.get('warm_start') is not None:
            try:
                warm_params = load_params_yaml(settings['warm_start'])
            except TunerError as err:
                msg = f'--warm-start: {err}'
                raise TunerError(msg) from err
            if base_params is None:
                base_params = dict(warm_params)
    setup = OfflineSetup(settings, base_params, warm_params)
    if resume:  # the noise stream continues where the checkpoint left it
        setup.cost.noise_calls = int(ckpt.get('noise_calls', 0))
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        msg = f'cannot create --out {str(out)!r}: {err}'
        raise TunerError(msg) from err
    if resume:
        solver = solver_from_state(ckpt['ca'])
        if solver.space != setup.space:
            msg = '--resume: the checkpoint space does not match its settings'
            raise TunerError(msg)
    elif setup.incumbent is not None:
        solver = warm_start_solver(setup.method, setup.space, setup.incumbent,
                                   rng=settings['seed'], **setup.trust, **setup.solver_kw)
    else:
        solver = make_solver(setup.method, setup.space, rng=settings['seed'],
                             x0=setup.x_base[None, :], **setup.solver_kw)

    evaluator = _dask_evaluator(setup.cost, dask, dask_workers)
    batch: Callable[[NDArray[np.float64]], NDArray[np.float64]] = (
        setup.cost if evaluator is None else evaluator)
    # --reevaluate: the incumbent re-evaluated with every batch; its archive is checkpointed
    reeval = IncumbentReevaluation(batch, repeats=setup.reevaluate) \
        if setup.reevaluate else None
    if reeval is not None and resume:
        reeval.load_state(ckpt['reevaluation'])
    fun = batch if reeval is None else reeval
    try:
        max_batches = getattr(solver, 'max_batches', None)  # DE rounds its budget
        total = settings['iterations'] + 1 if max_batches is None else int(max_batches)
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=total, initial=len(generations), file=sys.stderr, unit='gen',
                       desc=f'{setup.method} {settings["mode"]}', leave=False, mininterval=0.5)
        t_ca = time.perf_counter()
        done_here = 0
        while not solver.done:
            x = solver.ask()
            solver.tell(x, fun(x))
            res = solver.result()
            generations.append({'nit': res.nit, 'nfev': res.nfev, 'best_cost': res.fun,
                                'wall_s': wall_before + time.perf_counter() - t_ca})
            ckpt = {'version': _CHECKPOINT_VERSION, 'settings': settings,
                    'base_params': base_params, 'warm_start_params': warm_params,
                    'generations': generations,
                    'ca_wall_s': wall_before + time.perf_counter() - t_ca,
                    'noise_calls': setup.cost.noise_calls, 'ca': solver.state_dict(),
                    'reevaluation': None if reeval is None else reeval.state_dict()}
            write_text_atomic(ckpt_path, json.dumps(_clean(ckpt)))
            done_here += 1
            if bar is not None:
                bar.update(1)
                bar.set_postfix(best=f'{res.fun:.4g}')
            if stop_after is not None and done_here >= stop_after and not solver.done:
                if bar is not None:
                    bar.close()
                print(f'tune_offline: stopped after {done_here} generation(s); continue with '
                      f'--resume --out {out}', file=sys.stderr)
                return 0
        if bar is not None:
            bar.close()
        ca_wall = wall_before + time.perf_counter() - t_ca
        result = solver.result() if reeval is None else reeval.result(solver.result())
        region = solver.region.state_dict() if isinstance(solver, TrustRegionSolver) else None
        _finish(out, settings, setup, result, generations, ca_wall, t_start,
                run_baselines=baselines, plots=plots, trust_region=region, fun=batch)
        return 0
    finally:
        if evaluator is not None:
            evaluator.close()


def _result_dict(res: TuneResult, wall_s: float) -> dict[str, Any]:
    return {'x': res.x_dict, 'fun': res.fun, 'nfev': res.nfev, 'nit': res.nit,
            'history': list(res.history), 'message': res.message, 'wall_s': wall_s}


def _check_dask(dask: str | None, workers: int | None) -> None:
    """The checks of ``--dask`` and ``--dask-workers`` (before any work)."""
    if dask is not None and (not isinstance(dask, str) or not dask.strip()):
        msg = f'--dask {dask!r} must be local or a scheduler address (tcp://host:8786)'
        raise TunerError(msg)
    if workers is not None:
        if dask != 'local':
            msg = f'--dask-workers {workers!r} needs --dask local'
            raise TunerError(msg)
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            msg = f'--dask-workers must be at least 1, got {workers!r}'
            raise TunerError(msg)


def _dask_evaluator(cost: BatchCost, dask: str | None,
                    workers: int | None) -> DaskEvaluator | None:
    """The evaluator of ``--dask`` (None without it); says where it evaluates on stderr."""
    if dask is None:
        return None
    address = None if dask == 'local' else dask
    try:
        evaluator = DaskEvaluator(cost, address, n_workers=workers)
    except TunerError as err:
        msg = f'--dask {dask}: {err}'
        raise TunerError(msg) from err
    slots = evaluator.cluster.n_slots
    print(f'tune_offline: evaluating on the Dask cluster at {evaluator.cluster.address} '
          f'({slots} worker thread{"s" if slots != 1 else ""})', file=sys.stderr)
    return evaluator


def _finish(out: Path, settings: dict[str, Any], setup: OfflineSetup, result: TuneResult,
            generations: list[dict[str, Any]], ca_wall: float, t_start: float, *,
            run_baselines: bool, plots: bool, trust_region: dict[str, Any] | None = None,
            fun: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None
            ) -> None:
    cost = setup.cost
    search = cost if fun is None else fun
    budget = int(result.nfev)
    baselines: dict[str, Any] = {}
    t_base = time.perf_counter()
    if run_baselines:
        seed = int(settings['seed'])
        t0 = time.perf_counter()
        rs = random_search(search, setup.space, budget, rng=seed + 1,
                           batch_size=settings['population'])
        baselines['random'] = _result_dict(rs, time.perf_counter() - t0)
        t0 = time.perf_counter()
        de = de_search(search, setup.space, budget, rng=seed + 2,
                       population=settings['population'])
        baselines['de'] = _result_dict(de, time.perf_counter() - t0)
    baselines_wall = time.perf_counter() - t_base

    # Final evaluation of the best and of the starting (base) gains, noise-free.
    ev = cost.without_noise().evaluate(np.vstack([result.x, setup.x_base]), keep_result=True)
    best_cfg = ev.configs[0]
    assert best_cfg is not None  # the best has a finite cost, so a valid config
    per_plant = {name: (m.to_dict() if m is not None else None)
                 for name, m in zip(cost.plant_names, ev.metrics[0])}
    if setup.nominal_cost is not None:
        ev_nom = setup.nominal_cost.evaluate(np.vstack([result.x, setup.x_base]),
                                             keep_result=True)
    else:
        ev_nom = ev
    m_nom = ev_nom.metrics[0][0]
    improvement = float(ev.cost[1] / ev.cost[0]) if ev.cost[0] > 0 else math.inf
    summary = {
        'settings': settings,
        'space': setup.space.to_list(),
        'weights': cost.weights.to_dict(),
        'profile': setup.profile.to_dict(),
        'plants': cost.plant_names,
        'base_config': setup.base.to_params(),
        'generations': generations,
        'method': setup.method,
        'noise': None if setup.noise is None else setup.noise.to_dict(),
        'best': {'x': result.x_dict, 'cost': result.fun, 'cost_noise_free': float(ev.cost[0]),
                 'nfev': result.nfev,
                 'nit': result.nit, 'message': result.message,
                 'config': best_cfg.to_params(),
                 'metrics_nominal': None if m_nom is None else m_nom.to_dict(),
                 'metrics_plants': per_plant if settings['mode'] != 'nominal' else None,
                 'worst_plant': cost.plant_names[int(np.argmax(ev.member_cost[0]))],
                 'failed_plants': int(ev.failed[0].sum())},
        'start': {'x': setup.space.to_dict(setup.x_base), 'cost': float(ev.cost[1]),
                  'metrics_nominal': (None if ev_nom.metrics[1][0] is None
                                      else ev_nom.metrics[1][0].to_dict())},
        'improvement_factor': improvement,
        'warm_start': None if setup.incumbent is None else {
            'file': settings.get('warm_start'), 'incumbent': setup.space.to_dict(setup.incumbent),
            'trust_region': trust_region},
        'baselines': baselines,
        'wall_s': {'ca': ca_wall, 'baselines': baselines_wall,
                   'total': time.perf_counter() - t_start,
                   'closed_loop_sim': cost.sim_wall_s, 'metrics': cost.metrics_wall_s},
    }
    write_text_atomic(out / 'tuning.json', json.dumps(_clean(summary), indent=1))
    gains = ', '.join(f'{k}={v:.6g}' for k, v in result.x_dict.items())
    write_params_yaml(out / 'controller.yaml', best_cfg,
                      comment=(f'tune_offline: {settings["mode"]} cost {result.fun:.6g} '
                               f'({result.nfev} evaluations), {gains}\n'
                               'usage: ros2 run it2flc_controller controller --ros-args '
                               f'--params-file {out / "controller.yaml"}'))
    if plots:
        plot_run(out, generations, baselines, ev, ev_nom, setup)
    noisy = '' if setup.noise is None else f' (noisy; noise-free {ev.cost[0]:.6g})'
    print(f'tune_offline: {setup.method} {settings["mode"]} cost {result.fun:.6g}{noisy} '
          f'(start {ev.cost[1]:.6g}, '
          f'x{improvement:.3g}) {gains}; wrote {out}', file=sys.stderr)


