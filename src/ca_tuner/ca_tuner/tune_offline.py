"""``tune_offline``: tune the controller gains against the plant core, without ROS.

The cultural algorithm (:class:`ca_tuner.ca.CulturalAlgorithm`, ask/tell) proposes a population
per generation; :func:`ca_tuner.cost.make_cost` scores it in one batched closed-loop run
(population x plants). After every generation the solver's ``state_dict`` is written atomically
to ``OUT/checkpoint.json`` (with the run's settings), so ``--resume`` continues to exactly the
result of an uninterrupted run. At the end it writes ``controller.yaml`` (ROS parameters for the
``controller`` node, key ``/**`` so that it applies under any namespace), ``tuning.json`` and
PNG plots. Exit codes: 0 success, 2 bad arguments (a one-line message, no traceback).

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
* ``Ki`` in [0, 200] 1/(m s) (pid only), linear.

The defaults ``kp = 5``, ``kd = 0.1``, ``ka = 12`` sit well inside, on a log scale. The gains
trade off along a ridge (``Ka Kp`` sets the small-signal gain), which a log scale makes
straight; a random scan of 2000 candidates on the nominal plant put every good candidate
inside these boxes, away from the edges except ``Ka`` with pressure feedback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ca_tuner.ca import CulturalAlgorithm, TuneResult, de_search, random_search
from ca_tuner.closed_loop import Profile
from ca_tuner.cost import MODES, BatchCost, CostWeights, make_cost, resolve_variable
from ca_tuner.errors import TunerError
from ca_tuner.jsonio import json_safe, write_text_atomic
from ca_tuner.space import SearchSpace, Variable
from it2flc_controller.controller import PARAM_RANGES, ControllerConfig
from it2flc_controller.errors import FuzzyError

__all__ = ['CHECKPOINT_NAME', 'DEFAULT_BOUNDS', 'build_parser', 'load_params_yaml', 'main',
           'offline_space', 'write_params_yaml']

#: ``name: (lower, upper, log)`` default search bounds (module docstring); units of the
#: ControllerConfig field.
DEFAULT_BOUNDS: dict[str, tuple[float, float, bool]] = {
    'kp': (0.5, 50.0, True),
    'kd': (1.0e-3, 2.0, True),
    'ka': (1.0, 100.0, True),
    'k_pf': (0.0, 0.1, False),
    'ki': (0.0, 200.0, False),
}

CHECKPOINT_NAME = 'checkpoint.json'
_CHECKPOINT_VERSION = 1


class _ArgError(Exception):
    """Bad command line (exit code 2)."""


# ------------------------------------------------------------------------------- helpers
def offline_space(names: Sequence[str],
                  bounds: dict[str, tuple[float, float]] | None = None) -> SearchSpace:
    """The search space of ``names`` with :data:`DEFAULT_BOUNDS` and overrides ``bounds``.

    Parameters
    ----------
    names : sequence of str
        Decision variables (ControllerConfig fields, case-insensitive, see
        :func:`ca_tuner.cost.resolve_variable`), kept as spelled.
    bounds : dict, optional
        ``name: (lower, upper)`` overrides (keys as spelled in ``names``, case-insensitive).
        A variable without a default needs one. Log scale is kept where the default has it
        and the lower bound is positive.
    """
    overrides = {k.lower(): v for k, v in (bounds or {}).items()}
    unknown = sorted(set(overrides) - {n.lower() for n in names})
    if unknown:
        msg = f'bounds given for {unknown!r}, which are not decision variables {list(names)!r}'
        raise TunerError(msg)
    out = []
    for name in names:
        field_name, _ = resolve_variable(name)
        default = DEFAULT_BOUNDS.get(field_name)
        if name.lower() in overrides:
            lo, hi = overrides[name.lower()]
            log = bool(default[2]) if default is not None else False
            log = log and lo > 0.0
        elif default is not None:
            lo, hi, log = default
        else:
            msg = f'no default bounds for {name!r}: give them with --bounds {name}=LO:HI'
            raise TunerError(msg)
        rng = PARAM_RANGES[field_name]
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
    import yaml

    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f)
    except (OSError, yaml.YAMLError) as err:
        msg = f'cannot read parameter file {str(path)!r}: {err}'
        raise TunerError(msg) from err
    if not isinstance(data, dict):
        msg = f'parameter file {str(path)!r} does not hold a mapping'
        raise TunerError(msg)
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


def _parse_bounds(items: Sequence[str]) -> dict[str, tuple[float, float]]:
    out: dict[str, tuple[float, float]] = {}
    for item in items:
        try:
            name, rng = item.split('=', 1)
            lo_s, hi_s = rng.split(':', 1)
            lo, hi = float(lo_s), float(hi_s)
        except ValueError as err:
            msg = f'--bounds item {item!r} is not NAME=LO:HI'
            raise _ArgError(msg) from err
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            msg = f'--bounds item {item!r} needs finite LO < HI'
            raise _ArgError(msg)
        out[name.strip()] = (lo, hi)
    return out


# -------------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    """The command-line parser of ``tune_offline``."""
    p = argparse.ArgumentParser(
        prog='tune_offline',
        description='Tune the IT2-FLC (or t1 / pid baseline) gains offline with the cultural '
                    'algorithm against the plant core (batched closed loop, no ROS).')
    p.add_argument('--out', default='out/tune', help='output folder (default: %(default)s)')
    p.add_argument('--controller-type', choices=('it2', 't1', 'pid'), default=None,
                   help='controller type (default: the base params, else it2)')
    p.add_argument('--mode', choices=MODES, default='nominal',
                   help='nominal plant, or worst / mean over the 32 Table 1 corners')
    p.add_argument('--population', type=int, default=20, help='CA population (Table 3: 20)')
    p.add_argument('--iterations', type=int, default=50, help='CA generations (Table 3: 50)')
    p.add_argument('--alpha', type=float, default=0.3, help='CA step scale (Table 3: 0.3)')
    p.add_argument('--beta', type=float, default=0.5,
                   help='CA probability of situational influence (Table 3: 0.5)')
    p.add_argument('--acceptance', type=float, default=0.35,
                   help='CA accepted fraction (Table 3: 0.35)')
    p.add_argument('--seed', type=int, default=0, help='random seed (default: %(default)s)')
    p.add_argument('--step', type=float, default=0.1, help='step size [m] (default 0.1)')
    p.add_argument('--t-end', type=float, default=3.0, help='run length [s] (default 3)')
    p.add_argument('--bounds', nargs='+', action='extend', default=[], metavar='NAME=LO:HI',
                   help='override search bounds, e.g. Kp=1:20 Ka=2:50')
    p.add_argument('--vars', default='Kp,Kd,Ka',
                   help='decision variables, comma separated (default: %(default)s; e.g. '
                        'Kp,Kd,Ka,k_pf or e_sigma_upper[1])')
    p.add_argument('--base-params', default=None, metavar='YAML',
                   help='controller parameter file to start from (ROS 2 params YAML)')
    p.add_argument('--baselines', action='store_true',
                   help='also run random search and scipy DE with the same evaluation budget')
    p.add_argument('--resume', action='store_true',
                   help='continue from OUT/checkpoint.json (its settings are used)')
    p.add_argument('--no-plots', action='store_true', help='skip the PNG plots')
    p.add_argument('--ise-only', action='store_true',
                   help="the paper's plain ISE (eq 20): no overshoot / saturation / sse "
                        'penalties (failures still capped)')
    w = CostWeights()
    p.add_argument('--w-overshoot', type=float, default=w.overshoot,
                   help='overshoot penalty weight [s] (default %(default)s)')
    p.add_argument('--overshoot-allow', type=float, default=w.overshoot_allow,
                   help='overshoot allowance [fraction] (default %(default)s)')
    p.add_argument('--w-saturation', type=float, default=w.saturation,
                   help='saturation share penalty weight [s] (default %(default)s)')
    p.add_argument('--w-sse', type=float, default=w.sse,
                   help='steady-state error penalty weight [s] (default %(default)s)')
    p.add_argument('--stop-after', type=int, default=None, metavar='N',
                   help='stop after N generations in this invocation, keep the checkpoint '
                        '(continue with --resume)')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    return p


_RUN_KEYS = ('controller_type', 'mode', 'population', 'iterations', 'alpha', 'beta',
             'acceptance', 'seed', 'step', 't_end', 'bounds', 'vars', 'base_params',
             'ise_only', 'w_overshoot', 'overshoot_allow', 'w_saturation', 'w_sse')


def _settings(ns: argparse.Namespace) -> dict[str, Any]:
    return {k: getattr(ns, k) for k in _RUN_KEYS}


class _Setup:
    """Everything a run needs, derived from the settings."""

    def __init__(self, s: dict[str, Any], base_params: dict[str, Any] | None) -> None:
        for k, lo in (('population', 2), ('iterations', 1)):
            if s[k] < lo:
                msg = f'--{k} must be at least {lo}, got {s[k]!r}'
                raise _ArgError(msg)
        if not (math.isfinite(s['step']) and s['step'] != 0.0 and abs(s['step']) <= 0.4):
            msg = f'--step must be a nonzero size within +-0.4 m, got {s["step"]!r}'
            raise _ArgError(msg)
        if not (math.isfinite(s['t_end']) and 0.01 <= s['t_end'] <= 60.0):
            msg = f'--t-end must be within [0.01, 60] s, got {s["t_end"]!r}'
            raise _ArgError(msg)
        names = [v.strip() for v in s['vars'].split(',') if v.strip()]
        if not names:
            msg = f'--vars {s["vars"]!r} names no variable'
            raise _ArgError(msg)
        params = dict(base_params or {})
        if s['controller_type'] is not None:
            params['controller_type'] = s['controller_type']
        try:
            self.base = ControllerConfig.from_params(params)
        except FuzzyError as err:
            msg = f'bad base parameters: {err}'
            raise _ArgError(msg) from err
        self.space = offline_space(names, _parse_bounds(s['bounds']))
        if s['ise_only']:
            weights = CostWeights.ise_only()
        else:
            weights = CostWeights(overshoot=s['w_overshoot'],
                                  overshoot_allow=s['overshoot_allow'],
                                  saturation=s['w_saturation'], sse=s['w_sse'])
        self.profile = Profile.step(s['step'])
        self.cost: BatchCost = make_cost(self.space, self.base, profile=self.profile,
                                         t_end_s=s['t_end'], mode=s['mode'], weights=weights)
        self.nominal_cost: BatchCost | None = None
        if s['mode'] != 'nominal':
            self.nominal_cost = make_cost(self.space, self.base, profile=self.profile,
                                          t_end_s=s['t_end'], mode='nominal', weights=weights)
        # The CA starts from the base gains (first individual), clipped into the box.
        x_base = [self._base_value(n) for n in self.space.names]
        self.x_base = self.space.clip(np.asarray(x_base, dtype=float))
        self.ca_kw = dict(population=s['population'], iterations=s['iterations'],
                          alpha=s['alpha'], beta=s['beta'], acceptance=s['acceptance'])

    def _base_value(self, name: str) -> float:
        field_name, idx = resolve_variable(name)
        v = getattr(self.base, field_name)
        return float(v[0] if idx is None and isinstance(v, tuple)
                     else (v[idx] if idx is not None else v))


# ---------------------------------------------------------------------------------- main
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``tune_offline`` (see ``tune_offline --help``); returns the exit code."""
    parser = build_parser()
    try:
        ns = parser.parse_args(argv)
    except SystemExit as err:  # argparse: 2 on bad arguments, 0 for --help
        return int(err.code or 0)
    try:
        return _run(ns)
    except (_ArgError, TunerError) as err:
        print(f'tune_offline: error: {err}', file=sys.stderr)
        return 2


