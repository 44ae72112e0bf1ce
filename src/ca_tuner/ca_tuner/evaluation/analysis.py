"""Analysis for the ``evaluate`` report without tuning: disturbance recovery of a trace and the
linear analysis of the loops (poles, gain, phase and delay margins, section 9; the loop itself
is :func:`ca_tuner.scoring.margins.loop_tf`). The physical limit of section 8 (the
minimum-time zero-overshoot bang-bang move) is :func:`ca_tuner.scoring.floor.bang_bang_limit`,
beside the settling floor of the move benchmark.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ca_tuner.evaluation.common import Array
from ca_tuner.scoring.margins import loop_tf
from it2flc_controller import ControllerConfig
from pneu_plant_sim.linear import stability_margins
from pneu_plant_sim.params import PlantParams

__all__ = ['disturbance_recovery', 'linear_record']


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
