"""Fixed-step integration of the plant with a zero-order hold of the valve voltage.

The valve voltage ``u`` and the disturbance ``fd`` are held constant over each control period
``dt`` (default 1 ms); the period is split into ``n`` classic RK4 substeps of ``h = dt / n``,
each followed by :func:`pneu_plant_sim.model.project` (end stops, pressure bounds, spool stroke).

Step size. The fastest dynamics of the model are

* the valve, ``1/tau_v <= 278 1/s`` (tau_v >= 3.6 ms),
* the mechanical and pneumatic-spring modes, < 300 rad/s even at the dead-volume floor,
* the pressure-flow eigenvalue ``|dP'/dP| = gamma R T |dm/dP| / V``. Near pressure ratio 1 the
  exact eq (6) has an infinite slope; with the regularized region of width ``lin_width = 0.01``
  the slope is bounded, and the worst case (spool fully open, chamber at the ``V_dead`` floor)
  is :func:`pneu_plant_sim.model.flow_stiffness_bound` = 2.63e4 1/s at nominal.

RK4 is stable on the negative real axis for ``lambda h <= 2.785``, and its amplification factor
stays positive there (no sign-alternating chatter). :func:`choose_substeps` takes the smallest
``n`` with ``h <= H_ACCURACY = 100 us`` (``tau_v,min / 36``, for accuracy) and
``lambda_max h <= LAMBDA_H = 2`` (amplification <= 1/3 on the stiffest mode). At nominal and at
every Table 1 corner this gives ``n = 14`` substeps per 1 ms period (``h = 71.4 us``); the test
suite shows the error against a 10x finer reference.

Two implementations: a pure numpy batched path (:func:`step_batch_numpy`, the reference built
on :func:`pneu_plant_sim.model.rhs`) and a numba path (:func:`step_batch`, :class:`PlantStepper`,
:func:`simulate` with ``fast=True``) written independently from the same equations; the tests
compare them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence, Union

import numba
import numpy as np

from .errors import PlantError
from .model import (
    D_A, D_AG, D_B, D_CQ, D_GRT, D_INV_1MPCR, D_INV_M, D_INV_TAU, D_KV, D_PATM, D_PCR, D_PS,
    D_QC, D_RLIN, D_SLOPE, D_UMAX, D_V10, D_V20, D_VDEAD, D_XLEAK, D_XSTOP, D_XVMAX, FD_MAX,
    N_STATE, derived_constants, flow_stiffness_bound, initial_state, project, rhs)
from .params import ParamArrays, PlantParams, stack

__all__ = [
    'DT_DEFAULT',
    'H_ACCURACY',
    'LAMBDA_H',
    'Disturbance',
    'PlantStepper',
    'SensorModel',
    'choose_substeps',
    'simulate',
    'step_batch',
    'step_batch_numpy',
]

#: Default control period [s].
DT_DEFAULT = 1.0e-3
#: Largest substep allowed for accuracy [s] (tau_v,min / 36).
H_ACCURACY = 1.0e-4
#: Largest ``lambda_max h`` allowed on the stiffest pressure mode [-].
LAMBDA_H = 2.0

ParamsInput = Union[PlantParams, ParamArrays, Sequence[PlantParams]]


def choose_substeps(params: PlantParams | ParamArrays, dt: float = DT_DEFAULT) -> int:
    """Smallest number of RK4 substeps per period that is accurate and stable.

    ``n = max(ceil(dt / H_ACCURACY), ceil(dt lambda_max / LAMBDA_H))`` with ``lambda_max`` from
    :func:`pneu_plant_sim.model.flow_stiffness_bound` (largest over a batch).

    Examples
    --------
    >>> choose_substeps(PlantParams.nominal(), 1e-3)
    14
    """
    _check_dt(dt)
    lam = float(np.max(flow_stiffness_bound(params)))
    return max(1, math.ceil(dt / H_ACCURACY - 1e-9), math.ceil(dt * lam / LAMBDA_H - 1e-9))


def _check_dt(dt: float) -> None:
    if not isinstance(dt, (int, float)) or not math.isfinite(dt) or not 0.0 < dt <= 1.0:
        raise PlantError(f'dt = {dt!r} [s] must be a finite period in (0, 1]')


def _check_substeps(substeps: int) -> None:
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) \
            or not 1 <= substeps <= 100000:
        raise PlantError(f'substeps = {substeps!r} must be an integer in [1, 100000]')


# --------------------------------------------------------------------------------------------
# numba fast path
# --------------------------------------------------------------------------------------------

@numba.njit(cache=True, inline='always', error_model='numpy')
def _flow(pu: float, pd: float, a: float, d: np.ndarray) -> float:  # pragma: no cover
    """Signed Sanville flow [kg/s] from pu to pd through opening a (eq 6, regularized)."""
    if a <= 0.0:
        return 0.0
    if pu >= pd:
        hi = pu
        lo = pd
        sgn = 1.0
    else:
        hi = pd
        lo = pu
        sgn = -1.0
    if hi < 1.0:
        hi = 1.0
    if lo < 0.0:
        lo = 0.0
    r = lo / hi
    pcr = d[D_PCR]
    if r <= pcr:
        phi = 1.0
    elif r < d[D_RLIN]:
        s = (r - pcr) * d[D_INV_1MPCR]
        w = 1.0 - s * s
        phi = math.sqrt(w) if w > 0.0 else 0.0
    else:
        z = 1.0 - r if r < 1.0 else 0.0
        phi = z * (d[D_SLOPE] + d[D_QC] * z)
    return sgn * d[D_CQ] * a * hi * phi


@numba.njit(cache=True, inline='always', error_model='numpy')
def _deriv(pos: float, vel: float, p1: float, p2: float, xv: float, u: float, fd: float,
           d: np.ndarray) -> tuple[float, float, float, float, float]:  # pragma: no cover
    """Corrected eqs (1)-(6) for one trajectory; u, fd already saturated."""
    xs = d[D_XSTOP]
    veff = vel
    if pos >= xs and veff > 0.0:
        veff = 0.0
    elif pos <= -xs and veff < 0.0:
        veff = 0.0
    area = d[D_A]
    acc = (area * (p1 - p2) - d[D_B] * veff - fd) * d[D_INV_M]
    if veff == 0.0:
        if pos >= xs and acc > 0.0:
            acc = 0.0
        elif pos <= -xs and acc < 0.0:
            acc = 0.0
    xc = pos
    if xc > xs:
        xc = xs
    elif xc < -xs:
        xc = -xs
    vd = d[D_VDEAD]
    raw1 = d[D_V10] + area * xc
    raw2 = d[D_V20] - area * xc
    if raw1 > vd:
        v1 = raw1
        dv1 = area * veff
    else:
        v1 = vd
        dv1 = 0.0
    if raw2 > vd:
        v2 = raw2
        dv2 = -area * veff
    else:
        v2 = vd
        dv2 = 0.0
    xvm = d[D_XVMAX]
    xvc = xv
    if xvc > xvm:
        xvc = xvm
    elif xvc < -xvm:
        xvc = -xvm
    leak = d[D_XLEAK]
    if xvc >= 0.0:
        o_pos = xvc + leak
        o_neg = leak
    else:
        o_pos = leak
        o_neg = leak - xvc
    ps = d[D_PS]
    patm = d[D_PATM]
    m1 = _flow(ps, p1, o_pos, d) - _flow(p1, patm, o_neg, d)
    m2 = _flow(ps, p2, o_neg, d) - _flow(p2, patm, o_pos, d)
    grt = d[D_GRT]
    ag = d[D_AG]
    dp1 = (grt * m1 - ag * p1 * dv1) / v1
    dp2 = (grt * m2 - ag * p2 * dv2) / v2
    if (p1 >= ps and dp1 > 0.0) or (p1 <= patm and dp1 < 0.0):
        dp1 = 0.0
    if (p2 >= ps and dp2 > 0.0) or (p2 <= patm and dp2 < 0.0):
        dp2 = 0.0
    dxv = (d[D_KV] * u - xv) * d[D_INV_TAU]
    return veff, acc, dp1, dp2, dxv


@numba.njit(cache=True, error_model='numpy')
def _period(s: np.ndarray, u: float, fd: float, d: np.ndarray, h: float,
            n: int) -> None:  # pragma: no cover
    """Advance one state row s (5,) in place by n RK4 substeps of h, ZOH u [V] and fd [N]."""
    um = d[D_UMAX]
    if u > um:
        u = um
    elif u < -um:
        u = -um
    elif not (u == u):  # NaN: treat as closed valve (wrappers refuse NaN before)
        u = 0.0
    if fd > FD_MAX:
        fd = FD_MAX
    elif fd < -FD_MAX:
        fd = -FD_MAX
    elif not (fd == fd):
        fd = 0.0
    x0 = s[0]
    x1 = s[1]
    x2 = s[2]
    x3 = s[3]
    x4 = s[4]
    hh = 0.5 * h
    h6 = h / 6.0
    xs = d[D_XSTOP]
    ps = d[D_PS]
    patm = d[D_PATM]
    xvm = d[D_XVMAX]
    for _ in range(n):
        a0, a1, a2, a3, a4 = _deriv(x0, x1, x2, x3, x4, u, fd, d)
        b0, b1, b2, b3, b4 = _deriv(x0 + hh * a0, x1 + hh * a1, x2 + hh * a2, x3 + hh * a3,
                                    x4 + hh * a4, u, fd, d)
        c0, c1, c2, c3, c4 = _deriv(x0 + hh * b0, x1 + hh * b1, x2 + hh * b2, x3 + hh * b3,
                                    x4 + hh * b4, u, fd, d)
        e0, e1, e2, e3, e4 = _deriv(x0 + h * c0, x1 + h * c1, x2 + h * c2, x3 + h * c3,
                                    x4 + h * c4, u, fd, d)
        x0 += h6 * (a0 + 2.0 * (b0 + c0) + e0)
        x1 += h6 * (a1 + 2.0 * (b1 + c1) + e1)
        x2 += h6 * (a2 + 2.0 * (b2 + c2) + e2)
        x3 += h6 * (a3 + 2.0 * (b3 + c3) + e3)
        x4 += h6 * (a4 + 2.0 * (b4 + c4) + e4)
        # projection (model.project)
        if x0 >= xs:
            x0 = xs
            if x1 > 0.0:
                x1 = 0.0
        elif x0 <= -xs:
            x0 = -xs
            if x1 < 0.0:
                x1 = 0.0
        if x2 > ps:
            x2 = ps
        elif x2 < patm:
            x2 = patm
        if x3 > ps:
            x3 = ps
        elif x3 < patm:
            x3 = patm
        if x4 > xvm:
            x4 = xvm
        elif x4 < -xvm:
            x4 = -xvm
    s[0] = x0
    s[1] = x1
    s[2] = x2
    s[3] = x3
    s[4] = x4


@numba.njit(cache=True, inline='always', error_model='numpy')
def _edge(pu: float, pd: float, a: float, pcr: float, inv1m: float, rlin: float, slope: float,
          qc: float, cq: float) -> float:  # pragma: no cover
    """Branch-free signed Sanville flow (eq 6, regularized) for the batched kernel."""
    hi = max(max(pu, pd), 1.0)
    lo = max(min(pu, pd), 0.0)
    r = lo / hi
    sc = min(max((r - pcr) * inv1m, 0.0), 1.0)
    sub = math.sqrt(max(1.0 - sc * sc, 0.0))
    z = max(1.0 - r, 0.0)
    reg = z * (slope + qc * z)
    phi = 1.0 if r <= pcr else (sub if r < rlin else reg)
    q = cq * a * hi * phi
    return q if pu >= pd else -q


@numba.njit(cache=True, inline='always', error_model='numpy')
def _deriv_bf(pos: float, vel: float, p1: float, p2: float, xv: float, u: float, fd: float,
              c: tuple) -> tuple[float, float, float, float, float]:  # pragma: no cover
    """Branch-free :func:`_deriv` with the constants ``c`` of one column (see _load); u, fd
    saturated. min/max and selects only, so that the loop over the batch vectorizes (SIMD).
    """
    (xs, area, bb, invm, vd, v10, v20, xvm, leak, ps, patm, pcr, inv1m, rlin, slope, cq, grt,
     ag, kv, itau, qc) = c
    at_hi = pos >= xs
    at_lo = pos <= -xs
    veff = min(vel, 0.0) if at_hi else (max(vel, 0.0) if at_lo else vel)
    acc = (area * (p1 - p2) - bb * veff - fd) * invm
    blocked = (veff == 0.0) & ((at_hi & (acc > 0.0)) | (at_lo & (acc < 0.0)))
    acc = 0.0 if blocked else acc
    xc = min(max(pos, -xs), xs)
    raw1 = v10 + area * xc
    raw2 = v20 - area * xc
    v1 = max(raw1, vd)
    v2 = max(raw2, vd)
    dv1 = area * veff if raw1 > vd else 0.0
    dv2 = -area * veff if raw2 > vd else 0.0
    xvc = min(max(xv, -xvm), xvm)
    o_pos = max(xvc, 0.0) + leak
    o_neg = max(-xvc, 0.0) + leak
    m1 = (_edge(ps, p1, o_pos, pcr, inv1m, rlin, slope, qc, cq)
          - _edge(p1, patm, o_neg, pcr, inv1m, rlin, slope, qc, cq))
    m2 = (_edge(ps, p2, o_neg, pcr, inv1m, rlin, slope, qc, cq)
          - _edge(p2, patm, o_pos, pcr, inv1m, rlin, slope, qc, cq))
    dp1 = (grt * m1 - ag * p1 * dv1) / v1
    dp2 = (grt * m2 - ag * p2 * dv2) / v2
    dp1 = 0.0 if ((p1 >= ps) & (dp1 > 0.0)) | ((p1 <= patm) & (dp1 < 0.0)) else dp1
    dp2 = 0.0 if ((p2 >= ps) & (dp2 > 0.0)) | ((p2 <= patm) & (dp2 < 0.0)) else dp2
    return veff, acc, dp1, dp2, (kv * u - xv) * itau


@numba.njit(cache=True, inline='always', error_model='numpy')
def _load(dt_: np.ndarray, b: int) -> tuple:  # pragma: no cover
    """Constants of column b of ``dt_`` (N_DERIVED, B) in the order _deriv_bf unpacks."""
    return (dt_[D_XSTOP, b], dt_[D_A, b], dt_[D_B, b], dt_[D_INV_M, b], dt_[D_VDEAD, b],
            dt_[D_V10, b], dt_[D_V20, b], dt_[D_XVMAX, b], dt_[D_XLEAK, b], dt_[D_PS, b],
            dt_[D_PATM, b], dt_[D_PCR, b], dt_[D_INV_1MPCR, b], dt_[D_RLIN, b],
            dt_[D_SLOPE, b], dt_[D_CQ, b], dt_[D_GRT, b], dt_[D_AG, b], dt_[D_KV, b],
            dt_[D_INV_TAU, b], dt_[D_QC, b])


@numba.njit(cache=True, error_model='numpy')
def _period_vec(s: np.ndarray, u: np.ndarray, fd: np.ndarray, dt_: np.ndarray, h: float,
                n: int) -> None:  # pragma: no cover
    """Advance s (5,B) in place by n RK4 substeps, batch loop innermost (SIMD)."""
    nb = s.shape[1]
    uc = np.empty(nb)
    fc = np.empty(nb)
    for b in range(nb):
        um = dt_[D_UMAX, b]
        ub = u[b]
        ub = 0.0 if not (ub == ub) else ub
        uc[b] = min(max(ub, -um), um)
        fb = fd[b]
        fb = 0.0 if not (fb == fb) else fb
        fc[b] = min(max(fb, -FD_MAX), FD_MAX)
    hh = 0.5 * h
    h6 = h / 6.0
    for _ in range(n):
        for b in range(nb):
            c = _load(dt_, b)
            ub = uc[b]
            fb = fc[b]
            x0 = s[0, b]
            x1 = s[1, b]
            x2 = s[2, b]
            x3 = s[3, b]
            x4 = s[4, b]
            a0, a1, a2, a3, a4 = _deriv_bf(x0, x1, x2, x3, x4, ub, fb, c)
            b0, b1, b2, b3, b4 = _deriv_bf(x0 + hh * a0, x1 + hh * a1, x2 + hh * a2,
                                           x3 + hh * a3, x4 + hh * a4, ub, fb, c)
            c0, c1, c2, c3, c4 = _deriv_bf(x0 + hh * b0, x1 + hh * b1, x2 + hh * b2,
                                           x3 + hh * b3, x4 + hh * b4, ub, fb, c)
            e0, e1, e2, e3, e4 = _deriv_bf(x0 + h * c0, x1 + h * c1, x2 + h * c2,
                                           x3 + h * c3, x4 + h * c4, ub, fb, c)
            x0 += h6 * (a0 + 2.0 * (b0 + c0) + e0)
            x1 += h6 * (a1 + 2.0 * (b1 + c1) + e1)
            x2 += h6 * (a2 + 2.0 * (b2 + c2) + e2)
            x3 += h6 * (a3 + 2.0 * (b3 + c3) + e3)
            x4 += h6 * (a4 + 2.0 * (b4 + c4) + e4)
            # projection (model.project)
            xs = c[0]
            ps = c[9]
            patm = c[10]
            xvm = c[7]
            x1 = min(x1, 0.0) if x0 >= xs else (max(x1, 0.0) if x0 <= -xs else x1)
            s[0, b] = min(max(x0, -xs), xs)
            s[1, b] = x1
            s[2, b] = min(max(x2, patm), ps)
            s[3, b] = min(max(x3, patm), ps)
            s[4, b] = min(max(x4, -xvm), xvm)


@numba.njit(cache=True, error_model='numpy')
def _step_batch_nb(x: np.ndarray, u: np.ndarray, fd: np.ndarray, dt_: np.ndarray, h: float,
                   n: int, out: np.ndarray) -> None:  # pragma: no cover
    """One control period for B trajectories: x (B,5), u (B,), fd (B,), dt_ (ND,B)."""
    nb = x.shape[0]
    s = np.empty((N_STATE, nb))
    for b in range(nb):
        for i in range(N_STATE):
            s[i, b] = x[b, i]
    _period_vec(s, u, fd, dt_, h, n)
    for b in range(nb):
        for i in range(N_STATE):
            out[b, i] = s[i, b]


@numba.njit(cache=True, error_model='numpy')
def _simulate_nb(x0: np.ndarray, u: np.ndarray, fd: np.ndarray, dt_: np.ndarray, h: float,
                 n: int, out: np.ndarray) -> None:  # pragma: no cover
    """Whole open-loop runs: x0 (B,5), u (N,B), fd (N,B), dt_ (ND,B), out (B,N+1,5)."""
    nb = x0.shape[0]
    nt = u.shape[0]
    s = np.empty((N_STATE, nb))
    for b in range(nb):
        for i in range(N_STATE):
            s[i, b] = x0[b, i]
            out[b, 0, i] = s[i, b]
    for t in range(nt):
        _period_vec(s, u[t], fd[t], dt_, h, n)
        for b in range(nb):
            for i in range(N_STATE):
                out[b, t + 1, i] = s[i, b]


# --------------------------------------------------------------------------------------------
# records
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Disturbance:
    """A step disturbance force (paper section 3: applied at t = 7 s).

    Attributes
    ----------
    step_time : float
        Time the force is switched on [s].
    force : float
        Force [N], opposing positive x (eq 2).
    """

    step_time: float = 0.0
    force: float = 0.0

    def __post_init__(self) -> None:
        for name in ('step_time', 'force'):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise PlantError(f'Disturbance.{name} = {value!r} must be finite')

    def force_at(self, t: float | np.ndarray) -> np.ndarray:
        """Force [N] at time(s) ``t`` [s]: ``force`` for ``t >= step_time``, else 0."""
        t = np.asarray(t, dtype=np.float64)
        return np.where(t >= self.step_time - 1e-12, self.force, 0.0)


@dataclass(frozen=True)
class SensorModel:
    """Measurement of the state: additive Gaussian noise, then quantization.

    Attributes
    ----------
    noise_position, noise_velocity, noise_pressure, noise_spool : float
        Noise standard deviations [m], [m/s], [Pa], [m] (default 0: exact).
    q_position, q_velocity, q_pressure, q_spool : float
        Quantization steps [m], [m/s], [Pa], [m] (default 0: none).
    """

    noise_position: float = 0.0
    noise_velocity: float = 0.0
    noise_pressure: float = 0.0
    noise_spool: float = 0.0
    q_position: float = 0.0
    q_velocity: float = 0.0
    q_pressure: float = 0.0
    q_spool: float = 0.0

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0.0:
                raise PlantError(f'SensorModel.{name} = {value!r} must be finite and >= 0')

    def apply(self, x: np.ndarray, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """Measured copy of state(s) ``x`` (shape (..., 5)).

        Parameters
        ----------
        x : ndarray, shape (..., 5)
        rng : numpy.random.Generator or int or None
            Noise source (only drawn from when some noise std is positive).
        """
        x = np.array(x, dtype=np.float64, copy=True)
        if x.shape[-1:] != (N_STATE,):
            raise PlantError(f'state must have shape (..., 5), got {x.shape!r}')
        std = np.array([self.noise_position, self.noise_velocity, self.noise_pressure,
                        self.noise_pressure, self.noise_spool])
        if np.any(std > 0.0):
            gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
            x = x + gen.standard_normal(x.shape) * std
        q = np.array([self.q_position, self.q_velocity, self.q_pressure, self.q_pressure,
                      self.q_spool])
        if np.any(q > 0.0):
            qs = np.where(q > 0.0, q, 1.0)
            x = np.where(q > 0.0, np.round(x / qs) * qs, x)
        return x


# --------------------------------------------------------------------------------------------
# public stepping API
# --------------------------------------------------------------------------------------------

def _as_batch(params: ParamsInput) -> ParamArrays:
    if isinstance(params, ParamArrays):
        return params
    if isinstance(params, PlantParams):
        return stack([params])
    try:
        return stack(list(params))
    except TypeError as err:
        raise PlantError(f'expected PlantParams, ParamArrays or a sequence, got {params!r}') \
            from err


class PlantStepper:
    """One plant trajectory advanced one control period at a time (the sim node's path).

    Parameters
    ----------
    params : PlantParams
    x0 : array_like, shape (5,), optional
        Initial state (default :func:`pneu_plant_sim.model.initial_state`).
    dt : float
        Control period [s] (default 1 ms).
    substeps : int, optional
        RK4 substeps per period (default :func:`choose_substeps`).

    Examples
    --------
    >>> st = PlantStepper(PlantParams.nominal())
    >>> s = st.step(1.0)
    >>> st.t, s.shape
    (0.001, (5,))
    """

    def __init__(self, params: PlantParams, x0: np.ndarray | None = None,
                 dt: float = DT_DEFAULT, substeps: int | None = None) -> None:
        if not isinstance(params, PlantParams):
            raise PlantError(f'params must be PlantParams, got {params!r}')
        params.validate()
        _check_dt(dt)
        n = choose_substeps(params, dt) if substeps is None else substeps
        _check_substeps(n)
        self._params = params
        self._dt = float(dt)
        self._n = int(n)
        self._h = self._dt / self._n
        self._d = derived_constants(params)[0].copy()
        self._s = np.empty(N_STATE)
        self._t = 0.0
        self._steps = 0
        self.reset(x0)

    @property
    def params(self) -> PlantParams:
        """The parameter set."""
        return self._params

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self._dt

    @property
    def substeps(self) -> int:
        """RK4 substeps per control period."""
        return self._n

    @property
    def state(self) -> np.ndarray:
        """Copy of the current state (5,)."""
        return self._s.copy()

    @property
    def t(self) -> float:
        """Simulated time [s] since the last reset (steps * dt)."""
        return self._steps * self._dt + self._t

    def reset(self, x0: np.ndarray | None = None, t: float = 0.0) -> np.ndarray:
        """Set the state (default: at rest at ``x_init``, chambers at P0) and time [s]."""
        if x0 is None:
            s = initial_state(self._params)
        else:
            s = np.asarray(x0, dtype=np.float64)
            if s.shape != (N_STATE,) or not np.all(np.isfinite(s)):
                raise PlantError(f'x0 must be 5 finite numbers, got {x0!r}')
            s = project(s, self._params)
        if not isinstance(t, (int, float)) or not math.isfinite(t):
            raise PlantError(f't = {t!r} [s] must be finite')
        self._s[:] = s
        self._t = float(t)
        self._steps = 0
        return self._s.copy()

    def step(self, u_volts: float, fd_newtons: float = 0.0) -> np.ndarray:
        """Advance one control period with ``u_volts`` [V] and ``fd_newtons`` [N] held.

        Returns
        -------
        ndarray, shape (5,)
            The state at the end of the period (a copy).
        """
        u = float(u_volts)
        fd = float(fd_newtons)
        if not (math.isfinite(u) and math.isfinite(fd)):
            raise PlantError(f'inputs must be finite, got u={u_volts!r}, fd={fd_newtons!r}')
        _period(self._s, u, fd, self._d, self._h, self._n)
        self._steps += 1
        return self._s.copy()


def step_batch(x: np.ndarray, u: np.ndarray, fd: np.ndarray, params: ParamArrays,
               dt: float = DT_DEFAULT, substeps: int = 10,
               out: np.ndarray | None = None) -> np.ndarray:
    """Advance B trajectories by one control period (numba; the tuner's closed-loop path).

    No argument checks beyond what numba enforces (hot path): ``x`` float64 C-contiguous
    (B, 5), ``u`` and ``fd`` float64 (B,), ``params`` a :class:`ParamArrays` of size B, finite
    inputs. Choose ``substeps`` once with :func:`choose_substeps`.

    Parameters
    ----------
    x : ndarray (B, 5)
        States at the start of the period.
    u : ndarray (B,)
        Valve voltages [V] held over the period (saturated to +-u_max).
    fd : ndarray (B,)
        Disturbance forces [N] held over the period.
    params : ParamArrays
    dt : float
        Control period [s].
    substeps : int
        RK4 substeps per period.
    out : ndarray (B, 5), optional
        Output buffer; may be ``x`` itself (in-place update).

    Returns
    -------
    ndarray (B, 5)
        ``out``.
    """
    if out is None:
        out = np.empty_like(x)
    _step_batch_nb(x, u, fd, params.derived_t, dt / substeps, substeps, out)
    return out


def step_batch_numpy(x: np.ndarray, u: np.ndarray | float, fd: np.ndarray | float,
                     params: ParamArrays | PlantParams, dt: float = DT_DEFAULT,
                     substeps: int = 10) -> np.ndarray:
    """Reference numpy path of :func:`step_batch` (RK4 on :func:`pneu_plant_sim.model.rhs`)."""
    _check_dt(dt)
    _check_substeps(substeps)
    s = np.asarray(x, dtype=np.float64)
    h = dt / substeps
    u_arr = np.nan_to_num(np.asarray(u, dtype=np.float64))
    fd_arr = np.nan_to_num(np.asarray(fd, dtype=np.float64))
    for _ in range(substeps):
        k1 = rhs(0.0, s, u_arr, params, fd_arr)
        k2 = rhs(0.0, s + 0.5 * h * k1, u_arr, params, fd_arr)
        k3 = rhs(0.0, s + 0.5 * h * k2, u_arr, params, fd_arr)
        k4 = rhs(0.0, s + h * k3, u_arr, params, fd_arr)
        s = project(s + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4), params)
    return s


def simulate(params_or_batch: ParamsInput, u: np.ndarray | float, dt: float = DT_DEFAULT,
             t_end: float | None = None, x0: np.ndarray | None = None,
             disturbance: Disturbance | None = None, fast: bool = True,
             substeps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Open-loop simulation with the voltage held over each control period.

    Parameters
    ----------
    params_or_batch : PlantParams, ParamArrays or sequence of PlantParams
        One set (single run) or B sets (batch).
    u : float or ndarray, shape (N,) or (B, N)
        Voltage per control period [V]; a scalar needs ``t_end``.
    dt : float
        Control period [s].
    t_end : float, optional
        Duration [s]; ``N = round(t_end / dt)`` periods (``u`` must then have at least N).
    x0 : ndarray, shape (5,) or (B, 5), optional
        Initial state(s) (default: :func:`pneu_plant_sim.model.initial_state`).
    disturbance : Disturbance, optional
        Step force, sampled at the start of each period.
    fast : bool
        numba path (default) or the numpy reference.
    substeps : int, optional
        Default :func:`choose_substeps`.

    Returns
    -------
    t : ndarray (N + 1,)
        Times [s].
    X : ndarray (N + 1, 5), or (B, N + 1, 5) for a batch
        States at the period boundaries.
    """
    _check_dt(dt)
    single = isinstance(params_or_batch, PlantParams)
    batch = _as_batch(params_or_batch)
    nb = len(batch)
    u_arr = np.asarray(u, dtype=np.float64)
    if t_end is not None:
        if not isinstance(t_end, (int, float)) or not math.isfinite(t_end) or t_end <= 0.0:
            raise PlantError(f't_end = {t_end!r} [s] must be positive and finite')
        n_per = int(round(t_end / dt))
    elif u_arr.ndim == 0:
        raise PlantError(f'a scalar u = {u!r} needs t_end')
    else:
        n_per = u_arr.shape[-1]
    if u_arr.ndim == 0:
        u_arr = np.full((nb, n_per), float(u_arr))
    elif u_arr.ndim == 1:
        u_arr = np.broadcast_to(u_arr, (nb, u_arr.shape[0]))
    elif u_arr.ndim != 2 or u_arr.shape[0] != nb:
        raise PlantError(f'u must have shape (N,) or ({nb}, N), got {u_arr.shape!r}')
    if u_arr.shape[1] < n_per:
        raise PlantError(f'u has {u_arr.shape[1]!r} periods, t_end needs {n_per!r}')
    u_arr = np.ascontiguousarray(u_arr[:, :n_per])
    if not np.all(np.isfinite(u_arr)):
        raise PlantError('u contains non-finite voltages')
    t = np.arange(n_per + 1) * dt
    fd_row = np.zeros(n_per) if disturbance is None else disturbance.force_at(t[:-1])
    fd_arr = np.ascontiguousarray(np.broadcast_to(fd_row, (nb, n_per)))
    if x0 is None:
        s0 = initial_state(batch)
    else:
        s0 = np.asarray(x0, dtype=np.float64)
        if s0.shape not in ((N_STATE,), (nb, N_STATE)) or not np.all(np.isfinite(s0)):
            raise PlantError(f'x0 must have shape (5,) or ({nb}, 5), finite, got {s0.shape!r}')
        s0 = project(np.broadcast_to(s0, (nb, N_STATE)), batch)
    s0 = np.ascontiguousarray(s0, dtype=np.float64)
    n = choose_substeps(batch, dt) if substeps is None else substeps
    _check_substeps(n)
    if fast:
        out = np.empty((nb, n_per + 1, N_STATE))
        # writable C-contiguous copies: one numba specialization (and one cache entry) only
        u_t = np.array(u_arr.T, dtype=np.float64, order='C', copy=True)
        fd_t = np.array(fd_arr.T, dtype=np.float64, order='C', copy=True)
        _simulate_nb(np.array(s0, order='C', copy=True), u_t, fd_t, batch.derived_t, dt / n,
                     int(n), out)
    else:
        out = np.empty((nb, n_per + 1, N_STATE))
        out[:, 0] = s0
        s = s0
        for i in range(n_per):
            s = step_batch_numpy(s, u_arr[:, i], fd_arr[:, i], batch, dt, n)
            out[:, i + 1] = s
    return t, (out[0] if single else out)
