"""Compiled (numba) engine of :class:`~it2flc_controller.control.batch.BatchController`.

One call of :func:`batch_step` is one control step of ``B`` members, with the equations of
:mod:`it2flc_controller.control.controller` (module docstring, README "Controller equations")
in the same order of floating-point operations as the reference engine: the fuzzy part is
:func:`~it2flc_controller.fuzzy.compiled.evaluate_levels` compiled here (the same source the
scalar controller runs as Python; the numpy twin is
:func:`~it2flc_controller.fuzzy.compiled.compiled_eval_batch`), then PD/PID, the integral term
of every type with its back-calculation anti-windup (only for members with an integral state,
``Ka Ki != 0``; a PD's or PD-like FLC's ``w`` stays exactly 0), the pressure-feedback
washout and the friction and overlap compensation. The two engines differ only where the
compiled ``exp`` and ``numpy.exp`` round differently (relative 1e-15 on the command, 1e-12 in
the tests).

This module is the controller core's fast path, not a second controller: the constants come
from :func:`~it2flc_controller.control.controller.controller_constants`
(:func:`pack_constants`), and the offline tools reach it only through
``BatchController(configs, engine='fast')``.

Array layouts (all float64 C-contiguous unless noted; ``B`` members; row indices are the
``IN_*``, ``MEMBER_*``, ``STATE_*`` and ``OUT_*`` constants below):

* ``inp`` (5, B): rows ``t_s`` [s], ``r`` [m], ``y`` [m], ``p1`` [Pa], ``p2`` [Pa];
* ``members`` (30, B): rows ``kp, kd, ka, ki, kt, tau_d, universe_min, universe_max, u_min,
  u_max, k_pf, tau_w, piston_area_m2, is_pid, back_calculation, derivative_on_measurement``
  (these three 0/1), then the compensation ``u_overlap, u_overlap_band, e_rest, e_rest_hyst,
  k_rest, e_fine, kd_fine, u_breakaway, hold_share, v_stall, stall_rate, a_brake, k_brake,
  u_fine_max``;
* ``level_tables`` (B, 28): row ``b`` is member ``b``'s
  :func:`~it2flc_controller.fuzzy.compiled.level_table`;
* ``order_lower``, ``order_upper`` (B, 5) intp: level index of each sorted position;
* ``state`` (19, B): rows ``t_prev, y_prev, r_prev, error_rate, force, force_hp, integral,
  has_prev, rest, force_entry, stall`` and the last output ``command, cmd_unsat, saturated, error,
  error_rate, z_lower, z_upper, pressure_term`` (``has_prev = 0`` after a reset: no ``dt``
  yet; ``rest`` 1 in the rest zone; ``force_entry`` the force at the last rest-zone entry;
  ``stall`` the stall ramp [V]);
* ``out`` (7, B) and ``out_saturated`` (B,) bool: the step's output, rows as the last output
  in ``state`` without ``saturated``.

Numba's on-disk cache (``cache=True``) tracks only this file: after editing
:func:`~it2flc_controller.fuzzy.compiled.evaluate_levels`, touch this file (or remove its
``__pycache__``) so that :func:`batch_step` is recompiled with it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numba
import numpy as np

from ..fuzzy.compiled import evaluate_levels
from .config import ControllerConfig
from .controller import ControllerConstants, controller_constants

__all__ = ['N_IN', 'N_MEMBER', 'N_OUT', 'N_STATE', 'FastConstants', 'batch_step',
           'pack_constants', 'reset_state']

# rows of ``inp``
IN_T, IN_R, IN_Y, IN_P1, IN_P2 = 0, 1, 2, 3, 4
N_IN = 5
# rows of ``members``
(MEMBER_KP, MEMBER_KD, MEMBER_KA, MEMBER_KI, MEMBER_KT, MEMBER_TAU_D, MEMBER_UNIVERSE_MIN,
 MEMBER_UNIVERSE_MAX, MEMBER_U_MIN, MEMBER_U_MAX, MEMBER_K_PF, MEMBER_TAU_W,
 MEMBER_PISTON_AREA, MEMBER_IS_PID, MEMBER_BACK_CALCULATION,
 MEMBER_DERIVATIVE_ON_MEASUREMENT, MEMBER_U_OVERLAP, MEMBER_U_OVERLAP_BAND, MEMBER_E_REST,
 MEMBER_E_REST_HYST, MEMBER_K_REST, MEMBER_E_FINE, MEMBER_KD_FINE,
 MEMBER_U_BREAKAWAY, MEMBER_HOLD_SHARE, MEMBER_V_STALL, MEMBER_STALL_RATE,
 MEMBER_A_BRAKE, MEMBER_K_BRAKE, MEMBER_U_FINE_MAX) = range(30)
N_MEMBER = 30
# rows of ``state``: filter and integrator states, then the last output
(STATE_T_PREV, STATE_Y_PREV, STATE_R_PREV, STATE_ERROR_RATE, STATE_FORCE, STATE_FORCE_HP,
 STATE_INTEGRAL, STATE_HAS_PREV, STATE_REST, STATE_FORCE_ENTRY, STATE_STALL) = range(11)
STATE_LAST = 11  # first row of the last output; rows below it are reset
(STATE_LAST_COMMAND, STATE_LAST_CMD_UNSAT, STATE_LAST_SATURATED, STATE_LAST_ERROR,
 STATE_LAST_ERROR_RATE, STATE_LAST_Z_LOWER, STATE_LAST_Z_UPPER,
 STATE_LAST_PRESSURE_TERM) = range(STATE_LAST, STATE_LAST + 8)
N_STATE = 19
# rows of ``out``
(OUT_COMMAND, OUT_CMD_UNSAT, OUT_ERROR, OUT_ERROR_RATE, OUT_Z_LOWER, OUT_Z_UPPER,
 OUT_PRESSURE_TERM) = range(7)
N_OUT = 7

_evaluate_levels = numba.njit(cache=True, error_model='numpy', nogil=True)(evaluate_levels)


class FastConstants(NamedTuple):
    """Per-member constant arrays of :func:`batch_step` (layouts in the module docstring)."""

    members: np.ndarray
    level_tables: np.ndarray
    order_lower: np.ndarray
    order_upper: np.ndarray


def pack_constants(configs: Sequence[ControllerConfig]) -> FastConstants:
    """Constant arrays of ``configs`` (validated records); a config object repeated in the
    sequence is compiled once.

    Parameters
    ----------
    configs : sequence of ControllerConfig
        One per member, length B >= 1.

    Returns
    -------
    FastConstants
    """
    cache: dict[int, ControllerConstants] = {}
    constants: list[ControllerConstants] = []
    for c in configs:
        key = id(c)
        if key not in cache:
            cache[key] = controller_constants(c)
        constants.append(cache[key])
    members = np.ascontiguousarray(np.array(
        [[k.kp, k.kd, k.ka, k.ki, k.kt, k.tau_d, k.universe_min, k.universe_max, k.u_min,
          k.u_max, k.k_pf, k.tau_w, k.piston_area_m2, float(k.is_pid),
          float(k.back_calculation), float(k.derivative_on_measurement), k.u_overlap,
          k.u_overlap_band, k.e_rest, k.e_rest_hyst, k.k_rest, k.e_fine, k.kd_fine,
          k.u_breakaway, k.hold_share, k.v_stall, k.stall_rate,
          k.a_brake, k.k_brake, k.u_fine_max]
         for k in constants],
        dtype=np.float64).T)
    level_tables = np.array([k.level_tables[0] for k in constants], dtype=np.float64)
    order_lower = np.array([k.fls.order_lower for k in constants], dtype=np.intp)
    order_upper = np.array([k.fls.order_upper for k in constants], dtype=np.intp)
    return FastConstants(members, level_tables, order_lower, order_upper)


def reset_state(state: np.ndarray, mask: np.ndarray | None = None) -> None:
    """Forget filter, integrator and time of all members or of those where ``mask`` is true.

    The last output (rows ``STATE_LAST`` on) is kept: it is read again only after a step
    with a ``dt``.
    """
    if mask is None:
        state[:] = 0.0
    else:
        state[:STATE_LAST, mask] = 0.0


@numba.njit(cache=True, error_model='numpy', nogil=True)
def batch_step(inp: np.ndarray, members: np.ndarray, level_tables: np.ndarray,
               order_lower: np.ndarray, order_upper: np.ndarray, state: np.ndarray,
               out: np.ndarray, out_saturated: np.ndarray) -> int:  # pragma: no cover - compiled
    """One control step of every member (compiled; layouts in the module docstring).

    Validates first and changes nothing on an error: returns ``i + 1`` for the first member
    ``i`` with a non-finite input, else ``-(i + 1)`` for the first whose time went backwards;
    otherwise updates ``state``, writes ``out`` and ``out_saturated`` and returns 0. Members
    with ``dt == 0`` (after a first step) output their last output and keep their state.
    """
    n_members = inp.shape[1]
    backwards = -1
    for b in range(n_members):
        for i in range(N_IN):
            if not math.isfinite(inp[i, b]):
                return b + 1
        if (backwards < 0 and state[STATE_HAS_PREV, b] != 0.0
                and inp[IN_T, b] - state[STATE_T_PREV, b] < 0.0):
            backwards = b
    if backwards >= 0:
        return -(backwards + 1)
    f_lower = np.empty(5)  # work space of the fuzzy part
    f_upper = np.empty(5)
    for b in range(n_members):
        t = inp[IN_T, b]
        r = inp[IN_R, b]
        y = inp[IN_Y, b]
        first = state[STATE_HAS_PREV, b] == 0.0
        dt = 0.0 if first else t - state[STATE_T_PREV, b]
        if not first and dt == 0.0:  # hold: the last output, state unchanged
            out[OUT_COMMAND, b] = state[STATE_LAST_COMMAND, b]
            out[OUT_CMD_UNSAT, b] = state[STATE_LAST_CMD_UNSAT, b]
            out_saturated[b] = state[STATE_LAST_SATURATED, b] != 0.0
            out[OUT_ERROR, b] = state[STATE_LAST_ERROR, b]
            out[OUT_ERROR_RATE, b] = state[STATE_LAST_ERROR_RATE, b]
            out[OUT_Z_LOWER, b] = state[STATE_LAST_Z_LOWER, b]
            out[OUT_Z_UPPER, b] = state[STATE_LAST_Z_UPPER, b]
            out[OUT_PRESSURE_TERM, b] = state[STATE_LAST_PRESSURE_TERM, b]
            continue
        kp = members[MEMBER_KP, b]
        kd = members[MEMBER_KD, b]
        ka = members[MEMBER_KA, b]
        tau_d = members[MEMBER_TAU_D, b]
        tau_w = members[MEMBER_TAU_W, b]
        e = r - y
        force = members[MEMBER_PISTON_AREA, b] * (inp[IN_P1, b] - inp[IN_P2, b])
        is_pid = members[MEMBER_IS_PID, b] != 0.0
        # an integral state (any type) only with a nonzero integral gain Ka Ki (a PD has none)
        has_integral = ka * members[MEMBER_KI, b] != 0.0
        w = state[STATE_INTEGRAL, b] if has_integral else 0.0
        e_rest = members[MEMBER_E_REST, b]
        rest = False  # rest zone with hysteresis (off for e_rest = 0)
        force_entry = state[STATE_FORCE_ENTRY, b]
        if e_rest > 0.0:
            if state[STATE_REST, b] != 0.0:
                rest = abs(e) <= e_rest + members[MEMBER_E_REST_HYST, b]
            else:
                rest = abs(e) < e_rest
                if rest:  # entering the zone: the force the hold law refers to
                    force_entry = force
        if first:
            de = 0.0
            force_hp = 0.0
        else:
            if members[MEMBER_DERIVATIVE_ON_MEASUREMENT, b] != 0.0:
                ds = state[STATE_Y_PREV, b] - y
            else:
                ds = e - (state[STATE_R_PREV, b] - state[STATE_Y_PREV, b])
            de = (tau_d * state[STATE_ERROR_RATE, b] + ds) / (tau_d + dt)
            force_hp = tau_w / (tau_w + dt) * (state[STATE_FORCE_HP, b] + force
                                               - state[STATE_FORCE, b])
            if has_integral and not rest:  # frozen in the rest zone
                w = w + dt * ka * members[MEMBER_KI, b] * e
                if members[MEMBER_BACK_CALCULATION, b] != 0.0:
                    gain = min(members[MEMBER_KT, b] * dt, 1.0)
                    w = w + gain * (state[STATE_LAST_COMMAND, b]
                                    - state[STATE_LAST_CMD_UNSAT, b])
        if is_pid:
            z_l = math.nan
            z_r = math.nan
            core = ka * (kp * e + kd * de) + w
        else:
            lo = members[MEMBER_UNIVERSE_MIN, b]
            hi = members[MEMBER_UNIVERSE_MAX, b]
            x1 = min(max(kp * e, lo), hi)
            x2 = min(max(kd * de, lo), hi)
            z_l, z_r = _evaluate_levels(level_tables, b, order_lower, order_upper, x1, x2,
                                        f_lower, f_upper)
            core = ka * (0.5 * (z_l + z_r))
            if has_integral:  # the PID-like FLC
                core = core + w
        pressure_term = members[MEMBER_K_PF, b] * force_hp
        u = core - pressure_term
        stall = 0.0  # stall ramp [V] (0 in the rest zone and while moving)
        if rest:
            u = -(members[MEMBER_K_REST, b] * (force - members[MEMBER_HOLD_SHARE, b]
                                               * force_entry))
        else:
            k_brake = members[MEMBER_K_BRAKE, b]
            if k_brake > 0.0:  # braking curve: approach speed above sqrt(2 a_brake |e|)
                a2 = 2.0 * members[MEMBER_A_BRAKE, b]
                if e > 0.0:
                    excess = -de - math.sqrt(a2 * e)
                    if excess > 0.0:
                        u = u - k_brake * excess
                elif e < 0.0:
                    excess = de - math.sqrt(-a2 * e)
                    if excess > 0.0:
                        u = u + k_brake * excess
            kd_fine = members[MEMBER_KD_FINE, b]
            if kd_fine > 0.0 and abs(e) < members[MEMBER_E_FINE, b]:
                u_fine_max = members[MEMBER_U_FINE_MAX, b]
                if u_fine_max > 0.0:  # the damping term bounded to +-u_fine_max
                    u = u + min(max(kd_fine * de, -u_fine_max), u_fine_max)
                else:
                    u = u + kd_fine * de
            u_breakaway = members[MEMBER_U_BREAKAWAY, b]
            if u_breakaway > 0.0:
                if e > 0.0:
                    u = u + u_breakaway
                elif e < 0.0:
                    u = u - u_breakaway
            stall_rate = members[MEMBER_STALL_RATE, b]
            if stall_rate > 0.0:  # outside the fine zone
                if (abs(de) < members[MEMBER_V_STALL, b]
                        and abs(e) >= members[MEMBER_E_FINE, b]):
                    prev = state[STATE_STALL, b]
                    if e > 0.0:
                        stall = (prev if prev > 0.0 else 0.0) + stall_rate * dt
                    elif e < 0.0:
                        stall = (prev if prev < 0.0 else 0.0) - stall_rate * dt
                u = u + stall
        u_overlap = members[MEMBER_U_OVERLAP, b]
        if u_overlap > 0.0 and not rest:  # the hold law acts through the valve's overlap
            band = members[MEMBER_U_OVERLAP_BAND, b]
            if band > 0.0:
                ramp = min(max(u / band, -1.0), 1.0)
            else:
                ramp = 1.0 if u > 0.0 else (-1.0 if u < 0.0 else 0.0)
            u = u + u_overlap * ramp
        command = min(max(u, members[MEMBER_U_MIN, b]), members[MEMBER_U_MAX, b])
        saturated = command != u
        out[OUT_COMMAND, b] = command
        out[OUT_CMD_UNSAT, b] = u
        out_saturated[b] = saturated
        out[OUT_ERROR, b] = e
        out[OUT_ERROR_RATE, b] = de
        out[OUT_Z_LOWER, b] = z_l
        out[OUT_Z_UPPER, b] = z_r
        out[OUT_PRESSURE_TERM, b] = pressure_term
        state[STATE_T_PREV, b] = t
        state[STATE_Y_PREV, b] = y
        state[STATE_R_PREV, b] = r
        state[STATE_ERROR_RATE, b] = de
        state[STATE_FORCE, b] = force
        state[STATE_FORCE_HP, b] = force_hp
        state[STATE_INTEGRAL, b] = w
        state[STATE_HAS_PREV, b] = 1.0
        state[STATE_REST, b] = 1.0 if rest else 0.0
        state[STATE_FORCE_ENTRY, b] = force_entry
        state[STATE_STALL, b] = stall
        state[STATE_LAST_COMMAND, b] = command
        state[STATE_LAST_CMD_UNSAT, b] = u
        state[STATE_LAST_SATURATED, b] = 1.0 if saturated else 0.0
        state[STATE_LAST_ERROR, b] = e
        state[STATE_LAST_ERROR_RATE, b] = de
        state[STATE_LAST_Z_LOWER, b] = z_l
        state[STATE_LAST_Z_UPPER, b] = z_r
        state[STATE_LAST_PRESSURE_TERM, b] = pressure_term
    return 0