def _run(ns: argparse.Namespace) -> int:
    t_start = time.perf_counter()
    out = Path(ns.out)
    ckpt_path = out / CHECKPOINT_NAME
    generations: list[dict[str, Any]] = []
    wall_before = 0.0
    if ns.resume:
        try:
            ckpt = json.loads(ckpt_path.read_text(encoding='utf-8'))
        except (OSError, ValueError) as err:
            msg = f'--resume: cannot read checkpoint {str(ckpt_path)!r}: {err}'
            raise _ArgError(msg) from err
        if ckpt.get('version') != _CHECKPOINT_VERSION or 'settings' not in ckpt:
            msg = f'--resume: {str(ckpt_path)!r} is not a tune_offline checkpoint'
            raise _ArgError(msg)
        settings = ckpt['settings']
        base_params = ckpt.get('base_params')
        generations = list(ckpt.get('generations', []))
        wall_before = float(ckpt.get('ca_wall_s', 0.0))
    else:
        settings = _settings(ns)
        base_params = load_params_yaml(ns.base_params) if ns.base_params else None
    setup = _Setup(settings, base_params)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        msg = f'cannot create --out {str(out)!r}: {err}'
        raise _ArgError(msg) from err
    if ns.resume:
        solver = CulturalAlgorithm.from_state(ckpt['ca'])
        if solver.space != setup.space:
            msg = '--resume: the checkpoint space does not match its settings'
            raise _ArgError(msg)
    else:
        solver = CulturalAlgorithm(setup.space, rng=settings['seed'], x0=setup.x_base[None, :],
                                   **setup.ca_kw)

    total = settings['iterations'] + 1
    bar = None
    if not ns.no_progress:
        from tqdm import tqdm
        bar = tqdm(total=total, initial=len(generations), file=sys.stderr, unit='gen',
                   desc=f'CA {settings["mode"]}', leave=False, mininterval=0.5)
    t_ca = time.perf_counter()
    done_here = 0
    while not solver.done:
        x = solver.ask()
        solver.tell(x, setup.cost(x))
        res = solver.result()
        generations.append({'nit': res.nit, 'nfev': res.nfev, 'best_cost': res.fun,
                            'wall_s': wall_before + time.perf_counter() - t_ca})
        ckpt = {'version': _CHECKPOINT_VERSION, 'settings': settings,
                'base_params': base_params, 'generations': generations,
                'ca_wall_s': wall_before + time.perf_counter() - t_ca,
                'ca': solver.state_dict()}
        write_text_atomic(ckpt_path, json.dumps(_clean(ckpt)))
        done_here += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix(best=f'{res.fun:.4g}')
        if ns.stop_after is not None and done_here >= ns.stop_after and not solver.done:
            if bar is not None:
                bar.close()
            print(f'tune_offline: stopped after {done_here} generation(s); continue with '
                  f'--resume --out {out}', file=sys.stderr)
            return 0
    if bar is not None:
        bar.close()
    ca_wall = wall_before + time.perf_counter() - t_ca
    result = solver.result()
    _finish(ns, out, settings, setup, result, generations, ca_wall, t_start)
    return 0


