"""Compiled (numba) kernels of the plant: one right-hand side, RK4 periods, batch loops.

:func:`_rhs` is the only compiled copy of the corrected eqs (1)-(6); it mirrors the reference
:func:`pneu_plant_sim.model.rhs` expression for expression (same end-stop, relief and
saturation rules), written with ``min``/``max`` and selects only, so that the loop over a batch
vectorizes (SIMD). :func:`rhs_compiled` evaluates it on arrays, and the unit tests compare it
with the reference on random states, inputs and parameter sets (including the 32 Table 1
corners) to 1e-12 relative.

Every path advances a state by ``n`` classic RK4 substeps of ``h`` with the voltage ``u`` [V]
and the disturbance ``fd`` [N] held (zero-order hold), each substep followed by the projection
of :func:`pneu_plant_sim.model.project` (end stops, pressure bounds, spool stroke):

* :func:`advance_one`: one trajectory, one period (:class:`~pneu_plant_sim.integrate.
  PlantStepper`, the sim node's path);
* :func:`step_batch_kernel`: B trajectories, one period (the tuner's closed loop);
* :func:`simulate_kernel`: B whole open-loop runs.

The kernels read the per-set constants from a table of shape (N_CONSTANTS, B)
(:mod:`pneu_plant_sim.kernel_constants`, ``ParamArrays.derived_t``). Inputs are saturated to
``+-u_max`` and ``+-FD_MAX``; a NaN input counts as 0 (the wrappers refuse NaN before).

The optional plant effects (friction with sticking, valve overlap, null leakage, unequal flow
gains, the supply reservoir; :mod:`pneu_plant_sim.model`) sit behind the ``effects`` argument
of :func:`_rhs` and :func:`_rk4_substep`. The loops pass it as a constant, chosen once per call
from the row ``K_EFFECTS`` of the table, so a batch without effects runs the paper's path with
no extra code in its (vectorized) inner loop.

The kernels carry six states, the sixth the supply reservoir pressure ``Pr`` [Pa abs]
(:data:`pneu_plant_sim.model.PR`). On the paper's path, and for a set with the ideal supply,
it is ``Ps`` and no flow reads it; the batch kernels take states of 5 columns (the reservoir
at ``Ps`` on entry, not returned) or 6.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .kernel_constants import (
    K_ALPHA_GAMMA,
    K_AREA,
    K_COULOMB,
    K_DAMPING,
    K_EFFECTS,
    K_FLOW_COEFF,
    K_GAMMA_R_T,
    K_INV_MASS,
    K_INV_SUBSONIC_SPAN,
    K_INV_SUPPLY_VOLUME,
    K_INV_TAU_V,
    K_INV_V_STRIBECK,
    K_LEAK_CONDUCTANCE,
    K_P_ATM,
    K_P_CRIT,
    K_P_SUPPLY,
    K_R_LIN,
    K_REG_CURVATURE,
    K_REG_SLOPE,
    K_RETRACT_GAIN,
    K_SPOOL_GAIN,
    K_STATIC,
    K_STRIBECK_DROP,
    K_SUPPLY_CONDUCTANCE,
    K_U_MAX,
    K_V10,
    K_V20,
    K_V_DEAD,
    K_V_STICK,
    K_X_LEAK,
    K_X_OVERLAP,
    K_X_STOP,
    K_XV_MAX,
)
from .model import FD_MAX, N_STATE, N_STATE_SUPPLY

__all__ = ['advance_one', 'rhs_compiled', 'simulate_kernel', 'step_batch_kernel']

@numba.njit(cache=True, inline='always', error_model='numpy')
def _orifice_flow(p_up: float, p_down: float, opening: float, p_crit: float,
                  inv_subsonic_span: float, r_lin: float, reg_slope: float,
                  reg_curvature: float, flow_coeff: float) -> float:  # pragma: no cover
    """Signed Sanville flow [kg/s] from ``p_up`` to ``p_down`` [Pa abs] through ``opening``
    [m] (eq 6, regularized; :func:`pneu_plant_sim.model.mass_flow`)."""
    if opening <= 0.0:
        return 0.0  # a closed edge (skipped on the scalar path; a select in the batch loop)
    hi = max(max(p_up, p_down), 1.0)
    lo = max(min(p_up, p_down), 0.0)
    r = lo / hi
    if r <= p_crit:  # choked
        phi = 1.0
    elif r < r_lin:  # subsonic (Sanville)
        s = min(max((r - p_crit) * inv_subsonic_span, 0.0), 1.0)
        phi = math.sqrt(max(1.0 - s * s, 0.0))
    else:  # regularized, C1 joint at r_lin, zero flow at r = 1
        z = max(1.0 - r, 0.0)
        phi = z * (reg_slope + reg_curvature * z)
    q = flow_coeff * opening * hi * phi
    return q if p_up >= p_down else -q


@numba.njit(cache=True, inline='always', error_model='numpy')
def _constants(table: np.ndarray, b: int) -> tuple[float, ...]:  # pragma: no cover
    """The constants of parameter set ``b`` (column of ``table``), in the order _rhs unpacks."""
    return (table[K_X_STOP, b], table[K_AREA, b], table[K_DAMPING, b], table[K_INV_MASS, b],
            table[K_V_DEAD, b], table[K_V10, b], table[K_V20, b], table[K_XV_MAX, b],
            table[K_X_LEAK, b], table[K_P_SUPPLY, b], table[K_P_ATM, b], table[K_P_CRIT, b],
            table[K_INV_SUBSONIC_SPAN, b], table[K_R_LIN, b], table[K_REG_SLOPE, b],
            table[K_REG_CURVATURE, b], table[K_FLOW_COEFF, b], table[K_GAMMA_R_T, b],
            table[K_ALPHA_GAMMA, b], table[K_SPOOL_GAIN, b], table[K_INV_TAU_V, b],
            table[K_U_MAX, b], table[K_COULOMB, b], table[K_STRIBECK_DROP, b],
            table[K_STATIC, b], table[K_INV_V_STRIBECK, b], table[K_V_STICK, b],
            table[K_X_OVERLAP, b], table[K_RETRACT_GAIN, b], table[K_LEAK_CONDUCTANCE, b],
            table[K_INV_SUPPLY_VOLUME, b], table[K_SUPPLY_CONDUCTANCE, b])


@numba.njit(cache=True, inline='always', error_model='numpy')
def _friction_mode(pos: float, vel: float, p1: float, p2: float, fd: float,
                   k: tuple[float, ...]) -> float:  # pragma: no cover
    """Friction mode of a state (:func:`pneu_plant_sim.model.friction_mode`): -1, +1 sliding
    direction, 0 stuck (or friction off); ``fd`` already saturated."""
    x_stop, area, f_static, v_stick = k[0], k[1], k[24], k[26]
    if f_static <= 0.0:
        return 0.0
    v_eff = min(vel, 0.0) if pos >= x_stop else (max(vel, 0.0) if pos <= -x_stop else vel)
    if abs(v_eff) <= v_stick:
        f_app = area * (p1 - p2) - fd
        if abs(f_app) <= f_static:
            return 0.0
        return 1.0 if f_app > 0.0 else -1.0
    return 1.0 if v_eff > 0.0 else -1.0


@numba.njit(cache=True, inline='always', error_model='numpy')
def _rhs(pos: float, vel: float, p1: float, p2: float, xv: float, pr: float, u: float,
         fd: float, k: tuple[float, ...], effects: bool, mode: float
         ) -> tuple[float, float, float, float, float, float]:  # pragma: no cover
    """Corrected eqs (1)-(6) for one state; ``u``, ``fd`` already saturated, ``k`` from
    :func:`_constants`. Returns ``(x', v', P1', P2', xv', Pr')``.

    ``effects`` selects the path with the optional effects (friction, valve overlap, leakage,
    unequal gains, the supply reservoir; :func:`pneu_plant_sim.model.rhs`); the callers pass a
    constant where they can, so that the inlined paper path carries none of their code.
    ``mode`` is the friction mode held over the substep (:func:`_friction_mode`; used with
    friction on only). ``pr`` is the supply reservoir pressure, read only on the effects path
    of a set with a reservoir (``Pr' = 0`` otherwise)."""
    (x_stop, area, damping, inv_mass, v_dead, v10, v20, xv_max, x_leak, p_supply, p_atm,
     p_crit, inv_span, r_lin, reg_slope, reg_curv, flow_coeff, gamma_r_t, alpha_gamma,
     spool_gain, inv_tau_v, _, coulomb, stribeck_drop, f_static, inv_v_stribeck, v_stick,
     x_overlap, retract_gain, leak_g, inv_supply_volume, supply_g) = k
    # end stops: no velocity and no acceleration into a stop (eqs 1-2)
    at_hi = pos >= x_stop
    at_lo = pos <= -x_stop
    v_eff = min(vel, 0.0) if at_hi else (max(vel, 0.0) if at_lo else vel)
    acc = (area * (p1 - p2) - damping * v_eff - fd) * inv_mass
    if effects and f_static > 0.0:
        # friction (eq 2): stuck (mode 0), or sliding in the direction of the mode (Stribeck)
        if mode == 0.0:
            v_eff = 0.0
            acc = 0.0
        else:
            f_app = area * (p1 - p2) - fd
            w = v_eff * inv_v_stribeck
            f_fric = mode * (coulomb + stribeck_drop * math.exp(-(w * w)))
            acc = (f_app - damping * v_eff - f_fric) * inv_mass
    blocked = (v_eff == 0.0) & ((at_hi & (acc > 0.0)) | (at_lo & (acc < 0.0)))
    acc = 0.0 if blocked else acc
    # chamber volumes with the dead-volume floor
    x_c = min(max(pos, -x_stop), x_stop)
    raw1 = v10 + area * x_c
    raw2 = v20 - area * x_c
    v1 = max(raw1, v_dead)
    v2 = max(raw2, v_dead)
    dv1 = area * v_eff if raw1 > v_dead else 0.0
    dv2 = -area * v_eff if raw2 > v_dead else 0.0
    # valve: four metering edges (eq 6), with overlap and unequal gains on the effects path;
    # the supply edges take the reservoir pressure where there is a reservoir
    xv_c = min(max(xv, -xv_max), xv_max)
    reservoir = effects and inv_supply_volume > 0.0
    p_up = pr if reservoir else p_supply
    if effects:
        open_pos = max(xv_c - x_overlap, 0.0) + x_leak
        open_neg = retract_gain * max(-xv_c - x_overlap, 0.0) + x_leak
    else:
        open_pos = max(xv_c, 0.0) + x_leak
        open_neg = max(-xv_c, 0.0) + x_leak
    in1 = _orifice_flow(p_up, p1, open_pos, p_crit, inv_span, r_lin, reg_slope, reg_curv,
                        flow_coeff)
    in2 = _orifice_flow(p_up, p2, open_neg, p_crit, inv_span, r_lin, reg_slope, reg_curv,
                        flow_coeff)
    m1 = in1 - _orifice_flow(p1, p_atm, open_neg, p_crit, inv_span, r_lin, reg_slope, reg_curv,
                             flow_coeff)
    m2 = in2 - _orifice_flow(p2, p_atm, open_pos, p_crit, inv_span, r_lin, reg_slope, reg_curv,
                             flow_coeff)
    if effects and leak_g > 0.0:
        # laminar null leakage across every metering edge
        m1 = m1 + leak_g * ((p_up - p1) - (p1 - p_atm))
        m2 = m2 + leak_g * ((p_up - p2) - (p2 - p_atm))
    dpr = 0.0
    if reservoir:
        # supply reservoir: inflow through the line from Ps, the valve's supply-side draw
        drawn = in1 + in2
        if leak_g > 0.0:
            drawn = drawn + leak_g * ((pr - p1) + (pr - p2))
        dpr = gamma_r_t * (supply_g * (p_supply - pr) - drawn) * inv_supply_volume
        dpr = 0.0 if ((pr >= p_supply) & (dpr > 0.0)) | ((pr <= p_atm) & (dpr < 0.0)) else dpr
    # chambers (eqs 3-4, corrected work term), ideal relief at Ps and Patm
    dp1 = (gamma_r_t * m1 - alpha_gamma * p1 * dv1) / v1
    dp2 = (gamma_r_t * m2 - alpha_gamma * p2 * dv2) / v2
    dp1 = 0.0 if ((p1 >= p_supply) & (dp1 > 0.0)) | ((p1 <= p_atm) & (dp1 < 0.0)) else dp1
    dp2 = 0.0 if ((p2 >= p_supply) & (dp2 > 0.0)) | ((p2 <= p_atm) & (dp2 < 0.0)) else dp2
    # spool (eq 5)
    return v_eff, acc, dp1, dp2, (spool_gain * u - xv) * inv_tau_v, dpr


@numba.njit(cache=True, inline='always', error_model='numpy')
def _rk4_substep(x0: float, x1: float, x2: float, x3: float, x4: float, x5: float, u: float,
                 fd: float, k: tuple[float, ...], h: float, effects: bool
                 ) -> tuple[float, float, float, float, float, float]:  # pragma: no cover
    """One RK4 substep of ``h`` [s] from the state ``(x0..x5)``, then the projection of
    :func:`pneu_plant_sim.model.project`. On the effects path the friction mode of the start
    state is held over the substep and the sticking of :func:`pneu_plant_sim.model.stick`
    follows the projection. The reservoir pressure ``x5`` is integrated only on the effects
    path of a set with a reservoir; otherwise it is ``Ps``."""
    hh = 0.5 * h
    h6 = h / 6.0
    mode = _friction_mode(x0, x1, x2, x3, fd, k) if effects else 0.0
    a0, a1, a2, a3, a4, a5 = _rhs(x0, x1, x2, x3, x4, x5, u, fd, k, effects, mode)
    b0, b1, b2, b3, b4, b5 = _rhs(x0 + hh * a0, x1 + hh * a1, x2 + hh * a2, x3 + hh * a3,
                                  x4 + hh * a4, x5 + hh * a5, u, fd, k, effects, mode)
    c0, c1, c2, c3, c4, c5 = _rhs(x0 + hh * b0, x1 + hh * b1, x2 + hh * b2, x3 + hh * b3,
                                  x4 + hh * b4, x5 + hh * b5, u, fd, k, effects, mode)
    e0, e1, e2, e3, e4, e5 = _rhs(x0 + h * c0, x1 + h * c1, x2 + h * c2, x3 + h * c3,
                                  x4 + h * c4, x5 + h * c5, u, fd, k, effects, mode)
    x0 += h6 * (a0 + 2.0 * (b0 + c0) + e0)
    x1 += h6 * (a1 + 2.0 * (b1 + c1) + e1)
    x2 += h6 * (a2 + 2.0 * (b2 + c2) + e2)
    x3 += h6 * (a3 + 2.0 * (b3 + c3) + e3)
    x4 += h6 * (a4 + 2.0 * (b4 + c4) + e4)
    x_stop, xv_max, p_supply, p_atm = k[0], k[7], k[9], k[10]
    x1 = min(x1, 0.0) if x0 >= x_stop else (max(x1, 0.0) if x0 <= -x_stop else x1)
    x0 = min(max(x0, -x_stop), x_stop)
    x2 = min(max(x2, p_atm), p_supply)
    x3 = min(max(x3, p_atm), p_supply)
    x4 = min(max(x4, -xv_max), xv_max)
    if effects and k[30] > 0.0:
        x5 = min(max(x5 + h6 * (a5 + 2.0 * (b5 + c5) + e5), p_atm), p_supply)
    else:
        x5 = p_supply
    if effects:
        f_static, v_stick = k[24], k[26]
        if f_static > 0.0 and (abs(x1) <= v_stick or x1 * mode < 0.0) \
                and abs(k[1] * (x2 - x3) - fd) <= f_static:
            x1 = 0.0
    return x0, x1, x2, x3, x4, x5


@numba.njit(cache=True, inline='always', error_model='numpy')
def _saturated(u: float, fd: float, u_max: float) -> tuple[float, float]:  # pragma: no cover
    """Inputs saturated to ``+-u_max`` [V] and ``+-FD_MAX`` [N]; NaN counts as 0."""
    u = 0.0 if not (u == u) else u
    fd = 0.0 if not (fd == fd) else fd
    return min(max(u, -u_max), u_max), min(max(fd, -FD_MAX), FD_MAX)


@numba.njit(cache=True, error_model='numpy')
def advance_one(state: np.ndarray, u: float, fd: float, table: np.ndarray, h: float,
                n: int) -> None:  # pragma: no cover
    """Advance one state (6,) in place by ``n`` RK4 substeps of ``h`` [s], ``u`` [V] and
    ``fd`` [N] held; ``table`` (N_CONSTANTS, 1). ``state[5]`` is the supply reservoir
    pressure (``Ps`` with the ideal supply)."""
    k = _constants(table, 0)
    u, fd = _saturated(u, fd, k[21])
    x0, x1, x2, x3, x4, x5 = state[0], state[1], state[2], state[3], state[4], state[5]
    if table[K_EFFECTS, 0] != 0.0:
        for _ in range(n):
            x0, x1, x2, x3, x4, x5 = _rk4_substep(x0, x1, x2, x3, x4, x5, u, fd, k, h, True)
    else:  # the paper's path: the reservoir is not read, it stays at Ps
        for _ in range(n):
            x0, x1, x2, x3, x4, _ = _rk4_substep(x0, x1, x2, x3, x4, 0.0, u, fd, k, h, False)
        x5 = k[9]
    state[0], state[1], state[2], state[3], state[4], state[5] = x0, x1, x2, x3, x4, x5


@numba.njit(cache=True, error_model='numpy')
def _advance_batch(states: np.ndarray, u: np.ndarray, fd: np.ndarray, table: np.ndarray,
                   h: float, n: int) -> None:  # pragma: no cover
    """Advance ``states`` (6, B) in place by ``n`` RK4 substeps, batch loop innermost (SIMD).

    A batch in which no set has an optional effect runs the paper's path; otherwise every set
    runs the effects path (an effect that is off there has zero coefficients). The paper's
    path neither reads nor writes the reservoir row inside its loop (it sets it to ``Ps``
    after): a sixth row of loads and stores there stopped LLVM from vectorizing the loop
    (measured: no packed instructions, 3 to 5 times slower at B = 256)."""
    n_sets = states.shape[1]
    u_sat = np.empty(n_sets)
    fd_sat = np.empty(n_sets)
    effects = False
    for b in range(n_sets):
        u_sat[b], fd_sat[b] = _saturated(u[b], fd[b], table[K_U_MAX, b])
        effects = effects or table[K_EFFECTS, b] != 0.0
    if effects:
        for _ in range(n):
            for b in range(n_sets):
                (states[0, b], states[1, b], states[2, b], states[3, b], states[4, b],
                 states[5, b]) = _rk4_substep(
                    states[0, b], states[1, b], states[2, b], states[3, b], states[4, b],
                    states[5, b], u_sat[b], fd_sat[b], _constants(table, b), h, True)
    else:
        for _ in range(n):
            for b in range(n_sets):
                (states[0, b], states[1, b], states[2, b], states[3, b], states[4, b],
                 _) = _rk4_substep(
                    states[0, b], states[1, b], states[2, b], states[3, b], states[4, b],
                    0.0, u_sat[b], fd_sat[b], _constants(table, b), h, False)
        for b in range(n_sets):
            states[N_STATE, b] = table[K_P_SUPPLY, b]


@numba.njit(cache=True, inline='always', error_model='numpy')
def _load(x: np.ndarray, table: np.ndarray, states: np.ndarray) -> None:  # pragma: no cover
    """States (6, B) from rows of ``x`` (B, 5 or 6); 5 columns: the reservoir at ``Ps``."""
    n_cols = x.shape[1]
    for b in range(x.shape[0]):
        for i in range(n_cols):
            states[i, b] = x[b, i]
        if n_cols == N_STATE:
            states[N_STATE, b] = table[K_P_SUPPLY, b]


@numba.njit(cache=True, error_model='numpy')
def step_batch_kernel(x: np.ndarray, u: np.ndarray, fd: np.ndarray, table: np.ndarray,
                      h: float, n: int, out: np.ndarray) -> None:  # pragma: no cover
    """One control period for B trajectories: ``x`` (B, 5 or 6), ``u`` and ``fd`` (B,),
    ``table`` (N_CONSTANTS, B); writes ``out`` (same shape as ``x``; may be ``x``)."""
    n_sets = x.shape[0]
    states = np.empty((N_STATE_SUPPLY, n_sets))
    _load(x, table, states)
    _advance_batch(states, u, fd, table, h, n)
    for b in range(n_sets):
        for i in range(x.shape[1]):
            out[b, i] = states[i, b]


@numba.njit(cache=True, error_model='numpy')
def simulate_kernel(x0: np.ndarray, u: np.ndarray, fd: np.ndarray, table: np.ndarray,
                    h: float, n: int, out: np.ndarray) -> None:  # pragma: no cover
    """Whole open-loop runs: ``x0`` (B, C), C = 5 or 6, ``u`` and ``fd`` (N, B) per period,
    ``table`` (N_CONSTANTS, B); writes the states at the period boundaries to ``out``
    (B, N + 1, C)."""
    n_sets = x0.shape[0]
    n_periods = u.shape[0]
    n_cols = x0.shape[1]
    states = np.empty((N_STATE_SUPPLY, n_sets))
    _load(x0, table, states)
    for b in range(n_sets):
        for i in range(n_cols):
            out[b, 0, i] = states[i, b]
    for t in range(n_periods):
        _advance_batch(states, u[t], fd[t], table, h, n)
        for b in range(n_sets):
            for i in range(n_cols):
                out[b, t + 1, i] = states[i, b]


@numba.njit(cache=True, error_model='numpy')
def _rhs_rows(x: np.ndarray, u: np.ndarray, fd: np.ndarray, table: np.ndarray,
              out: np.ndarray) -> None:  # pragma: no cover
    """:func:`_rhs` of each row of ``x`` (B, 5 or 6) with its set's constants; into ``out``
    (same shape; 5 columns: the reservoir at ``Ps``, its derivative dropped)."""
    for b in range(x.shape[0]):
        k = _constants(table, b)
        ub, fb = _saturated(u[b], fd[b], k[21])
        mode = _friction_mode(x[b, 0], x[b, 1], x[b, 2], x[b, 3], fb, k)
        pr = x[b, N_STATE] if x.shape[1] == N_STATE_SUPPLY else k[9]
        d0, d1, d2, d3, d4, d5 = _rhs(
            x[b, 0], x[b, 1], x[b, 2], x[b, 3], x[b, 4], pr, ub, fb, k,
            table[K_EFFECTS, b] != 0.0, mode)
        out[b, 0], out[b, 1], out[b, 2], out[b, 3], out[b, 4] = d0, d1, d2, d3, d4
        if x.shape[1] == N_STATE_SUPPLY:
            out[b, N_STATE] = d5


def rhs_compiled(x: np.ndarray, u: np.ndarray, fd: np.ndarray, table: np.ndarray
                 ) -> np.ndarray:
    """The compiled right-hand side on B states: ``[x', v', P1', P2', xv']``, shape (B, 5)
    (and ``Pr'`` for 6-column states).

    Parameters
    ----------
    x : ndarray (B, 5) or (B, 6)
        States ``[x [m], v [m/s], P1 [Pa abs], P2 [Pa abs], xv [m]]``, with the supply
        reservoir pressure ``Pr`` [Pa abs] as a sixth column.
    u, fd : ndarray (B,)
        Valve voltages [V] and disturbance forces [N] (saturated here, as in every period).
    table : ndarray (N_CONSTANTS, B)
        ``ParamArrays.derived_t`` of the B parameter sets.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty_like(x)
    _rhs_rows(x, np.ascontiguousarray(u, dtype=np.float64),
              np.ascontiguousarray(fd, dtype=np.float64), table, out)
    return out
