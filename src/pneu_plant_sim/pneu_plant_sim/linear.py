"""Linearized plant: operating point, Jacobian, flow coefficients and the corrected eqs (7)-(12).

Linearizing eq (6) at an operating point ``o`` (eq 7, ``m1'``, ``m2'`` into the chambers)::

    dm1' =  Cf1 dxv - Cp1 dP1,      dm2' = -Cf2 dxv - Cp2 dP2

and the corrected chamber equations (3)-(4) give, with ``D1 = V1 s + gamma R T Cp1`` and
``D2 = V2 s + gamma R T Cp2`` (eqs 8-11, corrected: doc/model.md,
section 'Errata')::

    X(s) = Gs(s) Gd(s) U(s) - Gd(s) Fd(s)                                          (8)
    Gs(s) = gamma R T kv A (Cf1 D2 + Cf2 D1) / ((tau_v s + 1) D1 D2)               (9)
    Gd(s) = D1 D2 / E(s)                                                           (10)
    E(s) = s (M s + b) D1 D2
           + alpha gamma A^2 s [gamma R T (P1 Cp2 + P2 Cp1) + (P1 V2 + P2 V1) s]   (11)

With a critical-centre valve at null (Cp1 = Cp2 = 0) this is an integrator, the valve lag and
the pneumatic spring mode ``wn^2 = alpha gamma A^2 (P1/V1 + P2/V2) / M``,
``2 zeta wn = b / M`` (about 7.2 Hz, zeta 0.40 at nominal). Exact common factors ``s`` of the
numerator and denominator are cancelled.

Frequency responses and the gain, phase and delay margins of a loop (:func:`stability_margins`,
:func:`margins`) are computed by python-control (``control``); its polynomial method finds
every crossover of the plant's loops (the tests check it against closed forms and a
brute-force grid), so no search of our own is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
from scipy import signal

from .errors import PlantError
from .model import FD_MAX, N_STATE, chamber_flows, rhs
from .params import PlantParams

__all__ = [
    'OperatingPoint',
    'StabilityMargins',
    'flow_coefficients',
    'freqresp',
    'jacobian',
    'margins',
    'operating_point',
    'plant_tf',
    'poles',
    'spring_mode',
    'ss_freqresp',
    'stability_margins',
    'transfer_functions',
]


@dataclass(frozen=True)
class OperatingPoint:
    """An equilibrium of the plant.

    Attributes
    ----------
    x : float
        Position [m].
    P1, P2 : float
        Chamber pressures [Pa abs].
    xv : float
        Spool position [m].
    u : float
        Valve voltage [V] (``xv / kv``).
    fd : float
        Disturbance force [N] balanced by ``A (P1 - P2)``.
    v : float
        Velocity [m/s] (0).
    """

    x: float
    P1: float
    P2: float
    xv: float = 0.0
    u: float = 0.0
    fd: float = 0.0
    v: float = 0.0

    @property
    def state(self) -> np.ndarray:
        """The state vector ``[x, v, P1, P2, xv]``."""
        return np.array([self.x, self.v, self.P1, self.P2, self.xv])


def operating_point(params: PlantParams, position: float | None = None,
                    fd: float = 0.0) -> OperatingPoint:
    """Equilibrium at rest at ``position`` [m] (default ``params.x_init``), valve centred.

    With a critical-centre valve (``x_leak = 0``) every pressure pair with ``A (P1 - P2) = fd``
    is an equilibrium at ``xv = 0``; the load is split symmetrically about the null pressure:
    ``P1 = P0 + fd / (2 A)``, ``P2 = P0 - fd / (2 A)`` (Table 1's loaded P1, P2 ranges). With
    leaking edges the equilibrium is unique: both net chamber flows vanish, which needs a spool
    offset ``xv = xvo`` (Table 1's 0..0.125 mm); it is solved for.

    Raises
    ------
    PlantError
        If the position is on the dead-volume floor or beyond the stops, or the load needs a
        pressure outside ``[Patm, Ps]``.
    """
    params.validate()
    pos = params.x_init if position is None else float(position)
    if not math.isfinite(pos) or abs(pos) >= params.x_stop:
        raise PlantError(f'position {position!r} [m] must lie strictly inside the stops')
    if (params.V10 + params.A * pos <= params.V_dead
            or params.V20 - params.A * pos <= params.V_dead):
        raise PlantError(f'position {pos!r} [m] puts a chamber on the dead-volume floor')
    dp = float(fd) / (2.0 * params.A)
    p1, p2 = params.P0 + dp, params.P0 - dp
    if not (params.Patm <= min(p1, p2) and max(p1, p2) <= params.Ps):
        raise PlantError(f'load fd = {fd!r} [N] needs pressures outside [Patm, Ps]')
    if params.x_leak == 0.0:
        return OperatingPoint(x=pos, P1=p1, P2=p2, fd=float(fd))
    # leaking valve: the chambers are in equilibrium only where both net flows vanish, which
    # takes a spool offset xvo (Table 1: 0..0.125 mm) and fixes the pressure level.
    from scipy.optimize import fsolve

    def residual(z: np.ndarray) -> np.ndarray:
        q1, q2 = z[0] * 1e5, z[1] * 1e5
        m1, m2 = chamber_flows(q1, q2, z[2] * 1e-3, params)
        return np.array([float(m1) * 1e3, float(m2) * 1e3,
                         (params.A * (q1 - q2) - float(fd)) / 10.0])

    z, _, ier, msg = fsolve(residual, [p1 / 1e5, p2 / 1e5, 0.0], full_output=True, xtol=1e-13)
    if ier != 1 or np.max(np.abs(residual(z))) > 1e-9:
        raise PlantError(f'no equilibrium with load fd = {fd!r} [N]: {msg!r}')
    xv = float(z[2]) * 1e-3
    return OperatingPoint(x=pos, P1=float(z[0]) * 1e5, P2=float(z[1]) * 1e5, xv=xv,
                          u=xv / params.kv, fd=float(fd))


_STATE_SCALE = np.array([1e-6, 1e-6, 1.0, 1.0, 1e-9])  # finite-difference steps


def jacobian(params: PlantParams, op: OperatingPoint) -> tuple[np.ndarray, np.ndarray]:
    """Numerical Jacobian of :func:`pneu_plant_sim.model.rhs` at ``op`` (central differences).

    Of the paper's five states: a supply reservoir (``supply_volume > 0``) counts as charged
    to ``Ps`` (its own mode is not linearized).

    Steps: 1e-6 m, 1e-6 m/s, 1 Pa, 1 Pa, 1e-9 m; 1e-6 V; 1e-3 N. At ``xv = 0`` the flow of a
    critical-centre valve has a kink; the central difference is the mean of the one-sided slopes,
    as is :func:`flow_coefficients`.

    Returns
    -------
    A : ndarray (5, 5)
        ``d rhs / d x``.
    B : ndarray (5, 2)
        ``d rhs / d [u, fd]`` (columns: voltage [V], disturbance [N]).
    """
    x0 = op.state
    A = np.empty((N_STATE, N_STATE))
    for j in range(N_STATE):
        h = _STATE_SCALE[j]
        xp = x0.copy()
        xm = x0.copy()
        xp[j] += h
        xm[j] -= h
        A[:, j] = (rhs(0.0, xp, op.u, params, op.fd) - rhs(0.0, xm, op.u, params, op.fd)) / (2 * h)
    B = np.empty((N_STATE, 2))
    hu = 1e-6
    B[:, 0] = (rhs(0.0, x0, op.u + hu, params, op.fd)
               - rhs(0.0, x0, op.u - hu, params, op.fd)) / (2 * hu)
    hf = 1e-3
    if abs(op.fd) + hf > FD_MAX:
        raise PlantError(f'fd = {op.fd!r} [N] is at the disturbance limit')
    B[:, 1] = (rhs(0.0, x0, op.u, params, op.fd + hf)
               - rhs(0.0, x0, op.u, params, op.fd - hf)) / (2 * hf)
    return A, B


def flow_coefficients(params: PlantParams, op: OperatingPoint
                      ) -> tuple[float, float, float, float]:
    """Linearized valve coefficients of eq (7) at ``op``.

    ``Cf1 = dm1'/dxv``, ``Cf2 = -dm2'/dxv`` [kg/(s m)], ``Cp1 = -dm1'/dP1``,
    ``Cp2 = -dm2'/dP2`` [kg/(Pa s)], by central differences (the mean of the one-sided slopes
    at the critical-centre kink ``xv = 0``; they are equal at the null pressure).

    Examples
    --------
    >>> p = PlantParams.nominal()
    >>> cf1, cf2, cp1, cp2 = flow_coefficients(p, operating_point(p))
    >>> round(cf1, 6), round(cf2, 6), cp1, cp2
    (13.6, 13.6, 0.0, 0.0)
    """
    hx = 1e-6
    m1p, m2p = chamber_flows(op.P1, op.P2, op.xv + hx, params)
    m1m, m2m = chamber_flows(op.P1, op.P2, op.xv - hx, params)
    cf1 = float(m1p - m1m) / (2 * hx)
    cf2 = float(m2m - m2p) / (2 * hx)
    hp = 1.0
    m1p, _ = chamber_flows(op.P1 + hp, op.P2, op.xv, params)
    m1m, _ = chamber_flows(op.P1 - hp, op.P2, op.xv, params)
    _, m2p = chamber_flows(op.P1, op.P2 + hp, op.xv, params)
    _, m2m = chamber_flows(op.P1, op.P2 - hp, op.xv, params)
    cp1 = float(m1m - m1p) / (2 * hp)
    cp2 = float(m2m - m2p) / (2 * hp)
    return cf1, cf2, cp1, cp2


def _cancel_s(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    num = np.trim_zeros(np.asarray(num, dtype=np.float64), 'f')
    den = np.trim_zeros(np.asarray(den, dtype=np.float64), 'f')
    while num.size > 1 and den.size > 1 and num[-1] == 0.0 and den[-1] == 0.0:
        num = num[:-1]
        den = den[:-1]
    return num, den


def _tf_parts(params: PlantParams, op: OperatingPoint) -> dict[str, np.ndarray]:
    cf1, cf2, cp1, cp2 = flow_coefficients(params, op)
    grt = params.gamma * params.R * params.T
    v1 = params.V10 + params.A * op.x
    v2 = params.V20 - params.A * op.x
    d1 = np.array([v1, grt * cp1])
    d2 = np.array([v2, grt * cp2])
    flow = grt * params.kv * params.A * np.polyadd(cf1 * d2, cf2 * d1)          # eq (9) numerator
    d1d2 = np.polymul(d1, d2)
    work = params.alpha * params.gamma * params.A ** 2 * np.array(
        [op.P1 * v2 + op.P2 * v1, grt * (op.P1 * cp2 + op.P2 * cp1), 0.0])     # eq (11), 2nd term
    e = np.polyadd(np.polymul([params.M, params.b, 0.0], d1d2), work)           # eq (11)
    valve = np.array([params.tau_v, 1.0])
    return {'flow': flow, 'd1d2': d1d2, 'E': e, 'valve': valve}


def transfer_functions(params: PlantParams, op: OperatingPoint
                       ) -> tuple[signal.TransferFunction, signal.TransferFunction]:
    """``Gs`` (eq 9) and ``Gd`` (eq 10) at ``op``, corrected; ``X = Gs Gd U - Gd Fd`` (eq 8).

    Returns
    -------
    Gs, Gd : scipy.signal.TransferFunction
        ``Gs`` [N/V]: force per volt at the piston, ``Gd`` [m/N]: position per force.
    """
    parts = _tf_parts(params, op)
    gs = _cancel_s(parts['flow'], np.polymul(parts['valve'], parts['d1d2']))
    gd = _cancel_s(parts['d1d2'], parts['E'])
    return signal.TransferFunction(*gs), signal.TransferFunction(*gd)


def plant_tf(params: PlantParams, op: OperatingPoint) -> tuple[np.ndarray, np.ndarray]:
    """Voltage-to-position transfer function ``Gs Gd`` [m/V] as ``(num, den)`` (eqs 8-11).

    Common factors ``s`` cancelled; coefficients highest power first.
    """
    parts = _tf_parts(params, op)
    return _cancel_s(parts['flow'], np.polymul(parts['valve'], parts['E']))


def poles(params: PlantParams, op: OperatingPoint) -> np.ndarray:
    """Poles [rad/s] of :func:`plant_tf`, sorted by real part (the integrator first)."""
    _, den = plant_tf(params, op)
    p = np.roots(den)
    return p[np.argsort(-p.real, kind='stable')]


def spring_mode(params: PlantParams, op: OperatingPoint) -> tuple[float, float]:
    """Natural frequency [Hz] and damping ratio [-] of the pneumatic spring pole pair.

    Raises
    ------
    PlantError
        If the plant has no complex pole pair at ``op`` (overdamped spring).
    """
    p = poles(params, op)
    cplx = p[p.imag > 1e-9]
    if cplx.size == 0:
        raise PlantError(f'no complex pole pair at {op!r}: poles {p!r}')
    pole = cplx[np.argmin(np.abs(cplx))]
    wn = abs(pole)
    return float(wn / (2 * math.pi)), float(-pole.real / wn)


def _tf(num: np.ndarray, den: np.ndarray) -> Any:
    """``num / den`` as a python-control transfer function, after checking the polynomials."""
    n = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=np.float64)), 'f')
    d = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=np.float64)), 'f')
    if n.size == 0 or d.size == 0 or not (np.all(np.isfinite(n)) and np.all(np.isfinite(d))):
        raise PlantError(f'need finite, non-zero num and den, got {num!r}, {den!r}')
    return control.tf(n, d)


def freqresp(num: np.ndarray, den: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``L(j w)`` of a polynomial transfer function at frequencies ``w`` [rad/s].

    Evaluated by python-control (:class:`control.TransferFunction` at ``s = j w``).
    """
    s = 1j * np.atleast_1d(np.asarray(w, dtype=np.float64))
    return np.asarray(_tf(num, den)(s), dtype=complex).reshape(s.shape)


def ss_freqresp(A: np.ndarray, B: np.ndarray, C: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``C (j w I - A)^-1 B`` (single input, single output) at frequencies ``w`` [rad/s].

    Evaluated by python-control (:class:`control.StateSpace` at ``s = j w``).
    """
    s = 1j * np.atleast_1d(np.asarray(w, dtype=np.float64))
    sys = control.ss(A, B, C, np.zeros((C.shape[0], B.shape[1])))
    return np.asarray(sys(s), dtype=complex).reshape(s.shape)


@dataclass(frozen=True)
class StabilityMargins:
    """Classical margins of an open loop ``L(s)`` (:func:`stability_margins`).

    Attributes
    ----------
    gain_margin : float
        ``1 / |L(j w_pc)|`` [-] (not in dB), the smallest over the phase crossovers; ``inf``
        without a phase crossover.
    phase_margin_deg : float
        ``180 + arg L(j w_gc)`` [deg] wrapped to (-180, 180], the smallest over the gain
        crossovers; ``inf`` without a gain crossover.
    delay_margin_s : float
        The smallest extra loop delay [s] that puts a closed-loop pole on the imaginary axis:
        ``min_i phi_i / w_i`` over the gain crossovers ``w_i`` [rad/s], with ``phi_i`` the
        phase margin at ``w_i`` taken in [0, 2 pi) [rad] (a delay ``tau`` lags the phase by
        ``w tau``); ``inf`` without a gain crossover. For a stable closed loop it is the delay
        margin; an unstable one has no margin, whatever this number says.
    gain_crossover_rad_s : float
        ``w_gc`` [rad/s] of ``phase_margin_deg`` (``nan`` if none).
    phase_crossover_rad_s : float
        ``w_pc`` [rad/s] of ``gain_margin`` (``nan`` if none).
    delay_crossover_rad_s : float
        The gain crossover [rad/s] at which the delay margin is reached (``nan`` if none).
    """

    gain_margin: float
    phase_margin_deg: float
    delay_margin_s: float
    gain_crossover_rad_s: float
    phase_crossover_rad_s: float
    delay_crossover_rad_s: float

    @property
    def gain_margin_db(self) -> float:
        """``20 log10(gain_margin)`` [dB] (``inf`` without a phase crossover)."""
        gm = self.gain_margin
        if not math.isfinite(gm):
            return gm
        return 20.0 * math.log10(gm) if gm > 0.0 else -math.inf


def stability_margins(num: np.ndarray, den: np.ndarray) -> StabilityMargins:
    """Gain, phase and delay margins of an open loop ``L(s) = num(s) / den(s)``.

    The crossovers come from :func:`control.stability_margins` (python-control, polynomial
    method: the real roots of ``|num(j w)|^2 - |den(j w)|^2`` and of ``Im L(j w)``, so every
    crossover is found, none bracketed on a grid); frequencies ``w <= 0`` are left out. Where
    several crossings exist the smallest margin of each kind is returned (python-control's own
    choice without ``returnall`` is the one closest to 0 dB or 0 deg instead).

    Parameters
    ----------
    num, den : array_like
        Polynomial coefficients, highest power first.

    Returns
    -------
    StabilityMargins

    Raises
    ------
    PlantError
        If ``num`` or ``den`` is empty, zero or not finite.

    Examples
    --------
    >>> m = stability_margins([1.0], [1.0, 1.0, 0.0])   # 1 / (s (s+1))
    >>> round(m.phase_margin_deg, 4), round(m.gain_crossover_rad_s, 6)
    (51.8273, 0.786151)
    >>> round(m.delay_margin_s, 6), m.gain_margin
    (1.150614, inf)
    """
    sys = _tf(num, den)
    gms, pms, _, w_pc, w_gc, _ = control.stability_margins(sys, returnall=True)
    gms, pms = np.asarray(gms, dtype=float), np.asarray(pms, dtype=float)
    w_pc, w_gc = np.asarray(w_pc, dtype=float), np.asarray(w_gc, dtype=float)
    keep_pc, keep_gc = w_pc > 0.0, w_gc > 0.0
    gms, w_pc = gms[keep_pc], w_pc[keep_pc]
    pms, w_gc = np.where(pms[keep_gc] == -180.0, 180.0, pms[keep_gc]), w_gc[keep_gc]
    gm, wpc = math.inf, math.nan
    if gms.size:
        i = int(np.argmin(gms))
        gm, wpc = float(gms[i]), float(w_pc[i])
    pm, wgc, dm, wdm = math.inf, math.nan, math.inf, math.nan
    if pms.size:
        i = int(np.argmin(pms))
        pm, wgc = float(pms[i]), float(w_gc[i])
        delays = np.radians(np.remainder(pms, 360.0)) / w_gc
        j = int(np.argmin(delays))
        dm, wdm = float(delays[j]), float(w_gc[j])
    return StabilityMargins(gain_margin=gm, phase_margin_deg=pm, delay_margin_s=dm,
                            gain_crossover_rad_s=wgc, phase_crossover_rad_s=wpc,
                            delay_crossover_rad_s=wdm)


def margins(num: np.ndarray, den: np.ndarray) -> tuple[float, float, float, float]:
    """Gain and phase margins of an open loop ``L(s) = num(s) / den(s)``.

    The first four fields of :func:`stability_margins` (python-control); where several
    crossings exist, the smallest margin is returned.

    Parameters
    ----------
    num, den : array_like
        Polynomial coefficients, highest power first.

    Returns
    -------
    gain_margin : float
        ``1 / |L(j w_pc)|`` [-] (not in dB); ``inf`` without a phase crossover.
    phase_margin_deg : float
        ``180 + arg L(j w_gc)`` [deg] wrapped to (-180, 180]; ``inf`` without a gain crossover.
    w_gc : float
        Gain crossover frequency [rad/s] (``nan`` if none).
    w_pc : float
        Phase crossover frequency [rad/s] (``nan`` if none).

    Examples
    --------
    >>> gm, pm, wgc, wpc = margins([2.0], [1.0, 3.0, 2.0, 0.0])   # 2 / (s (s+1) (s+2))
    >>> round(gm, 6), round(wpc, 6)
    (3.0, 1.414214)
    """
    m = stability_margins(num, den)
    return m.gain_margin, m.phase_margin_deg, m.gain_crossover_rad_s, m.phase_crossover_rad_s
