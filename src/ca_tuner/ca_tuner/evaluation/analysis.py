"""Analysis for the ``evaluate`` report without tuning: disturbance recovery of a trace, the
physical limit (minimum-time zero-overshoot bang-bang move, section 8) and the linear analysis
of the loops (poles, gain, phase and delay margins, section 9; the loop itself is
:func:`ca_tuner.scoring.margins.loop_tf`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import optimize as sopt

from ca_tuner.evaluation.common import Array
from ca_tuner.scoring.margins import loop_tf
from ca_tuner.scoring.metrics import step_metrics
from it2flc_controller import ControllerConfig
from pneu_plant_sim.integrate import simulate
from pneu_plant_sim.linear import stability_margins
from pneu_plant_sim.model import V, X
from pneu_plant_sim.params import PlantParams

__all__ = ['bang_bang_limit', 'disturbance_recovery', 'linear_record']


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
    :func:`ca_tuner.scoring.metrics.step_metrics` over the durations ``t1, t2 - t1, ...`` (each in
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
def linear_record(config: ControllerConfig, params: PlantParams) -> dict[str, Any]:
    """Report record of the loop of :func:`ca_tuner.scoring.margins.loop_tf` on ``params``.

    Returns
    -------
    dict
        The controller slopes and ``ki_v_per_m_s`` (of :func:`~ca_tuner.scoring.margins.loop_tf`),
        ``gain_margin`` [-] and ``gain_margin_db`` [dB],
        ``phase_margin_deg`` [deg], ``delay_margin_s`` [s], ``gain_crossover_rad_s`` and
        ``phase_crossover_rad_s`` [rad/s] (:func:`pneu_plant_sim.linear.stability_margins`),
        ``closed_loop_stable``, ``closed_loop_poles_rad_s`` (``[re, im]``, slowest first) and
        ``slowest_pole_real_rad_s``.
    """
    num, den, info = loop_tf(config, params)
    m = stability_margins(num, den)
    cl = np.roots(np.polyadd(den, num))
    cl = cl[np.argsort(-cl.real)]
    return {**info, 'gain_margin': m.gain_margin, 'gain_margin_db': m.gain_margin_db,
            'phase_margin_deg': m.phase_margin_deg, 'delay_margin_s': m.delay_margin_s,
            'gain_crossover_rad_s': m.gain_crossover_rad_s,
            'phase_crossover_rad_s': m.phase_crossover_rad_s,
            'closed_loop_stable': bool(np.all(cl.real < 0)),
            'closed_loop_poles_rad_s': [[float(p.real), float(p.imag)] for p in cl],
            'slowest_pole_real_rad_s': float(cl[0].real)}
