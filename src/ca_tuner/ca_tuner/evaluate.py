"""``evaluate``: the paper's experiments (section 3, Figs 6-13, Table 5) on our plant, one report.

``evaluate --out DIR [--quick] [--seed N] [--from-tuning DIR ...]`` runs on the nonlinear plant
core (no ROS) and writes ``DIR/report.md`` (with PNG figures), ``DIR/report.json`` (every
number, stable keys, units in the key names) and the recorded traces ``DIR/data/*.npz`` from
which the report's figures and step metrics were computed.

Sections (issue 6, "The report"):

1. open loop (paper Fig 6): voltage step and pulse without a controller;
2. tuning (Fig 7, Table 4): the IT2-FLC, the T1-FLC and a PID, each in the paper's structure
   (``k_pf = 0``) and with pressure feedback (``k_pf`` a decision variable), each tuned by the
   cultural algorithm on the same cost, on the nominal plant and robustly (worst over Table 1
   corners); the robust ones are the report's primary controllers;
3. step responses 0.1 m (and 0.05, 0.2 m) from mid-stroke: position and control action;
4. tracking of an S-curve and a sine: RMS and peak error;
5. load-force step (15 % of the static force range ``A (Ps - Patm)``): recovery time and
   residual error;
6. parameter variation: all 32 corners and seeded random samples, spread of every metric;
7. Table 5 side by side with the paper's published figures;
8. the physical limit: minimum-time zero-overshoot bang-bang move of the same step;
9. linear analysis: poles, gain and phase margins of the linearized loops.

Every number in the report comes from the run that writes it; the targets of issue 6 are
judged from the measured figures (section "Targets").
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import optimize as sopt

from ca_tuner.ca import CulturalAlgorithm
from ca_tuner.closed_loop import ClosedLoopResult, Profile, simulate_closed_loop
from ca_tuner.cost import CostWeights, make_cost, trajectory_cost
from ca_tuner.errors import TunerError
from ca_tuner.jsonio import json_safe
from ca_tuner.metrics import StepMetrics, step_metrics, tracking_metrics
from ca_tuner.tune_offline import offline_space, write_params_yaml
from it2flc_controller.controller import ControllerConfig
from it2flc_controller.surface import control_surface
from pneu_plant_sim.integrate import Disturbance, simulate
from pneu_plant_sim.linear import margins, operating_point, plant_tf, poles, spring_mode
from pneu_plant_sim.model import V, X
from pneu_plant_sim.params import PlantParams, corners, sample

__all__ = ['CONTROLLER_TYPES', 'PAPER_TABLE5', 'STRUCTURES', 'Budget', 'bang_bang_limit',
           'build_parser', 'disturbance_recovery', 'linearize_controller', 'loop_tf', 'main']

Array = NDArray[np.float64]

REPORT_VERSION = 1
CONTROLLER_TYPES = ('it2', 't1', 'pid')
#: ``'paper'``: PD-like, no pressure feedback (k_pf = 0); ``'pf'``: k_pf tuned as well.
STRUCTURES = ('paper', 'pf')
TUNING_MODES = ('nominal', 'worst')
PRIMARY_MODE = 'worst'
PRIMARY = 'it2_pf_worst'
STEP_SIZES_M = (0.05, 0.1, 0.2)
DISTURBANCE_FRACTION = 0.15
#: Switching-time counts of the bang-bang searches (section 8).
BB_SWITCHES = (2, 3, 4)

#: Paper Table 5 as published (the IT1-FLC rise time and the QFT overshoot are not given).
PAPER_TABLE5: dict[str, dict[str, Any]] = {
    'it2_flc': {'rise_time_s': 0.471, 'settling_time_s_below': 0.8, 'overshoot': 'none'},
    'it1_flc': {'rise_time_s': None, 'settling_time_s_below': 1.0, 'overshoot': 'some'},
    'qft': {'rise_time_s_range': [0.611, 1.46], 'settling_time_s_range': [1.06, 2.0],
            'overshoot': None},
}

LABELS = {'it2': 'IT2-FLC', 't1': 'T1-FLC', 'pid': 'PID'}
STRUCT_LABELS = {'paper': 'paper (k_pf = 0)', 'pf': 'pressure feedback'}
COLORS = {'it2': 'tab:blue', 't1': 'tab:orange', 'pid': 'tab:green'}


class _ArgError(Exception):
    """Bad command line (exit code 2)."""


# ------------------------------------------------------------------------------- budgets
@dataclass(frozen=True)
class Budget:
    """Run sizes of one evaluation (``--quick`` or full).

    Attributes
    ----------
    population, iterations : int
        Cultural algorithm population and generations per tuning.
    tune_t_end_s : float
        Length of a tuning episode [s] (0.1 m step at t = 0).
    robust_corners : int
        Table 1 corners in the robust (worst-case) tuning cost (32 = all; fewer: every
        ``32 // n``-th corner).
    step_t_end_s, scurve_t_end_s, sine_t_end_s : float
        Lengths of the step, S-curve and sine runs [s].
    dist_time_s, dist_t_end_s : float
        Load-step time and run length of the disturbance test [s].
    n_samples : int
        Random Table 1 parameter sets (besides the 32 corners) in section 6.
    bb_maxiter, bb_horizon_s : int, float
        Differential-evolution generations and simulated horizon [s] of the bang-bang search.
    """

    population: int
    iterations: int
    tune_t_end_s: float
    robust_corners: int
    step_t_end_s: float
    scurve_t_end_s: float
    sine_t_end_s: float
    dist_time_s: float
    dist_t_end_s: float
    n_samples: int
    bb_maxiter: int
    bb_horizon_s: float

    @classmethod
    def full(cls) -> Budget:
        """Paper-sized CA (Table 3: 20 x 50), robust over all 32 corners, load step at 7 s."""
        return cls(population=20, iterations=50, tune_t_end_s=1.5, robust_corners=32,
                   step_t_end_s=3.0, scurve_t_end_s=1.5, sine_t_end_s=3.0, dist_time_s=7.0,
                   dist_t_end_s=8.0, n_samples=32, bb_maxiter=150, bb_horizon_s=0.4)

    @classmethod
    def quick(cls) -> Budget:
        """Smoke-test sizes (< 60 s): 8 x 5 CA, 4 corners, 1 s runs, load step at 0.6 s."""
        return cls(population=8, iterations=5, tune_t_end_s=1.0, robust_corners=4,
                   step_t_end_s=1.0, scurve_t_end_s=1.0, sine_t_end_s=1.0, dist_time_s=0.6,
                   dist_t_end_s=1.0, n_samples=4, bb_maxiter=30, bb_horizon_s=0.3)

    def to_dict(self) -> dict[str, Any]:
        """The budget as a dict (JSON)."""
        return dict(self.__dict__)


def cost_weights() -> CostWeights:
    """The one cost of every tuning and of the cost columns of the report.

    The tuner's :class:`~ca_tuner.cost.CostWeights` defaults (overshoot weight 0.2 s,
    saturation 0.02 s, steady-state error 1 s) with the overshoot allowance set to 0 instead of
    2 %: the paper's Table 5 claims no overshoot for its IT2-FLC, so the tuner is asked for the
    same on every controller.
    """
    return CostWeights(overshoot_allow=0.0)


# ------------------------------------------------------------------------------- helpers
def _clean(obj: Any) -> Any:
    """JSON-safe copy: NaN -> None, +-inf -> 'inf' / '-inf', numpy -> plain."""
    return json_safe(obj)


def _num(v: Any) -> float:
    """Read back a number written by :func:`_clean` (None -> NaN, 'inf' -> inf)."""
    if v is None:
        return math.nan
    return float(v)


def _fmt(v: Any, digits: int = 3, scale: float = 1.0) -> str:
    """A number for the Markdown tables."""
    if v is None:
        return 'n/a'
    x = float(v)
    if math.isnan(x):
        return 'n/a'
    if math.isinf(x):
        return 'inf' if x > 0 else '-inf'
    x *= scale
    if x == 0.0:
        return '0'
    if abs(x) >= 1e4 or abs(x) < 1e-3:
        return f'{x:.{digits - 1}e}'
    return f'{x:.{digits}g}'


def _key(ctype: str, structure: str, mode: str) -> str:
    return f'{ctype}_{structure}_{mode}'


def _label(key: str) -> str:
    ctype, structure, mode = key.split('_')
    return f'{LABELS[ctype]}, {STRUCT_LABELS[structure]}, tuned {mode}'


def _short(key: str) -> str:
    ctype, structure, _ = key.split('_')
    return f'{LABELS[ctype]} {"+PF" if structure == "pf" else "(paper)"}'


def _variables(ctype: str, structure: str) -> list[str]:
    names = ['Kp', 'Kd', 'Ka']
    if ctype == 'pid':
        names.append('Ki')
    if structure == 'pf':
        names.append('k_pf')
    return names


def _robust_plants(n: int) -> list[tuple[str, PlantParams]]:
    allc = corners()
    if n >= len(allc):
        return allc
    stride = max(1, len(allc) // max(1, n))
    return allc[::stride][:n]


def _metrics_of(res: ClosedLoopResult, b: int, step_time: float | None = None) -> StepMetrics:
    return step_metrics(res.t_s, res.setpoint_m[:, b], res.position_m[:, b], res.command_v[:, b],
                        saturated=res.saturated[:, b], step_time=step_time)


def _member_cost(res: ClosedLoopResult, b: int, m: StepMetrics, weights: CostWeights) -> float:
    y = res.position_m[:, b]
    u = res.command_v[:, b]
    finite = bool(np.all(np.isfinite(y)) and np.all(np.isfinite(u)))
    c, _ = trajectory_cost(m, weights, run_s=float(res.t_s[-1] - res.t_s[0]),
                           hit_stop=bool(res.hit_stop[b]), finite=finite)
    return c


def _run(configs: dict[str, ControllerConfig], plants: Sequence[PlantParams], profile: Profile,
         t_end_s: float, disturbance: Disturbance | None = None, record: str = 'full'
         ) -> tuple[ClosedLoopResult, list[str], int]:
    """Every config on every plant in one batch; member ``i P + j``. Returns (result, keys, P)."""
    keys = list(configs)
    cfgs = [configs[k] for k in keys for _ in plants]
    pls = [p for _ in keys for p in plants]
    res = simulate_closed_loop(cfgs, pls, profile, t_end_s, disturbance=disturbance,
                               record='full' if record == 'full' else 'minimal')
    return res, keys, len(plants)


def _spread(values: Sequence[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    fin = a[np.isfinite(a)]
    if a.size and np.any(np.isinf(a)):
        mx = math.inf
    else:
        mx = float(np.max(fin)) if fin.size else math.nan
    return {'min': float(np.min(a)) if a.size else math.nan,
            'median': float(np.median(a)) if a.size else math.nan, 'max': mx}


# ----------------------------------------------------------------- disturbance recovery
def disturbance_recovery(t_s: Array, r_m: Array, y_m: Array, t_d_s: float, band_m: float,
                         residual_window_s: float = 0.2) -> dict[str, float]:
    """Recovery of a held position after a load step at ``t_d_s``.

    Parameters
    ----------
    t_s, r_m, y_m : ndarray (N,)
        Times [s], setpoint [m] and position [m].
    t_d_s : float
        Time of the load step [s].
    band_m : float
        Half-width of the band [m] (2 % of the step size in the report).
    residual_window_s : float
        Window at the end of the run for the residual error [s].

    Returns
    -------
    dict
        ``recovery_time_s``: last time after ``t_d_s`` with ``|r - y| > band_m`` (linearly
        interpolated band entry) minus ``t_d_s``; 0 if the error never leaves the band; inf if
        it is outside at the end. ``peak_deviation_m``: max ``|r - y|`` after ``t_d_s``;
        ``residual_error_m``: mean ``|r - y|`` over the last ``residual_window_s``;
        ``error_before_m``: ``|r - y|`` at ``t_d_s``.
    """
    e = np.abs(np.asarray(r_m, float) - np.asarray(y_m, float))
    t = np.asarray(t_s, float)
    after = t >= t_d_s - 1e-12
    ia = int(np.argmax(after))
    ta, ea = t[ia:], e[ia:]
    outside = ea > band_m
    if not np.any(outside):
        rec = 0.0
    elif outside[-1]:
        rec = math.inf
    else:
        k = int(np.nonzero(outside)[0][-1])
        # band entry between samples k (outside) and k + 1 (inside)
        frac = (ea[k] - band_m) / (ea[k] - ea[k + 1]) if ea[k] != ea[k + 1] else 0.0
        rec = float(ta[k] + frac * (ta[k + 1] - ta[k]) - t_d_s)
    win = t >= t[-1] - residual_window_s
    return {'recovery_time_s': rec, 'peak_deviation_m': float(np.max(ea)),
            'residual_error_m': float(np.mean(e[win])), 'error_before_m': float(e[ia])}


# -------------------------------------------------------------------- bang-bang limit
def _bb_voltage(switch_s: Array, n_per: int, dt_s: float, u_max: float) -> Array:
    """Period-averaged voltages (B, n_per) of +u, -u, +u, ... until the cumulative switch
    times, then 0 V; a switch inside a period is resolved by the time share of each level."""
    sw = np.cumsum(np.maximum(np.atleast_2d(switch_s), 0.0), axis=1)   # (B, n)
    t0 = np.arange(n_per) * dt_s
    t1 = t0 + dt_s
    u = np.zeros((sw.shape[0], n_per))
    start = np.zeros(sw.shape[0])
    for j in range(sw.shape[1]):
        lvl = u_max if j % 2 == 0 else -u_max
        lo = np.maximum(t0[None, :], start[:, None])
        hi = np.minimum(t1[None, :], sw[:, j][:, None])
        u += lvl * np.clip(hi - lo, 0.0, None) / dt_s
        start = sw[:, j]
    return np.clip(u, -u_max, u_max)


def bang_bang_limit(params: PlantParams, step_m: float, *, n_switch: int = 2,
                    horizon_s: float = 0.5, dt_s: float = 1.0e-4, maxiter: int = 80,
                    seed: int = 0, settle_band: float = 0.02) -> dict[str, Any]:
    """Minimum-time zero-overshoot move of ``step_m`` at saturated valve voltage.

    The command alternates ``+u_max`` until ``t1``, ``-u_max`` until ``t2``, ``+u_max`` until
    ``t3``, ... (``n_switch`` switching times), then 0 V (the critical-centre spool closes both
    chambers, so the piston comes to rest on its trapped air).
    :func:`scipy.optimize.differential_evolution` (vectorized: one batched plant simulation per
    generation) and a Nelder-Mead polish minimize the 2 % settling time of
    :func:`ca_tuner.metrics.step_metrics` over the durations ``t1, t2 - t1, ...`` (each in
    [0, 60 ms]) subject to zero overshoot (sampled at ``dt_s``): an overshooting move costs
    ``horizon_s + 10 overshoot/S`` more than any feasible one, a move not settled within the
    horizon costs ``horizon_s`` plus its remaining distance (graded, so the search can descend).
    A move is feasible when it never overshoots and settles within the horizon.

    Parameters
    ----------
    params : PlantParams
        Plant (starts at rest at ``x_init``, chambers at P0).
    step_m : float
        Step size [m], > 0.
    n_switch : int
        Number of switching times (>= 1).
    horizon_s : float
        Simulated time [s]; the move must have settled before it.
    dt_s : float
        Resolution of the voltage sequence [s] (switches inside a period are period-averaged).
    maxiter : int
        Differential-evolution generations.
    seed : int
        Seed of the search.
    settle_band : float
        Settling band as a fraction of the step.

    Returns
    -------
    dict
        ``switching_times_s`` (cumulative), ``settling_time_s``, ``rise_time_s``,
        ``overshoot_pct``, ``final_error_m``, ``final_speed_m_s``, ``feasible``, ``nfev``,
        ``t_s``, ``position_m``, ``command_v`` (the best trajectory).
    """
    n_per = int(round(horizon_s / dt_s))
    target = params.x_init + step_m
    nfev = [0]

    def sim(d: Array) -> tuple[Array, Array, Array]:
        d = np.atleast_2d(d)
        u = _bb_voltage(d, n_per, dt_s, params.u_max)
        t, xs = simulate([params] * d.shape[0], u, dt=dt_s)
        nfev[0] += d.shape[0]
        return t, xs[:, :, X], xs[:, :, V]

    def score(d: Array) -> Array:
        t, y, v = sim(d)
        r = np.full_like(t, target)
        out = np.empty(y.shape[0])
        for i in range(y.shape[0]):
            m = step_metrics(t, r, y[i], settle_band=settle_band, step_time=0.0)
            over = max(0.0, float(np.max(y[i]) - target)) / step_m
            if math.isfinite(m.settling_time_s):
                ts = m.settling_time_s
            else:   # not settled within the horizon: graded by the distance still to go
                ts = horizon_s + abs(float(y[i, -1] - target)) / step_m + abs(float(v[i, -1]))
            out[i] = ts + (horizon_s + 10.0 * over if over > 0.0 else 0.0)
        return out

    bounds = [(0.0, 0.06)] * n_switch
    de = sopt.differential_evolution(
        lambda z: score(np.asarray(z).T), bounds, seed=seed, maxiter=maxiter, popsize=15,
        tol=0.0, atol=0.0, polish=False, vectorized=True, updating='deferred', init='sobol')
    nm = sopt.minimize(lambda z: float(score(np.clip(z, 0.0, None))[0]), de.x,
                       method='Nelder-Mead', options={'xatol': 1e-6, 'fatol': 1e-6,
                                                      'maxiter': 400})
    best = np.clip(nm.x, 0.0, None) if nm.fun <= de.fun else np.asarray(de.x)
    t, y, v = sim(best)
    r = np.full_like(t, target)
    m = step_metrics(t, r, y[0], settle_band=settle_band, step_time=0.0)
    over = max(0.0, float(np.max(y[0]) - target))
    speed = abs(float(v[0, -1]))
    u = _bb_voltage(best, n_per, dt_s, params.u_max)[0]
    return {'n_switch': n_switch, 'switching_times_s': np.cumsum(best).tolist(),
            'settling_time_s': m.settling_time_s, 'rise_time_s': m.rise_time_s,
            'overshoot_m': over, 'overshoot_pct': 100.0 * over / step_m,
            'final_error_m': float(abs(y[0, -1] - target)), 'final_speed_m_s': speed,
            'feasible': bool(over == 0.0 and math.isfinite(m.settling_time_s)),
            'nfev': int(nfev[0]), 'horizon_s': horizon_s, 'dt_s': dt_s,
            't_s': t, 'position_m': y[0] - params.x_init,
            'command_v': np.append(u, 0.0)}


# ------------------------------------------------------------------------ linear analysis
def linearize_controller(config: ControllerConfig, h_e_m: float = 1.0e-6,
                         h_de_m_s: float = 1.0e-5) -> tuple[float, float]:
    """Small-signal slopes of the static control surface at the origin.

    Central differences of :func:`it2flc_controller.surface.control_surface`:
    ``du/de`` [V/m] and ``du/d(de)`` [V s/m] at ``e = de = 0`` (for ``'pid'`` exactly
    ``Ka Kp`` and ``Ka Kd``).
    """
    ue = control_surface(config, [-h_e_m, h_e_m], [0.0])[:, 0]
    ud = control_surface(config, [0.0], [-h_de_m_s, h_de_m_s])[0, :]
    return float((ue[1] - ue[0]) / (2 * h_e_m)), float((ud[1] - ud[0]) / (2 * h_de_m_s))


def loop_tf(config: ControllerConfig, params: PlantParams, dt_s: float = 1.0e-3
            ) -> tuple[Array, Array, dict[str, float]]:
    """Open loop ``L(s)``, broken at the valve input, of the linearized controller and plant.

    ``L = [k_e + k_de s / (tau_d s + 1) + Ka Ki / s + k_pf tau_w s / (tau_w s + 1) (M s^2 + b s)]
    G(s) P(s)`` with ``k_e, k_de`` from :func:`linearize_controller` (the integral term only
    for ``'pid'``), the pressure term from eq (2) (``A (P1 - P2) = M x'' + b x'`` without a
    load), ``G`` the voltage-to-position TF of :func:`pneu_plant_sim.linear.plant_tf` at the
    plant's operating position and ``P = (1 - s dt/4) / (1 + s dt/4)`` the first-order Pade
    approximant of the zero-order hold's half-period delay.

    Returns
    -------
    num, den : ndarray
        Polynomials of ``L`` (highest power first).
    info : dict
        ``du_de_v_per_m``, ``du_dde_v_s_per_m``.
    """
    k_e, k_de = linearize_controller(config)
    ng, dg = plant_tf(params, operating_point(params))
    den_c = np.polymul([config.tau_d, 1.0], [config.tau_w, 1.0])
    num_c = np.polymul([k_e], den_c)
    num_c = np.polyadd(num_c, np.polymul([k_de, 0.0], [config.tau_w, 1.0]))
    if config.k_pf > 0.0:
        pf = np.polymul([config.k_pf * config.tau_w, 0.0], [params.M, params.b, 0.0])
        num_c = np.polyadd(num_c, np.polymul(pf, [config.tau_d, 1.0]))
    if config.controller_type == 'pid' and config.ki > 0.0:
        num_c = np.polyadd(np.polymul(num_c, [1.0, 0.0]),
                           np.polymul([config.ka * config.ki], den_c))
        den_c = np.polymul(den_c, [1.0, 0.0])
    pade_n, pade_d = [-dt_s / 4.0, 1.0], [dt_s / 4.0, 1.0]
    num = np.polymul(np.polymul(num_c, ng), pade_n)
    den = np.polymul(np.polymul(den_c, dg), pade_d)
    return np.trim_zeros(num, 'f'), np.trim_zeros(den, 'f'), {'du_de_v_per_m': k_e,
                                                              'du_dde_v_s_per_m': k_de}


def _linear_record(config: ControllerConfig, params: PlantParams) -> dict[str, Any]:
    num, den, info = loop_tf(config, params)
    gm, pm, wgc, wpc = margins(num, den)
    cl = np.roots(np.polyadd(den, num))
    cl = cl[np.argsort(-cl.real)]
    return {**info, 'gain_margin': gm,
            'gain_margin_db': 20 * math.log10(gm) if math.isfinite(gm) and gm > 0 else gm,
            'phase_margin_deg': pm, 'gain_crossover_rad_s': wgc,
            'phase_crossover_rad_s': wpc, 'closed_loop_stable': bool(np.all(cl.real < 0)),
            'closed_loop_poles_rad_s': [[float(p.real), float(p.imag)] for p in cl],
            'slowest_pole_real_rad_s': float(cl[0].real)}


# --------------------------------------------------------------------------------- tuning
@dataclass
class _Tuned:
    key: str
    config: ControllerConfig
    record: dict[str, Any]


def _tune(ctype: str, structure: str, mode: str, budget: Budget, seed: int,
          weights: CostWeights, log: Callable[[str], None],
          warm: ControllerConfig | None = None) -> _Tuned:
    """One CA run; the first individual is the controller default, the second (robust runs)
    the nominal-tuned config ``warm`` of the same type and structure."""
    names = _variables(ctype, structure)
    space = offline_space(names)
    base = ControllerConfig(controller_type=ctype)
    plants = None if mode == 'nominal' else _robust_plants(budget.robust_corners)
    cost = make_cost(space, base, plants=plants, profile=Profile.step(0.1),
                     t_end_s=budget.tune_t_end_s, mode=mode, weights=weights)
    x_base = space.clip(np.array([float(getattr(base, n.lower())) for n in names]))
    x0 = [x_base]
    if warm is not None:
        x0.append(space.clip(np.array([float(getattr(warm, n.lower())) for n in names])))
    solver = CulturalAlgorithm(space, population=budget.population,
                               iterations=budget.iterations, rng=seed, x0=np.array(x0))
    t0 = time.perf_counter()
    gens = []
    while not solver.done:
        x = solver.ask()
        solver.tell(x, cost(x))
        res = solver.result()
        gens.append({'nit': res.nit, 'nfev': res.nfev, 'best_cost_m2s': res.fun,
                     'wall_s': time.perf_counter() - t0})
    res = solver.result()
    wall = time.perf_counter() - t0
    cfg = cost.config_for(res.x)
    key = _key(ctype, structure, mode)
    log(f'evaluate: tuned {key}: cost {res.fun:.4g} m^2 s in {wall:.1f} s '
        f'({res.nfev} evaluations)')
    return _Tuned(key, cfg, {
        'source': 'tuned in this run', 'controller_type': ctype, 'structure': structure,
        'mode': mode, 'variables': space.to_list(), 'x': res.x_dict, 'cost_m2s': res.fun,
        'nfev': res.nfev, 'nit': res.nit, 'message': res.message, 'seed': seed,
        'plants': cost.plant_names, 'history_m2s': list(res.history), 'generations': gens,
        'start_x': space.to_dict(x_base),
        'warm_start_x': None if warm is None else space.to_dict(x0[1]), 'wall_s': wall,
        'config': cfg.to_params()})


def _load_tuning(path: Path) -> _Tuned:
    """A slot from a ``tune_offline`` output folder (its ``tuning.json``)."""
    f = path / 'tuning.json' if path.is_dir() else path
    try:
        d = json.loads(f.read_text(encoding='utf-8'))
        cfg = ControllerConfig.from_params(d['best']['config'])
        names = [v['name'] for v in d['space']]
        mode = d['settings']['mode']
    except (OSError, ValueError, KeyError, TypeError) as err:
        msg = f'--from-tuning {str(path)!r}: not a readable tune_offline tuning.json: {err}'
        raise _ArgError(msg) from err
    if mode not in TUNING_MODES:
        msg = f'--from-tuning {str(path)!r}: mode {mode!r} is not one of {TUNING_MODES!r}'
        raise _ArgError(msg)
    structure = 'pf' if any(n.lower() == 'k_pf' for n in names) else 'paper'
    key = _key(cfg.controller_type, structure, mode)
    hist = [g['best_cost'] for g in d.get('generations', [])]
    return _Tuned(key, cfg, {
        'source': f'loaded from {str(f)!r} (tune_offline; its own cost settings '
                  f'{d.get("weights")!r}, run {d["settings"].get("t_end")!r} s)',
        'controller_type': cfg.controller_type, 'structure': structure, 'mode': mode,
        'variables': d['space'], 'x': d['best']['x'], 'cost_m2s': d['best']['cost'],
        'nfev': d['best']['nfev'], 'nit': d['best']['nit'], 'message': d['best']['message'],
        'seed': d['settings'].get('seed'), 'plants': d.get('plants'), 'history_m2s': hist,
        'generations': d.get('generations', []), 'start_x': d.get('start', {}).get('x'),
        'wall_s': d.get('wall_s', {}).get('ca'), 'config': cfg.to_params()})


# --------------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    """The ``evaluate`` command line."""
    p = argparse.ArgumentParser(
        prog='evaluate',
        description='Reproduce the paper\'s experiments on the nonlinear plant core and '
                    'write OUT/report.md, OUT/report.json and figures.')
    p.add_argument('--out', required=True, help='output folder (created)')
    p.add_argument('--quick', action='store_true',
                   help='small budgets (population 8, 5 iterations, 4 corners, 1 s runs)')
    p.add_argument('--seed', type=int, default=0, help='base seed (default %(default)s)')
    p.add_argument('--from-tuning', nargs='+', default=[], metavar='DIR',
                   help='use the gains of tune_offline output folders instead of tuning '
                        'those slots (controller type, structure (k_pf among the variables) '
                        'and mode (nominal/worst) are read from tuning.json)')
    p.add_argument('--no-progress', action='store_true', help='no progress lines on stderr')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``evaluate`` (see ``evaluate --help``); returns the exit code (0, or 2 on bad
    arguments)."""
    parser = build_parser()
    try:
        ns = parser.parse_args(argv)
    except SystemExit as err:
        return int(err.code or 0)
    try:
        _evaluate(ns, list(sys.argv[1:] if argv is None else argv))
    except (_ArgError, TunerError) as err:
        print(f'evaluate: error: {err}', file=sys.stderr)
        return 2
    return 0