def _result_dict(res: TuneResult, wall_s: float) -> dict[str, Any]:
    return {'x': res.x_dict, 'fun': res.fun, 'nfev': res.nfev, 'nit': res.nit,
            'history': list(res.history), 'message': res.message, 'wall_s': wall_s}


def _finish(ns: argparse.Namespace, out: Path, settings: dict[str, Any], setup: _Setup,
            result: TuneResult, generations: list[dict[str, Any]], ca_wall: float,
            t_start: float) -> None:
    cost = setup.cost
    budget = int(result.nfev)
    baselines: dict[str, Any] = {}
    t_base = time.perf_counter()
    if ns.baselines:
        seed = int(settings['seed'])
        t0 = time.perf_counter()
        rs = random_search(cost, setup.space, budget, rng=seed + 1,
                           batch_size=settings['population'])
        baselines['random'] = _result_dict(rs, time.perf_counter() - t0)
        t0 = time.perf_counter()
        de = de_search(cost, setup.space, budget, rng=seed + 2,
                       population=settings['population'])
        baselines['de'] = _result_dict(de, time.perf_counter() - t0)
    baselines_wall = time.perf_counter() - t_base

    # Final evaluation of the best and of the starting (base) gains.
    ev = cost.evaluate(np.vstack([result.x, setup.x_base]), keep_result=True)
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
        'best': {'x': result.x_dict, 'cost': result.fun, 'nfev': result.nfev,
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
    if not ns.no_plots:
        _plots(out, generations, baselines, ev, ev_nom, setup)
    print(f'tune_offline: {settings["mode"]} cost {result.fun:.6g} (start {ev.cost[1]:.6g}, '
          f'x{improvement:.3g}) {gains}; wrote {out}', file=sys.stderr)


def _plots(out: Path, generations: list[dict[str, Any]], baselines: dict[str, Any],
           ev: Any, ev_nom: Any, setup: _Setup) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot([g['nit'] for g in generations], [g['best_cost'] for g in generations], 'o-',
            ms=3, label='cultural algorithm')
    p = setup.ca_kw['population']
    for key, label in (('de', 'differential evolution (scipy)'), ('random', 'random search')):
        if key in baselines:
            h = baselines[key]['history']
            nfev = np.linspace(0, baselines[key]['nfev'], len(h) + 1)[1:]
            ax.plot(nfev / p - 1, h, '.-', ms=2, label=label)
    ax.set_yscale('log')
    ax.set_xlabel(f'iteration (evaluations / {p} - 1)')
    ax.set_ylabel(f'best cost J ({setup.cost.mode}) [m$^2$ s]')
    ax.set_title('Convergence (cf. paper Fig. 7)')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / 'convergence.png', dpi=110)
    plt.close(fig)

    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6))
    r = ev_nom.result
    t = r.t_s
    if ev.result is not None and len(setup.cost.plants) > 1:
        rr = ev.result
        n_pl = len(setup.cost.plants)
        for j in range(n_pl):
            a1.plot(t, (rr.position_m[:, j] - rr.initial_position_m[j]) * 1e3, color='0.75',
                    lw=0.6, label='best, Table 1 corners' if j == 0 else None)
    b = 0
    a1.plot(t, (r.setpoint_m[:, b] - r.initial_position_m[b]) * 1e3, 'k--', lw=1,
            label='setpoint')
    a1.plot(t, (r.position_m[:, 1] - r.initial_position_m[1]) * 1e3, color='tab:orange',
            lw=1, label='start gains')
    a1.plot(t, (r.position_m[:, b] - r.initial_position_m[b]) * 1e3, color='tab:blue',
            lw=1.5, label='tuned (nominal)')
    a1.set_ylabel('position - x0 [mm]')
    a1.grid(True, alpha=0.3)
    a1.legend(fontsize=8)
    a2.plot(t, r.command_v[:, 1], color='tab:orange', lw=0.8, label='start gains')
    a2.plot(t, r.command_v[:, b], color='tab:blue', lw=1.0, label='tuned')
    a2.set_ylabel('valve command [V]')
    a2.set_xlabel('time [s]')
    a2.grid(True, alpha=0.3)
    a2.legend(fontsize=8)
    t_show = min(float(t[-1]), 1.0)
    a2.set_xlim(0.0, t_show)
    fig.suptitle('Step response and control action of the best')
    fig.tight_layout()
    fig.savefig(out / 'step_response.png', dpi=110)
    plt.close(fig)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
