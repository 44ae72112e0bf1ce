"""Compiled (numba) engine of :class:`~it2flc_controller.controller.BatchController`.

One call of :func:`batch_step` is one control step of ``B`` members, with the equations of
:mod:`it2flc_controller.controller` (module docstring, README "Controller equations") in the
same order of floating-point operations as the reference engine: fuzzy sets and merged firing
levels as :func:`~it2flc_controller.rules.compiled_eval_batch`, the exact switch-point type
reduction over the five sorted levels, PD/PID, back-calculation anti-windup (only for members
with an integral state, ``Ka Ki != 0``; a PD's ``w`` stays exactly 0) and the pressure-feedback
washout. The two engines differ only where the compiled ``exp`` and
``numpy.exp`` round differently (relative 1e-15 on the command, 1e-12 in the tests).

This module is the controller core's fast path, not a second controller: the constants come
from :func:`~it2flc_controller.controller.fls_from_config` and
:meth:`~it2flc_controller.rules.IT2FLS.compile` (:func:`pack_constants`), and the offline
tools reach it only through ``BatchController(configs, engine='fast')``.

Array layouts (all float64 C-contiguous unless noted; ``B`` members):

* ``inp`` (5, B): rows ``t_s`` [s], ``r`` [m], ``y`` [m], ``p1`` [Pa], ``p2`` [Pa];
* ``cst`` (16, B): rows ``kp, kd, ka, ki, kt, tau_d, universe_min, universe_max, u_min,
  u_max, k_pf, tau_w, piston_area_m2, is_pid, back_calculation, derivative_on_measurement``
  (the last three 0/1);
* ``fls`` (28, B): rows ``c1`` (3), ``k1u`` (3), ``k1l`` (3), ``c2`` (3), ``k2u`` (3),
  ``k2l`` (3), ``y_l`` (5, ascending), ``y_u`` (5, descending) of the compiled system;
* ``order_l``, ``order_u`` (B, 5) intp: level index of each sorted position;
* ``state`` (16, B): rows ``t_prev, y_prev, r_prev, de, force, force_hp, w, has_prev`` and the
  last output ``command, cmd_unsat, saturated, error, error_rate, z_lower, z_upper,
  pressure_term`` (``has_prev = 0`` after a reset: no ``dt`` yet);
* ``out`` (7, B) and ``out_sat`` (B,) bool: the step's output, rows as ``state[8:16]``
  without ``saturated``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

import numba
import numpy as np

from .rules import CompiledFLS, stack_compiled

if TYPE_CHECKING:
    from .controller import ControllerConfig

__all__ = ['N_CST', 'N_FLS', 'N_IN', 'N_OUT', 'N_STATE', 'FastConstants', 'batch_step',
           'pack_constants', 'reset_state']

N_IN = 5
N_CST = 16
N_FLS = 28
N_STATE = 16
N_OUT = 7

# state rows
_T, _Y, _R, _D, _F, _FHP, _W, _HAS = 0, 1, 2, 3, 4, 5, 6, 7
_LAST = 8  # last output: command, unsat, saturated, e, de, zl, zr, pt


class FastConstants(NamedTuple):
    """Per-member constant arrays of :func:`batch_step` (layouts in the module docstring)."""

    cst: np.ndarray
    fls: np.ndarray
    order_l: np.ndarray
    order_u: np.ndarray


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
    from .controller import fls_from_config

    cache: dict[int, CompiledFLS] = {}
    compiled: list[CompiledFLS] = []
    for c in configs:
        key = id(c)
        if key not in cache:
            cache[key] = fls_from_config(c).compile()
        compiled.append(cache[key])
    s = stack_compiled(compiled)
    fls = np.ascontiguousarray(np.concatenate(
        [s.c1, s.k1u, s.k1l, s.c2, s.k2u, s.k2l, s.y_l, s.y_u], axis=1).T, dtype=np.float64)
    cst = np.ascontiguousarray(np.array(
        [[c.kp, c.kd, c.ka, c.ki, c.kt, c.tau_d, c.universe_min, c.universe_max, c.u_min,
          c.u_max, c.k_pf, c.tau_w, c.piston_area_m2, float(c.controller_type == 'pid'),
          float(c.antiwindup_strategy == 'back_calculation'),
          float(c.derivative_on == 'measurement')] for c in configs],
        dtype=np.float64).T)
    return FastConstants(cst, fls, np.ascontiguousarray(s.order_l, dtype=np.intp),
                         np.ascontiguousarray(s.order_u, dtype=np.intp))


def reset_state(state: np.ndarray, mask: np.ndarray | None = None) -> None:
    """Forget filter, integrator and time of all members or of those where ``mask`` is true.

    The last output (rows 8-15) is kept: it is read again only after a step with a ``dt``.
    """
    if mask is None:
        state[:] = 0.0
    else:
        state[:_LAST, mask] = 0.0


@numba.njit(cache=True, error_model='numpy', nogil=True)
def batch_step(inp: np.ndarray, cst: np.ndarray, fls: np.ndarray, order_l: np.ndarray,
               order_u: np.ndarray, state: np.ndarray, out: np.ndarray,
               out_sat: np.ndarray) -> int:  # pragma: no cover - compiled
    """One control step of every member (compiled; layouts in the module docstring).

    Validates first and changes nothing on an error: returns ``i + 1`` for the first member
    ``i`` with a non-finite input, else ``-(i + 1)`` for the first whose time went backwards;
    otherwise updates ``state``, writes ``out`` and ``out_sat`` and returns 0. Members with
    ``dt == 0`` (after a first step) output their last output and keep their state.
    """
    nb = inp.shape[1]
    backwards = -1
    for b in range(nb):
        for i in range(5):
            if not math.isfinite(inp[i, b]):
                return b + 1
        if backwards < 0 and state[_HAS, b] != 0.0 and inp[0, b] - state[_T, b] < 0.0:
            backwards = b
    if backwards >= 0:
        return -(backwards + 1)
    fl = np.empty(5)
    fu = np.empty(5)
    for b in range(nb):
        t = inp[0, b]
        r = inp[1, b]
        y = inp[2, b]
        first = state[_HAS, b] == 0.0
        dt = 0.0 if first else t - state[_T, b]
        if not first and dt == 0.0:
            out[0, b] = state[_LAST, b]
            out[1, b] = state[_LAST + 1, b]
            out_sat[b] = state[_LAST + 2, b] != 0.0
            for j in range(2, 7):
                out[j, b] = state[_LAST + 1 + j, b]
            continue
        e = r - y
        force = cst[12, b] * (inp[3, b] - inp[4, b])
        pid = cst[13, b] != 0.0
        # an integral state only with a nonzero integral gain Ka Ki (a PD has none)
        integ = pid and cst[2, b] * cst[3, b] != 0.0
        w = state[_W, b] if integ else 0.0
        if first:
            d = 0.0
            fhp = 0.0
        else:
            if cst[15, b] != 0.0:
                ds = state[_Y, b] - y
            else:
                ds = e - (state[_R, b] - state[_Y, b])
            d = (cst[5, b] * state[_D, b] + ds) / (cst[5, b] + dt)
            fhp = cst[11, b] / (cst[11, b] + dt) * (state[_FHP, b] + force - state[_F, b])
            if integ:
                w = w + dt * cst[2, b] * cst[3, b] * e
                if cst[14, b] != 0.0:
                    g = min(cst[4, b] * dt, 1.0)
                    w = w + g * (state[_LAST, b] - state[_LAST + 1, b])
        if pid:
            zl = math.nan
            zr = math.nan
            core = cst[2, b] * (cst[0, b] * e + cst[1, b] * d) + w
        else:
            x1 = min(max(cst[0, b] * e, cst[6, b]), cst[7, b])
            x2 = min(max(cst[1, b] * d, cst[6, b]), cst[7, b])
            q0 = x1 - fls[0, b]
            q1 = x1 - fls[1, b]
            q2 = x1 - fls[2, b]
            q0 = q0 * q0
            q1 = q1 * q1
            q2 = q2 * q2
            au0 = math.exp(-q0 * fls[3, b])
            au1 = math.exp(-q1 * fls[4, b])
            au2 = math.exp(-q2 * fls[5, b])
            al0 = math.exp(-q0 * fls[6, b])
            al1 = math.exp(-q1 * fls[7, b])
            al2 = math.exp(-q2 * fls[8, b])
            q0 = x2 - fls[9, b]
            q1 = x2 - fls[10, b]
            q2 = x2 - fls[11, b]
            q0 = q0 * q0
            q1 = q1 * q1
            q2 = q2 * q2
            bu0 = math.exp(-q0 * fls[12, b])
            bu1 = math.exp(-q1 * fls[13, b])
            bu2 = math.exp(-q2 * fls[14, b])
            bl0 = math.exp(-q0 * fls[15, b])
            bl1 = math.exp(-q1 * fls[16, b])
            bl2 = math.exp(-q2 * fls[17, b])
            # firing of the five merged levels (rules with the same consequent summed)
            fu[0] = au0 * bu0
            fu[1] = au0 * bu1 + au1 * bu0
            fu[2] = au0 * bu2 + au1 * bu1 + au2 * bu0
            fu[3] = au1 * bu2 + au2 * bu1
            fu[4] = au2 * bu2
            fl[0] = al0 * bl0
            fl[1] = al0 * bl1 + al1 * bl0
            fl[2] = al0 * bl2 + al1 * bl1 + al2 * bl0
            fl[3] = al1 * bl2 + al2 * bl1
            fl[4] = al2 * bl2
            # z_l: levels ascending by lower end; start from all lower firings, switch one
            # level at a time to its upper firing, keep the minimum (exact switch points)
            num = 0.0
            den = 0.0
            for j in range(5):
                q = order_l[b, j]
                num += fl[q] * fls[18 + j, b]
                den += fl[q]
            zl = num / den if den > 0.0 else math.inf
            for j in range(5):
                q = order_l[b, j]
                dd = fu[q] - fl[q]
                num += dd * fls[18 + j, b]
                den += dd
                if den > 0.0:
                    v = num / den
                    if v < zl:
                        zl = v
            # z_r: levels descending by upper end, keep the maximum
            num = 0.0
            den = 0.0
            for j in range(5):
                q = order_u[b, j]
                num += fl[q] * fls[23 + j, b]
                den += fl[q]
            zr = num / den if den > 0.0 else -math.inf
            for j in range(5):
                q = order_u[b, j]
                dd = fu[q] - fl[q]
                num += dd * fls[23 + j, b]
                den += dd
                if den > 0.0:
                    v = num / den
                    if v > zr:
                        zr = v
            if zl == math.inf:  # no rule fires: 0 V
                zl = 0.0
                zr = 0.0
            core = cst[2, b] * (0.5 * (zl + zr))
        pt = cst[10, b] * fhp
        u = core - pt
        c = min(max(u, cst[8, b]), cst[9, b])
        sat = c != u
        out[0, b] = c
        out[1, b] = u
        out_sat[b] = sat
        out[2, b] = e
        out[3, b] = d
        out[4, b] = zl
        out[5, b] = zr
        out[6, b] = pt
        state[_T, b] = t
        state[_Y, b] = y
        state[_R, b] = r
        state[_D, b] = d
        state[_F, b] = force
        state[_FHP, b] = fhp
        state[_W, b] = w
        state[_HAS, b] = 1.0
        state[_LAST, b] = c
        state[_LAST + 1, b] = u
        state[_LAST + 2, b] = 1.0 if sat else 0.0
        state[_LAST + 3, b] = e
        state[_LAST + 4, b] = d
        state[_LAST + 5, b] = zl
        state[_LAST + 6, b] = zr
        state[_LAST + 7, b] = pt
    return 0