# ---------------------------------------------------------------------------- the run
def _evaluate(ns: argparse.Namespace, argv: list[str]) -> None:
    t_start = time.perf_counter()
    out = Path(ns.out)
    try:
        (out / 'data').mkdir(parents=True, exist_ok=True)
    except OSError as err:
        msg = f'cannot create --out {str(out)!r}: {err}'
        raise _ArgError(msg) from err

    def log(msg: str) -> None:
        if not ns.no_progress:
            print(msg, file=sys.stderr, flush=True)

    budget = Budget.quick() if ns.quick else Budget.full()
    weights = cost_weights()
    loaded = [_load_tuning(Path(d)) for d in ns.from_tuning]
    walls: dict[str, float] = {}
    rep: dict[str, Any] = {
        'version': REPORT_VERSION, 'command': ['evaluate', *argv], 'quick': bool(ns.quick),
        'seed': int(ns.seed),
        'generated_utc': _dt.datetime.now(_dt.timezone.utc).isoformat(timespec='seconds'),
        'machine': {'python': platform.python_version(), 'platform': platform.platform(),
                    'processor': platform.processor() or platform.machine()},
        'budget': budget.to_dict(), 'cost': {
            'weights': weights.to_dict(),
            'definition': 'J = ISE + S^2 (w_os max(0, OS/100 - a_os) + w_sat sat_share + '
                          'w_sse sse/|S|) [m^2 s] (ca_tuner.cost.trajectory_cost), 0.1 m step '
                          'at t = 0 from each plant\'s x_init',
            'tuning_run_s': budget.tune_t_end_s, 'evaluation_run_s': budget.step_t_end_s},
        'primary_mode': PRIMARY_MODE, 'primary_controller': PRIMARY,
    }
    nominal = PlantParams.nominal()
    force_range = nominal.A * (nominal.Ps - nominal.Patm)
    rep['plant'] = {'nominal': nominal.as_dict(), 'static_force_range_n': force_range}

    # 1 -------------------------------------------------------------- open loop (Fig 6)
    t0 = time.perf_counter()
    rep['open_loop'], ol_data = _open_loop(nominal)
    np.savez_compressed(out / 'data' / 'open_loop.npz', **ol_data)
    walls['open_loop'] = time.perf_counter() - t0

    # 2 -------------------------------------------------------------------- tuning
    t0 = time.perf_counter()
    tuned: dict[str, _Tuned] = {t.key: t for t in loaded}
    k = 0
    for mode in TUNING_MODES:
        for structure in STRUCTURES:
            for ctype in CONTROLLER_TYPES:
                key = _key(ctype, structure, mode)
                k += 1
                if key not in tuned:
                    warm = None
                    if mode != 'nominal' and _key(ctype, structure, 'nominal') in tuned:
                        warm = tuned[_key(ctype, structure, 'nominal')].config
                    tuned[key] = _tune(ctype, structure, mode, budget, ns.seed + k, weights,
                                       log, warm)
    order = [_key(c, s, m) for m in TUNING_MODES for s in STRUCTURES for c in CONTROLLER_TYPES]
    configs = {key: tuned[key].config for key in order}
    rep['controllers'] = order
    rep['tuning'] = {key: tuned[key].record for key in order}
    for key in order:
        write_params_yaml(out / 'data' / f'{key}.yaml', configs[key],
                          comment=f'evaluate: {_label(key)}')
    walls['tuning'] = time.perf_counter() - t0

    # 3 ------------------------------------------------------------------- steps
    t0 = time.perf_counter()
    rep['steps'] = {}
    step_data: dict[str, Any] = {}
    for size in STEP_SIZES_M:
        res, keys, _ = _run(configs, [nominal], Profile.step(size), budget.step_t_end_s)
        name = f'step_{round(size * 1000)}mm'
        sec = {}
        for i, key in enumerate(keys):
            m = _metrics_of(res, i)
            sec[key] = {**m.to_dict(), 'cost_m2s': _member_cost(res, i, m, weights),
                        'hit_stop': bool(res.hit_stop[i])}
        rep['steps'][name] = {'size_m': size, 't_end_s': budget.step_t_end_s,
                              'trace_file': f'data/{name}.npz', 'controllers': sec}
        np.savez_compressed(out / 'data' / f'{name}.npz', controllers=np.array(keys),
                            t_s=res.t_s, setpoint_m=res.setpoint_m, position_m=res.position_m,
                            command_v=res.command_v, saturated=res.saturated,
                            pressure_1_pa=res.pressure_1_pa, pressure_2_pa=res.pressure_2_pa)
        step_data[name] = (res, keys)
    walls['steps'] = time.perf_counter() - t0

    # 4 ---------------------------------------------------------------- tracking
    t0 = time.perf_counter()
    rep['tracking'], tr_data = _tracking(configs, nominal, budget)
    for name, (res, keys) in tr_data.items():
        np.savez_compressed(out / 'data' / f'{name}.npz', controllers=np.array(keys),
                            t_s=res.t_s, setpoint_m=res.setpoint_m, position_m=res.position_m,
                            command_v=res.command_v)
    walls['tracking'] = time.perf_counter() - t0

    # 5 ------------------------------------------------------------- disturbance
    t0 = time.perf_counter()
    rep['disturbance'], dist_res = _disturbance(configs, nominal, budget, force_range)
    res, keys, n_pl = dist_res
    cols = [i * n_pl for i in range(len(keys))]
    np.savez_compressed(out / 'data' / 'disturbance.npz', controllers=np.array(keys),
                        t_s=res.t_s, setpoint_m=res.setpoint_m[:, cols],
                        position_m=res.position_m[:, cols], command_v=res.command_v[:, cols])
    walls['disturbance'] = time.perf_counter() - t0

    # 6 --------------------------------------------------------- parameter variation
    t0 = time.perf_counter()
    rep['variation'], var_res = _variation(configs, budget, ns.seed, weights)
    walls['variation'] = time.perf_counter() - t0
    log(f'evaluate: sections 3-6 done ({time.perf_counter() - t_start:.1f} s so far)')

    # 8 ----------------------------------------------------------- physical limit
    t0 = time.perf_counter()
    lim = {}
    bb_traces = {}
    for n_sw in BB_SWITCHES:
        r = bang_bang_limit(nominal, 0.1, n_switch=n_sw, horizon_s=budget.bb_horizon_s,
                            maxiter=budget.bb_maxiter, seed=ns.seed)
        bb_traces[n_sw] = {k2: r.pop(k2) for k2 in ('t_s', 'position_m', 'command_v')}
        lim[f'switches_{n_sw}'] = r
    feas = [v for v in lim.values() if v['feasible']]
    best_lim = min(feas, key=lambda v: v['settling_time_s']) if feas else None
    t_lim = best_lim['settling_time_s'] if best_lim else math.nan
    step100 = rep['steps']['step_100mm']['controllers']
    lim_rec: dict[str, Any] = {
        'step_m': 0.1, 'plant': 'nominal', 'searches': lim,
        'limit_settling_time_s': t_lim,
        'limit_n_switch': best_lim['n_switch'] if best_lim else None,
        'settling_time_multiple': {
            key: (step100[key]['settling_time_s'] / t_lim if math.isfinite(t_lim) and t_lim > 0
                  else math.nan) for key in order}}
    rep['physical_limit'] = lim_rec
    np.savez_compressed(out / 'data' / 'bang_bang.npz',
                        **{f'{k2}_{n}': v for n, d in bb_traces.items() for k2, v in d.items()})
    walls['physical_limit'] = time.perf_counter() - t0
    log(f'evaluate: physical limit {t_lim:.4g} s')

    # 9 ----------------------------------------------------------------- linear
    t0 = time.perf_counter()
    rep['linear'] = _linear(configs, nominal)
    walls['linear'] = time.perf_counter() - t0

    # 7 ------------------------------------------------------------------ Table 5
    rep['table5'] = _table5(rep, order)
    rep['targets'] = _targets(rep)

    # figures and report
    t0 = time.perf_counter()
    figs = _figures(out, rep, order, step_data, tr_data, dist_res, var_res, ol_data,
                    bb_traces, configs, nominal)
    rep['figures'] = figs
    walls['figures'] = time.perf_counter() - t0
    walls['total'] = time.perf_counter() - t_start
    rep['wall_time_s'] = walls
    (out / 'report.json').write_text(json.dumps(_clean(rep), indent=1), encoding='utf-8')
    (out / 'report.md').write_text(_markdown(rep, order), encoding='utf-8')
    log(f'evaluate: wrote {out / "report.md"} in {walls["total"]:.1f} s')


