"""A controller-independent floor of the 2 % settling time of a step move.

Whatever a controller does, the plant core (:mod:`pneu_plant_sim.model`) only sees a valve
voltage in ``+-u_max``. How fast a step of ``step_m`` from rest at ``start_m`` can be made is
therefore a property of the actuator (valve saturation, supply pressure and reservoir, mass,
friction, chamber volumes, end stops) alone. :func:`settling_floor` measures three figures on
the plant core itself, open loop, true position (no sensor), the voltage held over each period
of ``dt_s``, the band half-width ``max(settle_band |step|, band_floor_m)`` about the target as
in the move benchmark (:mod:`ca_tuner.scoring.moves`):

* **reach time** ``t_reach``: the full valve towards the target from ``t = 0``; the first time
  the position enters the band (its near edge). No input reaches the band earlier when the
  full valve is the fastest way to the near edge (the model's flows grow with the spool
  opening towards the target; checked against other inputs in the tests), so every
  controller's settling time is at least ``t_reach``: the floor;
* **brake-limited entry** ``t_brake``: the full valve, then the full valve the other way from
  the latest reversal time ``t1`` at which the piston still comes to rest short of the far
  edge of the band; the time it enters the band. A piston entering earlier is faster than
  the full reverse valve can stop inside the band: a tighter floor under the assumption that
  the full reverse valve is the strongest brake (for a double integrator it is exact);
* **bang-bang settling** ``t_settle``: the best settling time found (the benchmark's
  definition: the last exit from the band over ``t_end_s``) of the input ``+U`` on
  ``[0, t1)``, ``-U`` on ``[t1, t2)``, ``+U`` on ``[t2, t3)``, then 0 V until the seals hold
  the piston and from then on a hold that keeps the pressure force within half the breakaway
  force (:func:`_run_policy`; with the valve shut the null leakage alone would build up a
  force that makes a piston near an end stop creep out of the band within the 3 s), ``U`` the
  full voltage towards the target. The third phase (empty when ``t3 = t2``) brings the
  chamber pressures back towards balance so that the seals hold the stopped piston (the
  braking pressure difference alone would push it back). This is a trajectory the plant
  actually makes, so the optimal settling time lies in ``[t_brake, t_settle]`` (as far as
  ``t_brake`` is a floor); the switch times are found by a batched grid search, coarse to
  fine, and the best input is checked over the whole window (:func:`settling_floor`).

The paper's physical limit (``evaluate``, section 8) is here too: :func:`bang_bang_limit`, the
minimum-time move of a step with zero overshoot at the saturated voltage, ending at 0 V (the
critical-centre valve of the paper's plant traps the air), found by differential evolution.
Both answer "what the actuator can do at best" and share the plant core's batched simulation;
they differ in what is asked (the benchmark's band and any plant here, the paper's zero
overshoot there). About 480 lines, over the usual 400, for the two searches in one place.

All quantities in SI units: [m], [s], [V], [m/s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize as sopt

from ca_tuner.errors import TunerError
from ca_tuner.scoring.metrics import first_crossing, step_metrics
from pneu_plant_sim.integrate import choose_substeps, simulate, step_batch
from pneu_plant_sim.model import P1, P2, V, X, initial_state
from pneu_plant_sim.params import PlantParams, stack

__all__ = ['HOLD_FORCE_SHARE', 'HOLD_GAIN_V_N', 'FloorResult', 'bang_bang_limit',
           'settling_floor']

#: Hold of the bang-bang input: pressure force [share of ``Fs``] below which the valve stays shut
HOLD_FORCE_SHARE = 0.5
#: Hold of the bang-bang input: gain [V/N] on the pressure force beyond that
HOLD_GAIN_V_N = 0.005

Array = np.ndarray


@dataclass(frozen=True)
class FloorResult:
    """The settling floor of one step move on one plant (module docstring; SI units).

    Attributes
    ----------
    start_m, step_m : float
        Start position [m] and signed step size [m].
    band_m : float
        Half-width [m] of the settling band about ``start_m + step_m``.
    reach_time_s : float
        First entry into the band with the full valve from ``t = 0`` [s] (inf: never within
        the horizon): the floor of any controller's settling time.
    peak_velocity_m_s : float
        Largest ``|v|`` [m/s] of that run up to ``reach_time_s``.
    brake_entry_s : float
        Band entry [s] of the full-valve run reversed at ``brake_switch_s`` (inf: no reversal
        stops inside the band).
    brake_switch_s : float
        Latest reversal time [s] that still stops the piston short of the far band edge.
    settle_s : float
        Best 2 % settling time found [s] of the three-phase input (inf: none settled).
    switch_times_s : tuple of float
        ``(t1, t2, t3)`` [s] of that input.
    """

    start_m: float
    step_m: float
    band_m: float
    reach_time_s: float
    peak_velocity_m_s: float
    brake_entry_s: float
    brake_switch_s: float
    settle_s: float
    switch_times_s: tuple[float, float, float]


def _run(params: PlantParams, x0: Array, u: Array, dt_s: float, substeps: int) -> Array:
    """States (B, N + 1, C) of B open-loop runs from ``x0`` (B, C) under ``u`` (B, N) [V]."""
    b = u.shape[0]
    _, states = simulate(stack([params] * b), u, dt_s, x0=x0, substeps=substeps)
    return np.asarray(states)


def _settle(t: Array, dev: Array, band: float) -> Array:
    """Last exit [s] from the band of ``|x - target|`` ``dev`` (B, N + 1) [m], per run, as
    :func:`~ca_tuner.scoring.metrics.step_metrics` (inf: outside at the end; 0: never out)."""
    out = ~(dev <= band)
    n = dev.shape[1]
    last = n - 1 - np.argmax(out[:, ::-1], axis=1)
    res = np.full(dev.shape[0], math.inf)
    inside_end = ~out[:, -1]
    any_out = out.any(axis=1)
    res[~any_out] = 0.0
    sel = inside_end & any_out
    k = last[sel]
    rows = np.nonzero(sel)[0]
    d0, d1 = dev[rows, k], dev[rows, k + 1]
    frac = np.where(d0 != d1, (d0 - band) / np.where(d0 != d1, d0 - d1, 1.0), 1.0)
    res[sel] = t[k] + frac * (t[k + 1] - t[k])
    return res


def _three_phase(n: int, k1: Array, k2: Array, k3: Array, u_dir: float) -> Array:
    """Inputs (B, n) [V]: ``u_dir`` on [0, k1), ``-u_dir`` on [k1, k2), ``u_dir`` on [k2, k3),
    0 after (period indices)."""
    idx = np.arange(n)[None, :]
    u = np.zeros((k1.size, n))
    u = np.where(idx < k1[:, None], u_dir, u)
    u = np.where((idx >= k1[:, None]) & (idx < k2[:, None]), -u_dir, u)
    return np.where((idx >= k2[:, None]) & (idx < k3[:, None]), u_dir, u)


def settling_floor(params: PlantParams, start_m: float, step_m: float, *,
                   dt_s: float = 2.5e-4, t_end_s: float = 3.0, horizon_s: float = 1.0,
                   settle_band: float = 0.02, band_floor_m: float = 5.0e-5,
                   search_rounds: int = 3, search_horizon_s: float = 0.2) -> FloorResult:
    """The settling floor of the step ``step_m`` [m] from rest at ``start_m`` [m] (module
    docstring).

    Parameters
    ----------
    params : PlantParams
        The plant (with its optional effects: friction, valve overlap and leakage, supply
        reservoir, as a preset sets them).
    start_m : float
        Start position [m], at rest, chambers at ``P0`` (as the benchmark's moves).
    step_m : float
        Signed step [m]; the target ``start_m + step_m`` must lie inside the end stops.
    dt_s : float
        Period [s] over which the voltage is held (default 0.25 ms, finer than the 1 ms
        control period: the switch times are resolved to it).
    t_end_s : float
        Window [s] of the settling time (the benchmark's run length, 3 s): the bang-bang
        input's piston must stay in the band up to ``t_end_s``.
    horizon_s : float
        Length [s] of the searched runs (the reach and brake runs, and the settling search,
        which is then checked over ``t_end_s``).
    settle_band : float
        Band as a share of ``|step_m|`` [-] (2 %).
    band_floor_m : float
        Smallest band half-width [m] (0.05 mm, as the benchmark).
    search_rounds : int
        Rounds of the coarse-to-fine search of the switch times (0: no settling search,
        ``settle_s`` inf).
    search_horizon_s : float
        Length [s] of the runs of the search (at least ``t_brake + 0.15 s``, at most
        ``horizon_s``); the best input is then run over ``t_end_s``, whose settling time is
        reported (the next best ones in turn if it leaves the band later).

    Raises
    ------
    TunerError
        A zero step, a start or target outside the end stops, or bad periods.
    """
    if not math.isfinite(step_m) or step_m == 0.0:
        msg = f'step_m={step_m!r} must be a non-zero finite step [m]'
        raise TunerError(msg)
    target = start_m + step_m
    if abs(start_m) > params.x_stop or abs(target) >= params.x_stop:
        msg = f'start {start_m!r} m or target {target!r} m outside the end stops'
        raise TunerError(msg)
    if not 0.0 < dt_s <= 1.0e-3 or not horizon_s <= t_end_s or horizon_s <= 0.0:
        msg = f'need 0 < dt_s <= 1 ms and 0 < horizon_s <= t_end_s, got {dt_s!r}, ' \
              f'{horizon_s!r}, {t_end_s!r}'
        raise TunerError(msg)
    s = 1.0 if step_m > 0.0 else -1.0
    u_dir = s * params.u_max
    band = max(settle_band * abs(step_m), band_floor_m)
    sub = choose_substeps(params, dt_s)
    n = int(round(horizon_s / dt_s))
    t = np.arange(n + 1, dtype=np.float64) * dt_s
    x0 = initial_state(params, start_m)[None, :]

    # 1. reach: the full valve from t = 0
    full = _run(params, x0, np.full((1, n), u_dir), dt_s, sub)[0]
    err = s * (full[:, X] - target)
    t_reach = first_crossing(t, err, -band)  # err = s (x - target) reaches -band
    k_reach = n if math.isinf(t_reach) else int(math.ceil(t_reach / dt_s))
    v_peak = float(np.max(np.abs(full[:k_reach + 1, V])))

    # 2. brake-limited entry: bisection on the reversal period (the stop moves out with it)
    def overshoots(k1: int) -> tuple[bool, Array]:
        states = _run(params, x0, _three_phase(n, np.array([k1]), np.array([n]),
                                               np.array([n]), u_dir), dt_s, sub)[0]
        vel = s * states[:, V]
        stop = np.nonzero((vel <= 0.0) & (np.arange(n + 1) > k1))[0]
        if stop.size == 0:
            return True, states
        return bool(s * (states[int(stop[0]), X] - target) > band), states

    t_brake = t_switch = math.inf
    if not math.isinf(t_reach):
        lo, hi = 0, k_reach  # reversing at the band's near edge always overshoots the far one
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if overshoots(mid)[0]:
                hi = mid
            else:
                lo = mid
        over, states = overshoots(lo)
        if not over:
            t_switch = lo * dt_s
            t_brake = first_crossing(t, s * (states[:, X] - target), -band)

    # 3. bang-bang settling: coarse-to-fine grid of (t1, t2 - t1, t3 - t2)
    best = (math.inf, (math.nan, math.nan, math.nan))
    if search_rounds > 0 and not math.isinf(t_brake):
        # the search runs last until the piston has stayed in the band for 0.15 s at least
        n_s = min(n, int(round(max(search_horizon_s, t_brake + 0.15) / dt_s)))
        ranked = _search(params, x0, t[:n_s + 1], n_s, sub, u_dir, target, band,
                         int(round(t_switch / dt_s)), search_rounds)
        best = _confirm(params, x0, dt_s, t_end_s, sub, u_dir, target, band, ranked)
    return FloorResult(float(start_m), float(step_m), band, t_reach, v_peak, t_brake,
                       t_switch, best[0], best[1])


def _run_policy(params: PlantParams, x0: Array, k1: Array, k2: Array, k3: Array, n: int,
                dt_s: float, sub: int, u_dir: float) -> Array:
    """Positions (B, n + 1) [m] of the three-phase inputs (period indices ``k1, k2, k3``,
    (B,)) followed by the hold: 0 V until the seals hold the piston (``v = 0``), then the
    valve keeps the pressure force ``F = A (P1 - P2)`` within ``HOLD_FORCE_SHARE Fs``
    (``u = -sign(F) (u_overlap + HOLD_GAIN_V_N (|F| - HOLD_FORCE_SHARE Fs))`` beyond it,
    ``u_overlap = x_overlap / kv`` the valve's dead band), so that the valve's leakage does
    not build up a force the seals no longer hold."""
    b = k1.size
    batch = stack([params] * b)
    x = np.ascontiguousarray(np.repeat(x0, b, axis=0))
    pos = np.empty((b, n + 1))
    pos[:, 0] = x[:, X]
    held = np.zeros(b, dtype=bool)
    fd = np.zeros(b)
    u_ov = params.x_overlap / params.kv
    f_free = HOLD_FORCE_SHARE * params.Fs
    for k in range(n):
        u = np.where(k < k1, u_dir, np.where(k < k2, -u_dir, np.where(k < k3, u_dir, 0.0)))
        held |= (k >= k3) & (x[:, V] == 0.0)
        f = params.A * (x[:, P1] - x[:, P2])
        excess = np.abs(f) - f_free
        u_hold = np.where(excess > 0.0, -np.sign(f) * (u_ov + HOLD_GAIN_V_N * excess), 0.0)
        u = np.ascontiguousarray(np.where(held, u_hold, u))
        step_batch(x, u, fd, batch, dt_s, sub, out=x)
        pos[:, k + 1] = x[:, X]
    return pos


def _grid(center: int, half: int, step: int, lo: int) -> Array:
    """Integer grid ``center + j step`` within ``[center - half, center + half]``, >= ``lo``."""
    g = np.arange(center - half, center + half + 1, max(step, 1))
    return np.unique(np.maximum(g, lo))


Candidate = tuple[float, tuple[int, int, int]]


def _search(params: PlantParams, x0: Array, t: Array, n: int, sub: int, u_dir: float,
            target: float, band: float, k_brake: int, rounds: int, starts: int = 3,
            keep: int = 4) -> list[Candidate]:
    """The ``keep`` best (settling time [s], ``(k1, k2, k3)`` period indices) of the
    three-phase input over the horizon of ``t``, best first.

    A coarse grid (``t1`` from 12 ms before the brake-limited switch up to it, the brake
    4..64 ms, the pulse 0..30 ms), then ``rounds - 1`` rounds of a grid three times finer
    about each of the ``starts`` best distinct coarse points.
    """
    dt = float(t[1] - t[0])
    ms = max(1, int(round(1.0e-3 / dt)))  # periods per millisecond

    def evaluate(k1: Array, d2: Array, d3: Array) -> list[Candidate]:
        k2 = np.minimum(k1 + d2, n)
        k3 = np.minimum(k2 + d3, n)
        settle = np.empty(k1.size)
        for lo in range(0, k1.size, 1024):
            sl = slice(lo, lo + 1024)
            pos = _run_policy(params, x0, k1[sl], k2[sl], k3[sl], n, dt, sub, u_dir)
            settle[sl] = _settle(t, np.abs(pos - target), band)
        order = np.argsort(settle, kind='stable')
        return [(float(settle[j]), (int(k1[j]), int(k2[j]), int(k3[j]))) for j in order
                if math.isfinite(settle[j])]

    def grid(c: tuple[int, int, int], h: tuple[int, int, int], st: tuple[int, int, int]
             ) -> tuple[Array, Array, Array]:
        axes = [_grid(c[0], h[0], st[0], 1), _grid(c[1], h[1], st[1], 1),
                _grid(c[2], h[2], st[2], 0)]
        k1, d2, d3 = (a.ravel() for a in np.meshgrid(*axes, indexing='ij'))
        return k1, d2, d3

    step = (3 * ms, 4 * ms, 3 * ms)
    coarse: list[Candidate] = []
    half = (6 * ms, 30 * ms, 15 * ms)
    for _ in range(2):  # nothing settled: once more on a grid twice as wide
        coarse = evaluate(*grid((k_brake - 6 * ms, 34 * ms, 15 * ms), half, step))
        if coarse:
            break
        half = (2 * half[0], 2 * half[1], 2 * half[2])
    seeds: list[tuple[int, int, int]] = []
    for _, (k1, k2, k3) in coarse:
        d = (k1, k2 - k1, k3 - k2)
        if all(max(abs(a - b) for a, b in zip(d, e, strict=True)) > min(step) for e in seeds):
            seeds.append(d)
        if len(seeds) == starts:
            break
    ranked = coarse[:keep]
    for seed in seeds:
        c, st = seed, step
        for _ in range(rounds - 1):
            h = st
            st = (max(st[0] // 3, 1), max(st[1] // 3, 1), max(st[2] // 3, 1))
            found = evaluate(*grid(c, h, st))
            if not found:
                break
            ranked = sorted(set(ranked + found[:keep]))[:keep]
            k1, k2, k3 = found[0][1]
            c = (k1, k2 - k1, k3 - k2)
    return ranked


def _confirm(params: PlantParams, x0: Array, dt_s: float, t_end_s: float, sub: int,
             u_dir: float, target: float, band: float, ranked: list[Candidate]
             ) -> tuple[float, tuple[float, float, float]]:
    """The settling time over the full window ``t_end_s`` of the first candidate of
    ``ranked`` that stays in the band up to it (all run in one batch), and its switch
    times [s]; inf if none."""
    none = (math.inf, (math.nan, math.nan, math.nan))
    if not ranked:
        return none
    n = int(round(t_end_s / dt_s))
    t = np.arange(n + 1) * dt_s
    k = np.array([c[1] for c in ranked])
    pos = _run_policy(params, x0, k[:, 0], k[:, 1], k[:, 2], n, dt_s, sub, u_dir)
    settle = _settle(t, np.abs(pos - target), band)
    for j in range(len(ranked)):
        if math.isfinite(settle[j]):
            return float(settle[j]), (float(k[j, 0] * dt_s), float(k[j, 1] * dt_s),
                                       float(k[j, 2] * dt_s))
    return none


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