# ------------------------------------------------------------------------- sections
def _open_loop(params: PlantParams) -> tuple[dict[str, Any], dict[str, Array]]:
    """Section 1: a 0.2 V voltage step (2 s) and a 1 V, 20 ms pulse (1 s), no controller."""
    dt = 1.0e-3
    u_step = 0.2
    t, xs = simulate(params, np.full(2000, u_step), dt=dt)
    y = xs[:, X] - params.x_init
    at_stop = np.nonzero(np.abs(xs[:, X]) >= params.x_stop - 1e-9)[0]
    t_stop = float(t[at_stop[0]]) if at_stop.size else math.inf
    moving = (t > 0.3) & (np.abs(xs[:, X]) < params.x_stop - 1e-3)
    v_ss = float(np.mean(xs[moving, V])) if np.any(moving) else math.nan
    pulse_s, pulse_v = 0.02, 1.0
    u_p = np.zeros(1000)
    u_p[:int(round(pulse_s / dt))] = pulse_v
    tp, xp = simulate(params, u_p, dt=dt)
    vp = xp[:, V]
    # ringing after the pulse: velocity peaks (local extrema of |v|) after the valve closed
    after = tp > pulse_s + 5 * params.tau_v
    idx = np.nonzero(after)[0]
    va = vp[idx]
    ext = [i for i in range(1, len(va) - 1)
           if abs(va[i]) >= abs(va[i - 1]) and abs(va[i]) > abs(va[i + 1])
           and abs(va[i]) > 1e-6]
    f_hz, zeta = math.nan, math.nan
    if len(ext) >= 3:
        tpk = tp[idx][ext]
        f_hz = float(1.0 / (2.0 * np.mean(np.diff(tpk))))
        amp = np.abs(va[ext])
        delta = float(np.mean(np.log(amp[:-1] / amp[1:])))   # per half period
        zeta = float(delta / math.sqrt(math.pi ** 2 + delta ** 2))
    op = operating_point(params)
    f_lin, z_lin = spring_mode(params, op)
    ng, dg = plant_tf(params, op)
    gain = float(ng[-1] / dg[-2]) if dg[-1] == 0 else math.nan   # velocity per volt (s -> 0)
    rec = {'step_voltage_v': u_step, 'step_run_s': 2.0, 'time_to_end_stop_s': t_stop,
           'step_mean_velocity_m_s': v_ss, 'step_velocity_per_volt_m_s_v': v_ss / u_step,
           'linear_velocity_per_volt_m_s_v': gain,
           'pulse_voltage_v': pulse_v, 'pulse_duration_s': pulse_s,
           'pulse_final_displacement_m': float(xp[-1, X] - params.x_init),
           'pulse_ringing_frequency_hz': f_hz, 'pulse_ringing_damping': zeta,
           'linear_spring_frequency_hz': f_lin, 'linear_spring_damping': z_lin,
           'open_loop_poles_rad_s': [[float(p.real), float(p.imag)] for p in poles(params, op)]}
    data = {'step_t_s': t, 'step_position_m': y, 'step_velocity_m_s': xs[:, V],
            'pulse_t_s': tp, 'pulse_position_m': xp[:, X] - params.x_init,
            'pulse_velocity_m_s': vp, 'pulse_command_v': np.append(u_p, 0.0)}
    return rec, data


def _tracking(configs: dict[str, ControllerConfig], params: PlantParams, budget: Budget
              ) -> tuple[dict[str, Any], dict[str, tuple[ClosedLoopResult, list[str]]]]:
    """Section 4: minimum-jerk S-curve (0.1 m in 0.3 s from t = 0.1 s) and a 0.05 m, 1 Hz sine."""
    profiles = {'scurve': (Profile.scurve(0.1, 0.3, time=0.1), budget.scurve_t_end_s),
                'sine': (Profile.sine(0.05, 1.0), budget.sine_t_end_s)}
    rec: dict[str, Any] = {}
    data = {}
    for name, (prof, t_end) in profiles.items():
        res, keys, _ = _run(configs, [params], prof, t_end)
        rec[name] = {'profile': prof.to_dict(), 't_end_s': t_end,
                     'trace_file': f'data/tracking_{name}.npz', 'controllers': {
                         key: dict(tracking_metrics(res.t_s, res.setpoint_m[:, i],
                                                    res.position_m[:, i])._asdict())
                         for i, key in enumerate(keys)}}
        data[f'tracking_{name}'] = (res, keys)
    return rec, data


def _disturbance(configs: dict[str, ControllerConfig], params: PlantParams, budget: Budget,
                 force_range_n: float) -> tuple[dict[str, Any], tuple[ClosedLoopResult,
                                                                      list[str], int]]:
    """Section 5: hold 0.1 m, then a load step of 15 % of ``A (Ps - Patm)`` (nominal, corners)."""
    force = DISTURBANCE_FRACTION * force_range_n
    dist = Disturbance(step_time=budget.dist_time_s, force=force)
    plants = [params] + [p for _, p in corners()]
    names = ['nominal'] + [n for n, _ in corners()]
    res, keys, n_pl = _run(configs, plants, Profile.step(0.1), budget.dist_t_end_s,
                           disturbance=dist, record='minimal')
    band = 0.02 * 0.1
    out: dict[str, Any] = {}
    for i, key in enumerate(keys):
        per = []
        for j in range(n_pl):
            b = i * n_pl + j
            per.append(disturbance_recovery(res.t_s, res.setpoint_m[:, b], res.position_m[:, b],
                                            budget.dist_time_s, band))
        corner_rec = [p['recovery_time_s'] for p in per[1:]]
        worst = int(np.argmax(corner_rec))
        out[key] = {**per[0], 'corners_recovery_time_s': _spread(corner_rec),
                    'corners_peak_deviation_m': _spread([p['peak_deviation_m'] for p in per[1:]]),
                    'corners_residual_error_m': _spread([p['residual_error_m']
                                                         for p in per[1:]]),
                    'worst_corner': names[1 + worst]}
    rec = {'force_n': force, 'fraction_of_static_force_range': DISTURBANCE_FRACTION,
           'static_force_range_n': force_range_n, 'step_time_s': budget.dist_time_s,
           't_end_s': budget.dist_t_end_s, 'band_m': band, 'residual_window_s': 0.2,
           'hold_position_m': 0.1, 'trace_file': 'data/disturbance.npz', 'controllers': out}
    return rec, (res, keys, n_pl)


_VAR_METRICS = ('rise_time_s', 'settling_time_s', 'overshoot_pct', 'steady_state_error_m',
                'ise_m2s', 'effort_v2s', 'saturation_share', 'cost_m2s')


def _variation(configs: dict[str, ControllerConfig], budget: Budget, seed: int,
               weights: CostWeights) -> tuple[dict[str, Any], tuple[ClosedLoopResult,
                                                                    list[str], int]]:
    """Section 6: the 0.1 m step on every Table 1 corner and on seeded random samples."""
    cs = corners()
    samples = sample(budget.n_samples, rng=seed)
    plants = [p for _, p in cs] + samples
    names = [n for n, _ in cs] + [f'sample {i}' for i in range(len(samples))]
    res, keys, n_pl = _run(configs, plants, Profile.step(0.1), budget.step_t_end_s,
                           record='minimal')
    n_c = len(cs)
    out: dict[str, Any] = {}
    for i, key in enumerate(keys):
        per: dict[str, list[float]] = {m: [] for m in _VAR_METRICS}
        for j in range(n_pl):
            b = i * n_pl + j
            m = _metrics_of(res, b)
            d = m.to_dict()
            d['cost_m2s'] = _member_cost(res, b, m, weights)
            for name in _VAR_METRICS:
                per[name].append(d[name])
        jw = int(np.argmax(per['cost_m2s'][:n_c]))
        out[key] = {
            'per_plant': per,
            'spread_all': {m: _spread(v) for m, v in per.items()},
            'spread_corners': {m: _spread(v[:n_c]) for m, v in per.items()},
            'spread_samples': {m: _spread(v[n_c:]) for m, v in per.items()},
            'worst_corner': names[jw],
            'worst_corner_metrics': {m: per[m][jw] for m in _VAR_METRICS},
            'worst_corner_cost_m2s': per['cost_m2s'][jw],
            'max_overshoot_corners_pct': max(per['overshoot_pct'][:n_c]),
            'max_settling_time_corners_s': max(per['settling_time_s'][:n_c]),
            'max_steady_state_error_corners_m': max(per['steady_state_error_m'][:n_c]),
            'failed_plants': int(sum(1 for c in per['cost_m2s'] if c >= weights.failure)),
        }
    # a robust tuning should not lose to the nominal tuning on its own (worst-corner) cost
    beaten = {}
    for key in keys:
        ctype, structure, mode = key.split('_')
        nom = _key(ctype, structure, 'nominal')
        if mode == 'worst' and nom in out:
            beaten[key] = bool(out[nom]['worst_corner_cost_m2s']
                               < out[key]['worst_corner_cost_m2s'])
    rec = {'plants': names, 'n_corners': n_c, 'n_samples': len(samples), 'sample_seed': seed,
           'step_m': 0.1, 't_end_s': budget.step_t_end_s, 'controllers': out,
           'robust_beaten_by_nominal': beaten}
    return rec, (res, keys, n_pl)


def _linear(configs: dict[str, ControllerConfig], nominal: PlantParams) -> dict[str, Any]:
    """Section 9: linearized loop at nominal, and the smallest margins over the corners."""
    op = operating_point(nominal)
    out: dict[str, Any] = {'plant_poles_rad_s': [[float(p.real), float(p.imag)]
                                                 for p in poles(nominal, op)],
                           'method': 'slopes of the control surface at e = de = 0, '
                                     'Pade(1) of the half-period ZOH delay', 'controllers': {}}
    cs = corners()
    for key, cfg in configs.items():
        rec = _linear_record(cfg, nominal)
        gms, pms, unstable = [], [], 0
        for _, p in cs:
            num, den, _ = loop_tf(cfg, p)
            gm, pm, _, _ = margins(num, den)
            gms.append(gm)
            pms.append(pm)
            cl = np.roots(np.polyadd(den, num))
            unstable += int(np.any(cl.real >= 0))
        rec['corners_min_gain_margin'] = float(min(gms))
        rec['corners_min_phase_margin_deg'] = float(min(pms))
        rec['corners_unstable'] = unstable
        out['controllers'][key] = rec
    return out


def _table5(rep: dict[str, Any], order: list[str]) -> dict[str, Any]:
    step = rep['steps']['step_100mm']['controllers']
    var = rep['variation']['controllers']
    ours = {}
    for key in order:
        wc = var[key]['worst_corner_metrics']
        ours[key] = {
            'nominal': {'rise_time_s': step[key]['rise_time_s'],
                        'settling_time_s': step[key]['settling_time_s'],
                        'overshoot_pct': step[key]['overshoot_pct']},
            'worst_corner': {'corner': var[key]['worst_corner'],
                             'rise_time_s': wc['rise_time_s'],
                             'settling_time_s': wc['settling_time_s'],
                             'overshoot_pct': wc['overshoot_pct'],
                             'cost_m2s': wc['cost_m2s']}}
    return {'paper': PAPER_TABLE5, 'ours': ours}


def _target(tid: str, description: str, measured: float, threshold: float, cmp: str,
            unit: str) -> dict[str, Any]:
    met = bool(measured <= threshold) if cmp == '<=' else bool(measured < threshold)
    if math.isnan(measured):
        met = False
    return {'id': tid, 'description': description, 'measured': measured,
            'threshold': threshold, 'comparison': cmp, 'unit': unit, 'met': met}


def _targets(rep: dict[str, Any]) -> list[dict[str, Any]]:
    """Issue 6 targets for the primary controller (IT2-FLC + pressure feedback, robust)."""
    key = PRIMARY
    s = rep['steps']['step_100mm']['controllers'][key]
    v = rep['variation']['controllers'][key]
    d = rep['disturbance']['controllers'][key]
    t1 = PRIMARY.replace('it2', 't1')
    w_it2 = rep['variation']['controllers'][key]['worst_corner_cost_m2s']
    w_t1 = rep['variation']['controllers'][t1]['worst_corner_cost_m2s']
    return [
        _target('overshoot_nominal_pct', 'overshoot of the 0.1 m step, nominal plant',
                s['overshoot_pct'], 0.5, '<=', '%'),
        _target('overshoot_every_corner_pct', 'largest overshoot over the 32 Table 1 corners',
                v['max_overshoot_corners_pct'], 1.0, '<=', '%'),
        _target('settling_time_nominal_s', '2 % settling time, nominal plant',
                s['settling_time_s'], 0.12, '<=', 's'),
        _target('settling_time_worst_corner_s', 'largest 2 % settling time over the corners',
                v['max_settling_time_corners_s'], 0.2, '<=', 's'),
        _target('steady_state_error_m', 'steady-state error, nominal plant',
                s['steady_state_error_m'], 5.0e-5, '<', 'm'),
        _target('load_step_recovery_s', 'back inside the 2 % band after the load step, nominal',
                d['recovery_time_s'], 0.2, '<=', 's'),
        _target('it2_minus_t1_worst_corner_cost_m2s',
                'worst-corner cost IT2 minus T1 (both + pressure feedback, robust); < 0: IT2 '
                'beats T1', w_it2 - w_t1, 0.0, '<', 'm^2 s'),
    ]


# -------------------------------------------------------------------------- figures
def _figures(out: Path, rep: dict[str, Any], order: list[str],
             step_data: dict[str, tuple[ClosedLoopResult, list[str]]],
             tr_data: dict[str, tuple[ClosedLoopResult, list[str]]],
             dist_res: tuple[ClosedLoopResult, list[str], int],
             var_res: tuple[ClosedLoopResult, list[str], int], ol: dict[str, Array],
             bb: dict[int, dict[str, Array]], configs: dict[str, ControllerConfig],
             nominal: PlantParams) -> dict[str, str]:
    """Every PNG of the report, drawn from the recorded runs; returns ``{name: file}``."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figs: dict[str, str] = {}
    primary = [k for k in order if k.endswith(PRIMARY_MODE)]

    def style(key: str) -> dict[str, Any]:
        ctype, structure, _ = key.split('_')
        return {'color': COLORS[ctype], 'ls': '-' if structure == 'pf' else '--', 'lw': 1.2,
                'label': _short(key)}

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        figs[name.removesuffix('.png')] = name

    # 1 open loop
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.4, 5.2))
    a1.plot(ol['step_t_s'], ol['step_position_m'] * 1e3, label='position')
    a1.set_ylabel('position - x0 [mm]')
    a1b = a1.twinx()
    a1b.plot(ol['step_t_s'], ol['step_velocity_m_s'], color='tab:red', lw=0.8)
    a1b.set_ylabel('velocity [m/s]', color='tab:red')
    a1.set_title(f'open loop, {rep["open_loop"]["step_voltage_v"]} V step (to the end stop)')
    a2.plot(ol['pulse_t_s'], ol['pulse_position_m'] * 1e3)
    a2.set_ylabel('position - x0 [mm]')
    a2b = a2.twinx()
    a2b.plot(ol['pulse_t_s'], ol['pulse_velocity_m_s'], color='tab:red', lw=0.8)
    a2b.set_ylabel('velocity [m/s]', color='tab:red')
    a2.set_xlabel('time [s]')
    a2.set_title('open loop, 1 V for 20 ms, then 0 V (closed valve: the spring rings)')
    save(fig, 'open_loop.png')

    # 2 convergence
    fig, axes = plt.subplots(1, 2, figsize=(9.6, 4.0), sharey=False)
    for ax, mode in zip(axes, TUNING_MODES):
        for key in order:
            if not key.endswith(mode):
                continue
            h = rep['tuning'][key]['history_m2s']
            if h:
                ax.plot(range(len(h)), h, marker='.', ms=3, **style(key))
        ax.set_yscale('log')
        ax.set_xlabel('iteration')
        ax.set_ylabel('best cost J [m$^2$ s]')
        ax.set_title(f'CA convergence, {mode} cost (cf. Fig 7)')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize=7)
    save(fig, 'convergence.png')

    # 3 steps
    for name, (res, keys) in step_data.items():
        fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6))
        a1.plot(res.t_s, res.setpoint_m[:, 0] * 1e3, 'k:', lw=1, label='setpoint')
        for i, key in enumerate(keys):
            if key in primary:
                a1.plot(res.t_s, res.position_m[:, i] * 1e3, **style(key))
                a2.plot(res.t_s, res.command_v[:, i], **style(key))
        a1.set_ylabel('position [mm]')
        a1.legend(fontsize=7)
        a1.grid(True, alpha=0.3)
        a1.set_title(f'{name.replace("_", " ")} from mid-stroke, robust-tuned (cf. Figs 8, 9)')
        a2.set_ylabel('valve command [V]')
        a2.set_xlabel('time [s]')
        a2.grid(True, alpha=0.3)
        a2.set_xlim(0, min(0.6, float(res.t_s[-1])))
        save(fig, f'{name}.png')

    # 4 tracking
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex='col')
    for col, (name, (res, keys)) in enumerate(tr_data.items()):
        axes[0, col].plot(res.t_s, res.setpoint_m[:, 0] * 1e3, 'k:', lw=1, label='setpoint')
        for i, key in enumerate(keys):
            if key in primary:
                axes[0, col].plot(res.t_s, res.position_m[:, i] * 1e3, **style(key))
                axes[1, col].plot(res.t_s, (res.setpoint_m[:, i] - res.position_m[:, i]) * 1e3,
                                  **style(key))
        axes[0, col].set_title(f'tracking: {name.removeprefix("tracking_")} (cf. Fig 10)')
        axes[0, col].set_ylabel('position [mm]')
        axes[1, col].set_ylabel('error r - y [mm]')
        axes[1, col].set_xlabel('time [s]')
        for a in axes[:, col]:
            a.grid(True, alpha=0.3)
        axes[0, col].legend(fontsize=7)
    save(fig, 'tracking.png')

    # 5 disturbance
    res, keys, n_pl = dist_res
    td = rep['disturbance']['step_time_s']
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6))
    win = (res.t_s >= td - 0.1)
    for i, key in enumerate(keys):
        if key in primary:
            b = i * n_pl
            a1.plot(res.t_s[win], (res.position_m[win, b] - res.setpoint_m[win, b]) * 1e3,
                    **style(key))
            a2.plot(res.t_s[win], res.command_v[win, b], **style(key))
    band = rep['disturbance']['band_m'] * 1e3
    a1.axhspan(-band, band, color='0.9', label='2 % band')
    a1.set_ylabel('y - r [mm]')
    a1.set_title(f'load step {rep["disturbance"]["force_n"]:.1f} N at t = {td:g} s '
                 '(cf. Figs 11, 12)')
    a1.legend(fontsize=7)
    a1.grid(True, alpha=0.3)
    a2.set_ylabel('valve command [V]')
    a2.set_xlabel('time [s]')
    a2.grid(True, alpha=0.3)
    save(fig, 'disturbance.png')

    # 6 variation
    res, keys, n_pl = var_res
    n_c = rep['variation']['n_corners']
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    i = keys.index(PRIMARY)
    for j in range(n_pl):
        b = i * n_pl + j
        a1.plot(res.t_s, (res.position_m[:, b] - res.initial_position_m[b]) * 1e3,
                color='0.5' if j < n_c else 'tab:cyan', lw=0.6)
    a1.set_xlim(0, min(0.6, float(res.t_s[-1])))
    a1.set_xlabel('time [s]')
    a1.set_ylabel('position - x_init [mm]')
    a1.set_title(f'{_short(PRIMARY)}: 32 corners (grey), samples (cyan) (cf. Fig 13)')
    a1.grid(True, alpha=0.3)
    data = [rep['variation']['controllers'][k]['per_plant']['settling_time_s'] for k in order]
    data = [[x if math.isfinite(x) else float(res.t_s[-1]) for x in d] for d in data]
    a2.boxplot(data)
    a2.set_xticks(range(1, len(order) + 1),
                  [_short(k).replace(' ', '\n') + f'\n{k.split("_")[2]}' for k in order],
                  fontsize=6)
    a2.set_yscale('log')
    a2.set_ylabel('2 % settling time [s]')
    a2.set_title('settling time over all plants')
    a2.grid(True, alpha=0.3)
    save(fig, 'variation.png')

    # 8 physical limit
    res, keys = step_data['step_100mm']
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6))
    for n_sw, d in bb.items():
        ls = {2: ':', 3: '-.'}.get(n_sw, '-')
        a1.plot(d['t_s'], d['position_m'] * 1e3, color='k', lw=1.0, ls=ls,
                label=f'bang-bang, {n_sw} switches')
        a2.plot(d['t_s'], d['command_v'], color='k', lw=0.8, ls=ls)
    for i, key in enumerate(keys):
        if key in (PRIMARY, 'pid_pf_worst'):
            a1.plot(res.t_s, res.position_m[:, i] * 1e3, **style(key))
            a2.plot(res.t_s, res.command_v[:, i], **style(key))
    a1.axhspan(98, 102, color='0.9')
    a1.set_ylabel('position [mm]')
    a1.legend(fontsize=7)
    a1.grid(True, alpha=0.3)
    a1.set_title('minimum-time zero-overshoot move vs closed loop, 0.1 m')
    a2.set_xlim(0, 0.3)
    a2.set_xlabel('time [s]')
    a2.set_ylabel('valve command [V]')
    a2.grid(True, alpha=0.3)
    save(fig, 'physical_limit.png')

    # 9 Bode of the loops and the control surfaces
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6))
    w = np.logspace(0, 4, 600)
    for key in primary:
        num, den, _ = loop_tf(configs[key], nominal)
        resp = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
        a1.loglog(w, np.abs(resp), **style(key))
        a2.semilogx(w, np.degrees(np.unwrap(np.angle(resp))), **style(key))
    a1.axhline(1.0, color='k', lw=0.6)
    a2.axhline(-180.0, color='k', lw=0.6)
    a1.set_ylabel('|L(jw)|')
    a1.legend(fontsize=7)
    a1.set_title('linearized open loops, nominal plant')
    a2.set_ylabel('phase [deg]')
    a2.set_xlabel('w [rad/s]')
    for a in (a1, a2):
        a.grid(True, which='both', alpha=0.3)
    save(fig, 'bode.png')

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for ax, key in zip(axes, (PRIMARY, PRIMARY.replace('it2', 't1'))):
        cfg = configs[key]
        e = np.linspace(-1.5 / cfg.kp, 1.5 / cfg.kp, 61)
        de = np.linspace(-1.5 / cfg.kd, 1.5 / cfg.kd, 61)
        z = control_surface(cfg, e, de)
        cs = ax.contourf(e * 1e3, de, z.T, levels=21, cmap='RdBu_r')
        fig.colorbar(cs, ax=ax, label='u [V]')
        ax.set_xlabel('e [mm]')
        ax.set_ylabel('de/dt [m/s]')
        ax.set_title(f'control surface, {_short(key)}')
    save(fig, 'surface.png')
    return figs


# ------------------------------------------------------------------------- markdown
def _table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
    return '\n'.join(lines) + '\n'


def _markdown(rep: dict[str, Any], order: list[str]) -> str:
    """The report text; every figure is read from ``rep`` (the JSON written beside it)."""
    b = rep['budget']
    primary = [k for k in order if k.endswith(PRIMARY_MODE)]
    md: list[str] = []
    add = md.append
    add('# pneu-servo evaluation report\n')
    add(f'Generated {rep["generated_utc"]} by `{" ".join(rep["command"])}` '
        f'({"QUICK smoke-test budgets" if rep["quick"] else "full budgets"}), seed '
        f'{rep["seed"]}, in {rep["wall_time_s"]["total"]:.1f} s wall on '
        f'{rep["machine"]["platform"]}. Every number below comes from this run and is in '
        '`report.json`; the traces behind the step figures are in `data/*.npz`, the tuned '
        'gains in `data/*.yaml` (ROS parameter files for the controller node).\n')
    add('Plant: the corrected nonlinear model of `pneu_plant_sim` (Table 1 nominal, 5 bar abs '
        'supply, +-10 V critical-centre valve, 1 ms control period, RK4). Controllers: '
        '`it2flc_controller` (IT2-FLC, its type-1 counterpart, PID with anti-windup).\n')

    # targets first: the summary
    add('## Targets (issue 6)\n')
    add(f'For `{PRIMARY}` ({_label(PRIMARY)}), 0.1 m step from mid-stroke. Judged from the '
        'measured figures of this run.\n')
    rows = []
    for t in rep['targets']:
        rows.append([t['id'], t['description'], f'{t["comparison"]} {_fmt(t["threshold"])} '
                     f'{t["unit"]}', f'{_fmt(t["measured"], 4)} {t["unit"]}',
                     '**met**' if t['met'] else '**missed**'])
    add(_table(['target', 'what', 'required', 'measured', 'result'], rows))

    # 1
    ol = rep['open_loop']
    add('## 1. Open loop (paper Fig 6)\n')
    add(f'![open loop](open_loop.png)\n\nWithout a controller the axis is an integrator (a '
        f'critical-centre valve passes flow, not pressure, per volt) with the lightly damped '
        f'pneumatic spring on top: a {ol["step_voltage_v"]} V step runs at '
        f'{_fmt(ol["step_mean_velocity_m_s"])} m/s ({_fmt(ol["step_velocity_per_volt_m_s_v"])} '
        f'm/s per V; linear model {_fmt(ol["linear_velocity_per_volt_m_s_v"])}) into the end '
        f'stop after {_fmt(ol["time_to_end_stop_s"])} s; a {ol["pulse_voltage_v"]} V, '
        f'{_fmt(ol["pulse_duration_s"] * 1e3)} ms pulse leaves the piston '
        f'{_fmt(ol["pulse_final_displacement_m"] * 1e3)} mm away, ringing at '
        f'{_fmt(ol["pulse_ringing_frequency_hz"])} Hz with damping '
        f'{_fmt(ol["pulse_ringing_damping"])} (linear spring mode '
        f'{_fmt(ol["linear_spring_frequency_hz"])} Hz, {_fmt(ol["linear_spring_damping"])}). '
        'The paper calls its Fig 6 "unstable with high oscillation"; on this model it is '
        'marginally stable (integrator) and oscillatory.\n')

    # 2
    add('## 2. Tuning: CA convergence (Fig 7) and the tuned gains (Table 4)\n')
    w = rep['cost']['weights']
    add(f'Cultural algorithm (Table 3: beta 0.5, alpha 0.3, acceptance 0.35), population '
        f'{b["population"]}, {b["iterations"]} iterations, started from the controller '
        f'defaults, for each of 3 controllers x 2 structures x 2 costs = 12 tunings. '
        f'**One cost for all**: `{rep["cost"]["definition"]}` with w_os = {w["overshoot"]} s, '
        f'a_os = {w["overshoot_allow"]} (no overshoot allowance: the paper claims none), '
        f'w_sat = {w["saturation"]} s, w_sse = {w["sse"]} s, failures (end stop, divergence) '
        f'{w["failure"]:g}; tuning episodes {b["tune_t_end_s"]} s, evaluation runs '
        f'{b["step_t_end_s"]} s. *nominal*: the nominal plant; *worst* (robust): the maximum '
        f'over {b["robust_corners"]} of the 32 Table 1 corners'
        f'{" (all)" if b["robust_corners"] >= 32 else " (every 8th: a quick-mode reduction)"}'
        ', its initial population holding the defaults and the nominal-tuned gains. Chosen '
        'because the budget allows both: a robust tuning costs ~1 min here, a nominal one a '
        'few seconds. The robust-tuned controllers are the primary ones in sections 3-9. Decision '
        'variables: Kp, Kd, Ka (paper structure), + k_pf (pressure feedback); the PID also '
        'tunes Ki. Bounds: `tune_offline.DEFAULT_BOUNDS`.\n')
    add('![convergence](convergence.png)\n')
    rows = []
    for key in order:
        t = rep['tuning'][key]
        x = t['x']
        rows.append([f'`{key}`', _fmt(x.get('Kp'), 4), _fmt(x.get('Kd'), 4),
                     _fmt(x.get('Ka'), 4), _fmt(x.get('Ki'), 4) if 'Ki' in x else '-',
                     _fmt(x.get('k_pf'), 4) if 'k_pf' in x else '0', _fmt(t['cost_m2s'], 4),
                     str(t['nfev']), _fmt(t['wall_s'], 3),
                     'this run' if t['source'] == 'tuned in this run' else 'loaded'])
    add(_table(['controller', 'Kp [1/m]', 'Kd [s/m]', 'Ka [V]', 'Ki [1/(m s)]', 'k_pf [V/N]',
                'cost [m^2 s]', 'evals', 'wall [s]', 'source'], rows))
    add('Paper Table 4: Kp = 3.999, Kd = 0.629, Ka = 6.899 in its own (unstated) scaling; ours '
        'scale e and de onto the universe [-1, 1] (controller README), so the numbers are not '
        'comparable one to one.\n')

    # 3
    add('## 3. Optimal step (Figs 8, 9)\n')
    for name, sec in rep['steps'].items():
        add(f'![{name}]({name}.png)\n')
    for name, sec in rep['steps'].items():
        add(f'**{name.replace("_", " ")}** (nominal plant, from mid-stroke, {sec["t_end_s"]} s; '
            f'traces `{sec["trace_file"]}`):\n')
        rows = []
        for key in order:
            m = sec['controllers'][key]
            rows.append([f'`{key}`', _fmt(m['rise_time_s'], 3, 1e3),
                         _fmt(m['settling_time_s'], 3, 1e3), _fmt(m['overshoot_pct']),
                         _fmt(m['steady_state_error_m'], 3, 1e3), _fmt(m['ise_m2s']),
                         _fmt(m['effort_v2s']), _fmt(m['saturation_share']),
                         _fmt(m['cost_m2s'])])
        add(_table(['controller', 'rise [ms]', '2 % settling [ms]', 'overshoot [%]',
                    'ss error [mm]', 'ISE [m^2 s]', 'effort [V^2 s]', 'sat share',
                    'cost [m^2 s]'], rows))

    # 4
    add('## 4. Trajectory tracking (Fig 10)\n')
    add('![tracking](tracking.png)\n')
    tr = rep['tracking']
    rows = []
    for key in order:
        rows.append([f'`{key}`'] + [_fmt(tr[n]['controllers'][key][f], 3, 1e3)
                                    for n in ('scurve', 'sine') for f in ('rms_m', 'peak_m')])
    sc, si = tr['scurve']['profile'], tr['sine']['profile']
    add(f'S-curve: minimum-jerk {sc["size"]} m in {sc["duration"]} s from t = {sc["time"]} s; '
        f'sine: {si["size"]} m amplitude, {si["frequency"]} Hz, from t = 0 (a setpoint velocity '
        'jump at the start). The controllers get no feed-forward.\n')
    add(_table(['controller', 'S-curve RMS [mm]', 'S-curve peak [mm]', 'sine RMS [mm]',
                'sine peak [mm]'], rows))

    # 5
    d = rep['disturbance']
    add('## 5. Disturbance rejection (Figs 11, 12)\n')
    add(f'The paper applies a disturbance of "15 % of the desired input" at t = 7 s without '
        f'saying of what. Its disturbance enters eq (2) as a force (Fd), and a force cannot be '
        f'a percentage of a position setpoint, so we read it as 15 % of the actuator\'s static '
        f'force range, the largest force the piston can hold: A (Ps - Patm) = '
        f'{_fmt(d["static_force_range_n"], 4)} N, so Fd = {_fmt(d["force_n"], 4)} N '
        f'(opposing extension), i.e. a pressure difference of '
        f'{_fmt(d["force_n"] / rep["plant"]["nominal"]["A"] / 1e5)} bar. The axis holds '
        f'0.1 m; the load steps at t = {d["step_time_s"]:g} s'
        f'{"" if d["step_time_s"] == 7.0 else " (quick mode: earlier, same physics)"}; run '
        f'{d["t_end_s"]:g} s. Recovery time: last exit from the 2 % band '
        f'(+-{_fmt(d["band_m"] * 1e3)} mm, 2 % of the step) after the load step, 0 if it never '
        f'leaves it; residual error: mean |e| over the last {d["residual_window_s"]} s. '
        'Corners: the same test on the 32 Table 1 corners (max shown).\n')
    add('![disturbance](disturbance.png)\n')
    rows = []
    for key in order:
        c = d['controllers'][key]
        rows.append([f'`{key}`', _fmt(c['peak_deviation_m'], 3, 1e3),
                     _fmt(c['recovery_time_s'], 3, 1e3), _fmt(c['residual_error_m'], 3, 1e3),
                     _fmt(c['corners_recovery_time_s']['max'], 3, 1e3),
                     _fmt(c['corners_peak_deviation_m']['max'], 3, 1e3)])
    add(_table(['controller', 'peak deviation [mm]', 'recovery [ms]', 'residual [mm]',
                'corners: max recovery [ms]', 'corners: max peak [mm]'], rows))

    # 6
    v = rep['variation']
    add('## 6. Parameter variation (Fig 13)\n')
    add(f'0.1 m step on all {v["n_corners"]} Table 1 corners (M, b, tau_v, Cf via Kf, '
        f'operating position x_init) and {v["n_samples"]} uniform random samples (seed '
        f'{v["sample_seed"]}); min / median / max over all {v["n_corners"] + v["n_samples"]} '
        'plants.\n')
    add('![variation](variation.png)\n')
    rows = []
    for key in order:
        s = v['controllers'][key]['spread_all']

        def mmm(metric: str, scale: float = 1.0) -> str:
            return ' / '.join(_fmt(s[metric][q], 3, scale) for q in ('min', 'median', 'max'))

        rows.append([f'`{key}`', mmm('rise_time_s', 1e3), mmm('settling_time_s', 1e3),
                     mmm('overshoot_pct'), mmm('steady_state_error_m', 1e3), mmm('cost_m2s'),
                     str(v['controllers'][key]['failed_plants'])])
    add(_table(['controller', 'rise [ms]', 'settling [ms]', 'overshoot [%]', 'ss error [mm]',
                'cost [m^2 s]', 'failed'], rows))
    add('(Box plot: a run that has not settled is drawn at the run length. *failed*: end stop, '
        'divergence or a limit cycle larger than half the step.)\n')
    beaten = [k for k, v2 in v['robust_beaten_by_nominal'].items() if v2]
    if beaten:
        add('**Tuner shortfall**: the robust tuning of ' + ', '.join(f'`{k}`' for k in beaten)
            + ' ended with a higher worst-corner cost than the nominal-tuned controller of the '
            'same type and structure (which is in its initial population): the worst-case '
            'landscape defeated the CA within this budget (ca_tuner README, CA "Known weakness"'
            '), or the evaluation run (longer) differs from the tuning run.\n')
    else:
        add('Every robust tuning has a worst-corner cost at most that of its nominal-tuned '
            'counterpart.\n')

    # 7
    add('## 7. Table 5 side by side\n')
    p = rep['table5']['paper']
    rows = [['paper IT2-FLC', _fmt(p['it2_flc']['rise_time_s']),
             f'< {p["it2_flc"]["settling_time_s_below"]}', 'none', 'paper'],
            ['paper IT1-FLC [16]', '-', f'< {p["it1_flc"]["settling_time_s_below"]}', 'yes',
             'paper'],
            ['paper QFT [6, 27]', '{} - {}'.format(*p['qft']['rise_time_s_range']),
             '{} - {}'.format(*p['qft']['settling_time_s_range']), '-', 'paper']]
    for key in order:
        o = rep['table5']['ours'][key]
        for where in ('nominal', 'worst_corner'):
            m = o[where]
            rows.append([f'`{key}`', _fmt(m['rise_time_s']), _fmt(m['settling_time_s']),
                         _fmt(m['overshoot_pct']),
                         'nominal' if where == 'nominal' else f'worst corner `{m["corner"]}`'])
    add(_table(['controller', 'rise time [s]', '2 % settling [s]', 'overshoot [%]', 'plant'],
               rows))
    add('Worst corner: the corner with the highest cost for that controller. The paper\'s '
        'rise time is 10-90 % presumably; its settling band is not stated.\n')

    # 8
    lim = rep['physical_limit']
    add('## 8. The physical limit\n')
    add('Minimum-time zero-overshoot move of the same 0.1 m step on the nominal plant at '
        'saturated voltage: +10 V until t1, -10 V until t2 (with 3 or 4 switches: +10 V until '
        't3, -10 V until t4), then 0 V (closed valve: the piston comes to rest on its trapped '
        'air). scipy differential evolution over the switching durations (then Nelder-Mead) '
        'minimizes the 2 % settling time (the controllers\' metric) subject to zero overshoot, '
        'at 0.1 ms resolution. The limit is the best feasible sequence. With only two '
        'switches the closed valve leaves the pneumatic spring charged and the piston rings '
        'past the target, so that search may find no zero-overshoot move at all; it is '
        'reported anyway.\n')
    rows = []
    for name, s in lim['searches'].items():
        rows.append([name.replace('_', ' '),
                     ', '.join(f'{x * 1e3:.2f}' for x in s['switching_times_s']),
                     _fmt(s['settling_time_s'], 4, 1e3), _fmt(s['rise_time_s'], 3, 1e3),
                     _fmt(s['overshoot_pct']), _fmt(s['final_speed_m_s']),
                     'yes' if s['feasible'] else 'no', str(s['nfev'])])
    add(_table(['sequence', 'switch times [ms]', '2 % settling [ms]', 'rise [ms]',
                'overshoot [%]', 'final speed [m/s]', 'feasible', 'simulations'], rows))
    add(f'**Limit: {_fmt(lim["limit_settling_time_s"], 4, 1e3)} ms.** Settling time of each '
        'controller (0.1 m, nominal) as a multiple of it:\n')
    step = rep['steps']['step_100mm']['controllers']
    rows = [[f'`{k}`', _fmt(step[k]['settling_time_s'], 4, 1e3),
             _fmt(lim['settling_time_multiple'][k])] for k in order]
    add(_table(['controller', '2 % settling [ms]', 'x limit'], rows))
    add('![physical limit](physical_limit.png)\n')

    # 9
    lin = rep['linear']
    add('## 9. Linear analysis (paper requirement iv)\n')
    pp = ', '.join(f'{re:.4g}{im:+.4g}j' for re, im in lin['plant_poles_rad_s'])
    add(f'Plant poles (nominal, mid-stroke) [rad/s]: {pp}. The fuzzy controllers are '
        'linearized at the origin by the slopes of their control surface (du/de, du/d(de)), '
        'the pressure feedback through eq (2) (A (P1 - P2) = M x\'\' + b x\'), the 1 ms '
        'zero-order hold as a Pade(1) half-period delay; loop broken at the valve input. '
        'Small-signal only: a 0.1 m step drives the fuzzy surfaces far from the origin.\n')
    rows = []
    for key in order:
        c = lin['controllers'][key]
        slow = c['closed_loop_poles_rad_s'][0]
        rows.append([f'`{key}`', _fmt(c['du_de_v_per_m'], 4), _fmt(c['du_dde_v_s_per_m'], 4),
                     _fmt(c['gain_margin_db']), _fmt(c['phase_margin_deg']),
                     _fmt(c['gain_crossover_rad_s']), f'{slow[0]:.4g}{slow[1]:+.4g}j',
                     'yes' if c['closed_loop_stable'] else 'NO',
                     _fmt(20 * math.log10(c['corners_min_gain_margin'])
                          if 0 < _num(c['corners_min_gain_margin']) < math.inf
                          else c['corners_min_gain_margin']),
                     _fmt(c['corners_min_phase_margin_deg']), str(c['corners_unstable'])])
    add(_table(['controller', 'du/de [V/m]', 'du/dde [V s/m]', 'GM [dB]', 'PM [deg]',
                'w_gc [rad/s]', 'slowest CL pole', 'stable', 'corners min GM [dB]',
                'corners min PM [deg]', 'corners unstable'], rows))
    add('![bode](bode.png)\n\n![surface](surface.png)\n')

    # notes
    add('## Budget and wall time\n')
    add(_table(['section', 'wall [s]'], [[k, f'{v2:.1f}'] for k, v2 in
                                         rep['wall_time_s'].items()]))
    add(f'Budgets: `{json.dumps(b)}`.\n')
    add('Primary controllers (figures): ' + ', '.join(f'`{k}`' for k in primary) + '.\n')
    return '\n'.join(md)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
