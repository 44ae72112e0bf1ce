"""Nonlinear pneumatic servo actuator model: paper eqs (1)-(6), corrected (doc/model.md,
section 'Errata').

State ``x = [x, v, P1, P2, xv]`` (indices ``X, V, P1, P2, XV``): piston position [m] from mid
stroke (positive extends chamber 1), velocity [m/s], absolute chamber pressures [Pa abs], spool
position [m]. Inputs: valve voltage ``u`` [V], disturbance force ``fd`` [N] (opposes positive x).

Equations (``m1'``, ``m2'`` are mass flows *into* the chambers)::

    x'  = v                                                         (1)
    v'  = (A (P1 - P2) - b v - fd) / M                              (2)
    P1' = (gamma R T m1' - alpha gamma P1 dV1/dt) / V1              (3, corrected)
    P2' = (gamma R T m2' - alpha gamma P2 dV2/dt) / V2              (4, corrected)
    xv' = (kv sat(u) - xv) / tau_v                                  (5)
    V1 = max(V10 + A x, V_dead),  V2 = max(V20 - A x, V_dead)

with ``dV1/dt = A v`` and ``dV2/dt = -A v`` off the floor and 0 on it (the work term is the
work actually done on the gas, so energy stays consistent with the floored volume).

Valve (critical centre, four metering edges, each opened by ``x_leak`` when ``x_leak > 0``)::

    m1' = q(Ps, P1, max(xv, 0) + x_leak) - q(P1, Patm, max(-xv, 0) + x_leak)
    m2' = q(Ps, P2, max(-xv, 0) + x_leak) - q(P2, Patm, max(xv, 0) + x_leak)

with ``q`` the Sanville flow of eq (6) (:func:`mass_flow`, :mod:`~pneu_plant_sim.flow`). The
voltage is saturated to ``+-u_max`` and the spool to ``+-kv u_max`` (its stroke); the
disturbance to ``+-FD_MAX``.

End stops at ``+-x_stop``: a perfectly inelastic contact. In :func:`rhs` a piston at (or past)
a stop cannot move further into it (velocity into the stop counts as zero, and an acceleration
into the stop is zero while it rests there); :func:`project`, applied by the integrator after
every substep, clamps the position to the stroke and zeroes a velocity into the stop. Pulling
away from the stop is free.

Pressures are kept in ``[Patm, Ps]`` the same way: an ideal relief to supply and to atmosphere
(check valves). In :func:`rhs` a chamber at ``Ps`` (``Patm``) whose pressure would rise (fall)
further has a zero pressure derivative (this is reached when a chamber connected to supply is
compressed by the moving piston, where the real pressure would exceed supply by a few kPa), and
:func:`project` clamps the pressures after each substep; with the saturations this makes every
finite input sequence give a finite state.

Optional effects of real axes, all off by default (the paper's plant; doc/model.md, section
'Optional plant effects'), each a :class:`~pneu_plant_sim.params.PlantParams` field:

* friction (``Fs > 0``): eq (2) becomes ``v' = (F_app - b v - F_f) / M`` with the applied force
  ``F_app = A (P1 - P2) - fd`` and the Stribeck curve ``F_f = (Fc + (Fs - Fc)
  exp(-(v / v_stribeck)^2)) d`` (:func:`sliding_friction`), ``d`` the direction of sliding.
  The friction mode ``d`` (:func:`friction_mode`) is -1 or +1 while sliding and 0 while stuck:
  inside the Karnopp band ``|v| <= v_stick`` the piston counts as at rest, it sticks if
  ``|F_app| <= Fs`` (``x' = 0``, ``v' = 0``: friction balances ``F_app``) and otherwise breaks
  away in the direction of ``F_app``; outside the band ``d = sign(v)``. The integrator takes
  the mode at the start of each substep and holds it over the substep (so each RK4 substep
  sees a smooth right-hand side), then :func:`stick` sets the velocity to exactly 0 where
  friction holds the piston and the velocity is in the band or passed through rest against
  ``d``: a stuck piston neither drifts nor chatters;
* valve (eq 6): spool overlap ``x_overlap`` (every edge opens only beyond ``+-x_overlap``), the
  retracting edges' opening scaled by ``flow_gain_ratio``, and a laminar null leakage
  ``G (Pu - Pd)`` across every edge, ``G = q_leak / (Ps - Patm)`` (see :func:`chamber_flows`);
* supply reservoir (``supply_volume > 0``): the valve's supply edges draw from a reservoir of
  volume ``V_s = supply_volume`` whose pressure ``Pr`` is a sixth state (index ``PR``), fed from
  the ideal source at ``Ps`` through the laminar line conductance ``G_s = supply_conductance``
  [kg/(s Pa)] (charged adiabatically at the supply temperature, as the chambers of eqs 3-4)::

      Pr' = gamma R T (G_s (Ps - Pr) - ms') / V_s
      ms' = q(Pr, P1, open_ext) + q(Pr, P2, open_ret) + G ((Pr - P1) + (Pr - P2))

  with ``ms'`` the valve's supply-side mass flow (:func:`supply_flow`) and every supply edge of
  eq (6) taking ``Pr`` instead of ``Ps``. A steady draw ``ms'`` sags the supply by
  ``ms' / G_s``; with the valve closed ``Pr`` returns to ``Ps`` with the time constant
  ``V_s / (gamma R T G_s)``. ``Pr`` is kept in ``[Patm, Ps]`` as the chamber pressures are.

States therefore have 5 columns (the paper's plant, :data:`N_STATE`) or 6 with the supply
reservoir (:data:`N_STATE_SUPPLY`, :func:`state_size`); :func:`as_state` converts between them
(a 5-column state has its reservoir charged to ``Ps``). :func:`rhs` and :func:`project` take
either; a 5-column state given to :func:`rhs` of a set with a reservoir sees the reservoir at
``Ps`` (its derivative is not returned; the integrators refuse such states).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import PlantError
from .flow import flow_ratio_factor
from .kernel_constants import (
    K_FLOW_COEFF,
    K_GAMMA_R_T,
    K_INV_MASS,
    K_INV_SUPPLY_VOLUME,
    K_INV_V_STRIBECK,
    K_LEAK_CONDUCTANCE,
    K_REG_SLOPE,
    K_RETRACT_GAIN,
    K_STRIBECK_DROP,
    K_SUPPLY_CONDUCTANCE,
    K_V_DEAD,
    K_X_LEAK,
    K_XV_MAX,
    kernel_constants,
)
from .params import ParamArrays, PlantParams

#: One parameter set or a batch of them.
ParamsLike = PlantParams | ParamArrays

__all__ = [
    'FD_MAX',
    'N_STATE',
    'N_STATE_SUPPLY',
    'P1',
    'P2',
    'PR',
    'V',
    'X',
    'XV',
    'ParamsLike',
    'as_state',
    'chamber_flows',
    'chamber_volumes',
    'flow_stiffness_bound',
    'friction_mode',
    'friction_stiffness_bound',
    'initial_state',
    'mass_flow',
    'project',
    'rhs',
    'sliding_friction',
    'state_size',
    'stick',
    'supply_flow',
]

#: State index: piston position [m].
X = 0
#: State index: piston velocity [m/s].
V = 1
#: State index: chamber 1 pressure [Pa abs].
P1 = 2
#: State index: chamber 2 pressure [Pa abs].
P2 = 3
#: State index: spool position [m].
XV = 4
#: Number of states of the paper's plant (ideal supply).
N_STATE = 5
#: State index of the optional supply reservoir pressure [Pa abs] (``supply_volume > 0``).
PR = 5
#: Number of states with the supply reservoir.
N_STATE_SUPPLY = 6

#: Disturbance forces are saturated to +-FD_MAX [N] (far beyond any physical load here), so that
#: no finite input overflows the integrator.
FD_MAX = 1.0e5


def mass_flow(pu: np.ndarray | float, pd: np.ndarray | float, xv: np.ndarray | float,
              params: ParamsLike) -> np.ndarray:
    """Mass flow from port ``u`` to port ``d`` through an opening ``xv`` [kg/s] (eq 6).

    ``q = C1 Kf xv Pu phi(Pd/Pu) / sqrt(T)`` for ``Pu >= Pd``; for ``Pd > Pu`` the flow reverses
    (``q(Pu, Pd) = -q(Pd, Pu)``), so the function is continuous through equal pressures.

    Parameters
    ----------
    pu, pd : array_like
        Pressures of the nominal upstream and downstream ports [Pa abs].
    xv : array_like
        Orifice opening [m]; negative values count as closed.
    params : PlantParams or ParamArrays
        Uses ``Kf, T, gamma, R, Pcr, lin_width``.
    """
    pu = np.asarray(pu, dtype=np.float64)
    pd = np.asarray(pd, dtype=np.float64)
    hi = np.maximum(np.maximum(pu, pd), 1.0)
    lo = np.maximum(np.minimum(pu, pd), 0.0)
    gamma = np.asarray(params.gamma, dtype=np.float64)
    c1 = np.sqrt(gamma / params.R * (2.0 / (gamma + 1.0)) ** ((gamma + 1.0) / (gamma - 1.0)))
    phi = flow_ratio_factor(lo / hi, params.Pcr, params.lin_width)
    mag = c1 * params.Kf * np.maximum(xv, 0.0) * hi * phi / np.sqrt(params.T)
    return np.asarray(np.where(pu >= pd, mag, -mag))


def state_size(params: ParamsLike) -> int:
    """Number of state columns of the model of ``params``: 6 if some set has the supply
    reservoir (``supply_volume > 0``), else 5."""
    return N_STATE_SUPPLY if params.supply else N_STATE


def as_state(x: np.ndarray, params: ParamsLike) -> np.ndarray:
    """State(s) ``x`` with the columns of the model of ``params`` (:func:`state_size`).

    A 5-column state given to a model with the supply reservoir gets ``Pr = Ps`` (reservoir
    charged); a 6-column state given to the paper's model loses its ``Pr``. Returns ``x``
    itself (as float64) when it already fits.

    Raises
    ------
    PlantError
        If ``x`` has neither 5 nor 6 columns.
    """
    x = np.asarray(x, dtype=np.float64)
    want = state_size(params)
    if x.ndim == 0 or x.shape[-1] not in (N_STATE, N_STATE_SUPPLY):
        raise PlantError(f'a state has 5 or 6 columns, got shape {x.shape!r}')
    if x.shape[-1] == want:
        return x
    if want == N_STATE:
        return x[..., :N_STATE]
    ps = np.asarray(params.Ps, dtype=np.float64)
    lead = np.broadcast_shapes(x.shape[:-1], ps.shape)
    out = np.empty(lead + (N_STATE_SUPPLY,))
    out[..., :N_STATE] = x
    out[..., PR] = ps
    return out


def _openings(xv: np.ndarray | float, params: ParamsLike) -> tuple[np.ndarray, np.ndarray]:
    """Openings [m] of the extending edges (Ps -> 1, 2 -> Patm) and of the retracting edges
    (Ps -> 2, 1 -> Patm) for a spool position ``xv`` [m] (see :func:`chamber_flows`)."""
    xv_max = params.kv * params.u_max
    xv = np.clip(xv, -xv_max, xv_max)
    if np.any(_valve_effects(params)):
        pos = np.maximum(xv - params.x_overlap, 0.0) + params.x_leak
        neg = params.flow_gain_ratio * np.maximum(-xv - params.x_overlap, 0.0) + params.x_leak
    else:
        pos = np.maximum(xv, 0.0) + params.x_leak
        neg = np.maximum(-xv, 0.0) + params.x_leak
    return pos, neg


def chamber_flows(p1: np.ndarray | float, p2: np.ndarray | float, xv: np.ndarray | float,
                  params: ParamsLike, supply_pressure: np.ndarray | float | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Mass flows into chambers 1 and 2 [kg/s] for a spool position ``xv`` [m] (eq 6).

    ``xv > 0`` connects chamber 1 to supply and chamber 2 to exhaust, ``xv < 0`` the reverse;
    each of the four edges is also open by ``x_leak``. ``xv`` is limited to the spool stroke
    ``+-kv u_max``.

    Valve effects (off by default): with an overlap ``x_overlap`` the edges of a direction open
    by ``max(|xv| - x_overlap, 0)``, so no flow passes for ``|xv| <= x_overlap``; the opening of
    the retracting edges (``xv < 0``) is scaled by ``flow_gain_ratio`` (the ``x_leak`` opening
    is not); every edge passes the laminar clearance leak ``G (Pu - Pd)`` with
    ``G = q_leak / (Ps - Patm)``, so with both ports blocked the valve leaks ``q_leak`` from
    supply to exhaust::

        m1' += G ((Ps - P1) - (P1 - Patm)),   m2' += G ((Ps - P2) - (P2 - Patm))

    ``supply_pressure`` [Pa abs] is the pressure at the valve's supply port, the reservoir
    pressure ``Pr`` with the supply reservoir (default ``Ps``: the ideal supply); the supply
    edges and the supply side of the leak take it instead of ``Ps``.
    """
    pos, neg = _openings(xv, params)
    ps = params.Ps if supply_pressure is None else supply_pressure
    m1 = mass_flow(ps, p1, pos, params) - mass_flow(p1, params.Patm, neg, params)
    m2 = mass_flow(ps, p2, neg, params) - mass_flow(p2, params.Patm, pos, params)
    if np.any(np.asarray(params.q_leak) > 0.0):
        g = params.q_leak / (params.Ps - params.Patm)
        m1 = m1 + g * ((ps - p1) - (p1 - params.Patm))
        m2 = m2 + g * ((ps - p2) - (p2 - params.Patm))
    return m1, m2


def supply_flow(p1: np.ndarray | float, p2: np.ndarray | float, xv: np.ndarray | float,
                params: ParamsLike, supply_pressure: np.ndarray | float | None = None
                ) -> np.ndarray:
    """Mass flow the valve draws from its supply port [kg/s] (the supply side of eq 6).

    ``ms' = q(Pr, P1, open_ext) + q(Pr, P2, open_ret) + G ((Pr - P1) + (Pr - P2))`` with the
    openings and the leak conductance ``G`` of :func:`chamber_flows` and ``Pr`` the supply
    pressure (default ``Ps``); negative when a chamber above ``Pr`` blows back.
    """
    pos, neg = _openings(xv, params)
    ps = params.Ps if supply_pressure is None else supply_pressure
    ms = mass_flow(ps, p1, pos, params) + mass_flow(ps, p2, neg, params)
    if np.any(np.asarray(params.q_leak) > 0.0):
        g = params.q_leak / (params.Ps - params.Patm)
        ms = ms + g * ((ps - p1) + (ps - p2))
    return np.asarray(ms)


def _valve_effects(params: ParamsLike) -> np.ndarray:
    """Per set: whether a valve effect (overlap, leakage, unequal gains) is on."""
    return np.asarray((np.asarray(params.x_overlap) > 0.0) | (np.asarray(params.q_leak) > 0.0)
                      | (np.asarray(params.flow_gain_ratio) != 1.0))


def sliding_friction(v: np.ndarray | float, params: ParamsLike,
                     mode: np.ndarray | float | None = None) -> np.ndarray:
    """Coulomb and Stribeck friction of the sliding piston [N] (viscous ``b v`` not included).

    ``F_f = (Fc + (Fs - Fc) exp(-(v / v_stribeck)^2)) d`` with the sliding direction
    ``d = sign(v)`` (or ``mode``, see :func:`friction_mode`): it opposes the motion and falls
    from the static force ``Fs`` at rest towards the Coulomb force ``Fc`` over about
    ``v_stribeck`` [m/s]. 0 where ``d = 0`` and everywhere with friction off (``Fs = Fc = 0``).
    """
    v = np.asarray(v, dtype=np.float64)
    d = np.sign(v) if mode is None else np.asarray(mode, dtype=np.float64)
    w = v * (1.0 / np.asarray(params.v_stribeck, dtype=np.float64))
    return np.asarray(d * (params.Fc + (params.Fs - params.Fc) * np.exp(-(w * w))))


def _stop_velocity(pos: np.ndarray, vel: np.ndarray, params: ParamsLike) -> np.ndarray:
    """Velocity with the part into an end stop removed (0 into a stop the piston rests on)."""
    at_hi = pos >= params.x_stop
    at_lo = pos <= -params.x_stop
    return np.where(at_hi, np.minimum(vel, 0.0), np.where(at_lo, np.maximum(vel, 0.0), vel))


def friction_mode(x: np.ndarray, fd: np.ndarray | float, params: ParamsLike) -> np.ndarray:
    """Friction mode of state(s) ``x`` (Karnopp): -1 or +1 sliding direction, 0 stuck.

    With the velocity ``v`` (end stops applied) and the applied force
    ``F_app = A (P1 - P2) - fd`` [N]: outside the stick band, ``|v| > v_stick``, the mode is
    ``sign(v)``; inside it the piston counts as at rest, 0 (stuck) while ``|F_app| <= Fs`` and
    ``sign(F_app)`` (breakaway) beyond. 0 for sets without friction (``Fs = 0``).

    Parameters
    ----------
    x : ndarray, shape (5,) or (B, 5)
    fd : float or ndarray, shape (B,)
        Disturbance force [N] (saturated to ``+-FD_MAX``).
    """
    x = np.asarray(x, dtype=np.float64)
    v_eff = _stop_velocity(x[..., X], x[..., V], params)
    f_app = params.A * (x[..., P1] - x[..., P2]) - np.clip(fd, -FD_MAX, FD_MAX)
    band = np.abs(v_eff) <= params.v_stick
    mode = np.where(band, np.where(np.abs(f_app) <= params.Fs, 0.0, np.sign(f_app)),
                    np.sign(v_eff))
    return np.asarray(np.where(np.asarray(params.Fs) > 0.0, mode, 0.0))


def chamber_volumes(x: np.ndarray | float, params: ParamsLike
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Chamber volumes [m^3] and their derivatives with respect to x [m^2].

    ``V1 = max(V10 + A x, V_dead)``, ``V2 = max(V20 - A x, V_dead)``; the derivative is
    ``+A`` / ``-A`` off the floor and 0 on it. ``x`` is clamped to the stroke first.

    Returns
    -------
    (V1, V2, dV1/dx, dV2/dx)
    """
    xc = np.clip(x, -params.x_stop, params.x_stop)
    raw1 = params.V10 + params.A * xc
    raw2 = params.V20 - params.A * xc
    v1 = np.maximum(raw1, params.V_dead)
    v2 = np.maximum(raw2, params.V_dead)
    d1 = np.where(raw1 > params.V_dead, params.A, 0.0)
    d2 = np.where(raw2 > params.V_dead, -params.A, 0.0)
    return v1, v2, d1, d2


def rhs(t: float, x: np.ndarray, u: np.ndarray | float, params: ParamsLike,
        fd: np.ndarray | float = 0.0, mode: np.ndarray | float | None = None) -> np.ndarray:
    """Time derivative of the state, corrected eqs (1)-(6) (numpy reference path).

    Parameters
    ----------
    t : float
        Time [s] (unused: the model is time invariant; kept for the ``f(t, x, u, params)``
        convention).
    x : ndarray, shape (5,) or (B, 5), or 6 columns
        State ``[x [m], v [m/s], P1 [Pa abs], P2 [Pa abs], xv [m]]``, with the supply
        reservoir pressure ``Pr`` [Pa abs] as a sixth column (module docstring).
    u : float or ndarray, shape (B,)
        Valve voltage [V], saturated to ``+-u_max``.
    params : PlantParams or ParamArrays
        One parameter set, or B sets (then ``x`` is (B, 5) or broadcasts).
    fd : float or ndarray, shape (B,)
        Disturbance force [N], opposing positive x; saturated to ``+-FD_MAX``.
    mode : float or ndarray, shape (B,), optional
        Friction mode held over an integration substep (:func:`friction_mode` of the state at
        its start: -1, +1 sliding direction, 0 stuck); default: the mode of ``x`` itself. Used
        only by sets with friction on.

    Returns
    -------
    ndarray, same shape as the broadcast state
        ``[x', v', P1', P2', xv']`` (and ``Pr'`` for a 6-column state; 0 for sets with the
        ideal supply, whose flows take ``Ps``). With friction on and the piston stuck (mode 0)
        ``x' = v' = 0`` and the chambers see no volume change; sliding (mode ``d``),
        ``v' = (A (P1 - P2) - fd - b v - F_f) / M`` with ``F_f`` of :func:`sliding_friction`.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 0 or x.shape[-1] not in (N_STATE, N_STATE_SUPPLY):
        raise PlantError(f'a state has 5 or 6 columns, got shape {x.shape!r}')
    pos, vel, p1, p2, xv = (x[..., i] for i in range(N_STATE))
    x_stop = params.x_stop
    at_hi = pos >= x_stop
    at_lo = pos <= -x_stop
    v_eff = _stop_velocity(pos, vel, params)
    fd_c = np.clip(fd, -FD_MAX, FD_MAX)
    force = params.A * (p1 - p2) - params.b * v_eff - fd_c
    acc = force / params.M
    fric = np.asarray(params.Fs) > 0.0
    if np.any(fric):
        # friction (eq 2): stuck (mode 0) or sliding in the direction of the mode
        d = friction_mode(x, fd_c, params) if mode is None else np.asarray(mode, np.float64)
        f_app = params.A * (p1 - p2) - fd_c
        stuck = fric & (d == 0.0)
        acc_f = (f_app - params.b * v_eff - sliding_friction(v_eff, params, d)) / params.M
        acc = np.where(fric, np.where(stuck, 0.0, acc_f), acc)
        v_eff = np.where(stuck, 0.0, v_eff)
    blocked = ((at_hi & (v_eff == 0.0) & (acc > 0.0))
               | (at_lo & (v_eff == 0.0) & (acc < 0.0)))
    acc = np.where(blocked, 0.0, acc)

    v1, v2, dv1, dv2 = chamber_volumes(pos, params)
    reservoir = np.asarray(params.supply_volume) > 0.0
    pr = None
    if x.shape[-1] == N_STATE_SUPPLY and np.any(reservoir):
        pr = np.where(reservoir, x[..., PR], params.Ps)  # the ideal supply takes Ps
    m1, m2 = chamber_flows(p1, p2, xv, params, pr)
    grt = params.gamma * params.R * params.T
    ag = params.alpha * params.gamma
    dp1 = (grt * m1 - ag * p1 * dv1 * v_eff) / v1
    dp2 = (grt * m2 - ag * p2 * dv2 * v_eff) / v2
    # ideal relief at the pressure bounds: a chamber at Ps (Patm) cannot rise (fall) further
    dp1 = np.where(((p1 >= params.Ps) & (dp1 > 0.0)) | ((p1 <= params.Patm) & (dp1 < 0.0)),
                   0.0, dp1)
    dp2 = np.where(((p2 >= params.Ps) & (dp2 > 0.0)) | ((p2 <= params.Patm) & (dp2 < 0.0)),
                   0.0, dp2)

    u_c = np.clip(u, -params.u_max, params.u_max)
    dxv = (params.kv * u_c - xv) / params.tau_v
    if x.shape[-1] == N_STATE:
        return np.stack(np.broadcast_arrays(v_eff, acc, dp1, dp2, dxv), axis=-1)
    dpr = np.zeros(np.shape(pos))
    if pr is not None:
        # supply reservoir: line inflow from Ps minus the valve's draw, relief at Ps and Patm
        net = params.supply_conductance * (params.Ps - pr) - supply_flow(p1, p2, xv, params, pr)
        dpr = np.where(reservoir, grt * net / np.where(reservoir, params.supply_volume, 1.0),
                       0.0)
        dpr = np.where(((pr >= params.Ps) & (dpr > 0.0)) | ((pr <= params.Patm) & (dpr < 0.0)),
                       0.0, dpr)
    return np.stack(np.broadcast_arrays(v_eff, acc, dp1, dp2, dxv, dpr), axis=-1)


def project(x: np.ndarray, params: ParamsLike) -> np.ndarray:
    """Project a state onto the physical set (end stops, pressure bounds, spool stroke).

    Position clamped to ``[-x_stop, x_stop]`` with the velocity into a stop set to zero;
    pressures clamped to ``[Patm, Ps]``; spool clamped to ``+-kv u_max``; a sixth column, the
    supply reservoir pressure, clamped to ``[Patm, Ps]`` (set to ``Ps`` for sets with the ideal
    supply). Returns a new array.
    """
    x = np.array(x, dtype=np.float64, copy=True)
    if x.ndim == 0 or x.shape[-1] not in (N_STATE, N_STATE_SUPPLY):
        raise PlantError(f'a state has 5 or 6 columns, got shape {x.shape!r}')
    pos = x[..., X]
    vel = x[..., V]
    hi = pos >= params.x_stop
    lo = pos <= -params.x_stop
    x[..., V] = np.where(hi, np.minimum(vel, 0.0), np.where(lo, np.maximum(vel, 0.0), vel))
    x[..., X] = np.clip(pos, -params.x_stop, params.x_stop)
    x[..., P1] = np.clip(x[..., P1], params.Patm, params.Ps)
    x[..., P2] = np.clip(x[..., P2], params.Patm, params.Ps)
    xv_max = params.kv * params.u_max
    x[..., XV] = np.clip(x[..., XV], -xv_max, xv_max)
    if x.shape[-1] == N_STATE_SUPPLY:
        x[..., PR] = np.where(np.asarray(params.supply_volume) > 0.0,
                              np.clip(x[..., PR], params.Patm, params.Ps), params.Ps)
    return x


def stick(x: np.ndarray, mode: np.ndarray | float, fd: np.ndarray | float,
          params: ParamsLike) -> np.ndarray:
    """Karnopp sticking after an integration substep (friction on, ``Fs > 0``).

    The velocity is set to exactly 0 where friction holds the piston: the applied force
    ``|A (P1 - P2) - fd| <= Fs`` and the velocity is inside the stick band ``|v| <= v_stick`` or
    passed through rest during the substep (``v d < 0`` for the mode ``d`` held over it). With
    ``x' = v' = 0`` of a stuck piston in :func:`rhs` the position then stays exactly constant
    until ``|F_app|`` exceeds ``Fs``. Sets without friction are returned unchanged.

    Parameters
    ----------
    x : ndarray, shape (5,) or (B, 5)
        State after the substep (projected, :func:`project`).
    mode : float or ndarray, shape (B,)
        Friction mode held over the substep (:func:`friction_mode` at its start).
    fd : float or ndarray, shape (B,)
        Disturbance force held over the substep [N] (saturated to ``+-FD_MAX``).
    """
    fric = np.asarray(params.Fs) > 0.0
    if not np.any(fric):
        return np.asarray(x)
    x = np.array(x, dtype=np.float64, copy=True)
    vel = x[..., V]
    f_app = params.A * (x[..., P1] - x[..., P2]) - np.clip(fd, -FD_MAX, FD_MAX)
    caught = (np.abs(vel) <= params.v_stick) | (vel * mode < 0.0)
    held = fric & caught & (np.abs(f_app) <= params.Fs)
    x[..., V] = np.where(held, 0.0, vel)
    return x


def initial_state(params: ParamsLike, position: float | np.ndarray | None = None) -> np.ndarray:
    """State at rest, valve centred, both chambers at the null pressure ``P0``.

    With the supply reservoir (:func:`state_size` 6) its pressure is ``Ps`` (charged).

    Parameters
    ----------
    params : PlantParams or ParamArrays
    position : float or ndarray, optional
        Piston position [m]; default ``params.x_init`` (0 at nominal).

    Returns
    -------
    ndarray, shape (5,) for PlantParams, (B, 5) for ParamArrays (6 columns with the supply
    reservoir)
    """
    pos = params.x_init if position is None else position
    pos_a = np.asarray(pos, dtype=np.float64)
    if not np.all(np.isfinite(pos_a)) or np.any(np.abs(pos_a) > params.x_stop):
        raise PlantError(f'position {pos!r} [m] is not within the end stops')
    p0 = np.asarray(params.P0, dtype=np.float64)
    shape = np.broadcast_shapes(pos_a.shape, p0.shape)
    n_cols = state_size(params)
    out = np.zeros(shape + (n_cols,))
    out[..., X] = pos_a
    out[..., P1] = p0
    out[..., P2] = p0
    if n_cols == N_STATE_SUPPLY:
        out[..., PR] = params.Ps
    return out


def flow_stiffness_bound(params: ParamsLike) -> np.ndarray:
    """Upper bound of the pneumatic flow eigenvalue ``|dP'/dP|`` [1/s], per parameter set.

    The slope of eq (6) with respect to a chamber pressure is largest at ``Pd/Pu = 1``, where
    it is ``C1 Kf o a / sqrt(T)`` for an opening ``o`` (``a`` of
    :func:`~pneu_plant_sim.flow.regularization_coefficients`); with the largest total opening of
    a chamber's two edges, ``kv u_max + 2 x_leak``, and the smallest volume ``V_dead``:
    ``gamma R T C1 Kf (kv u_max + 2 x_leak) a / (sqrt(T) V_dead)``. 2.63e4 1/s at nominal.
    With valve effects the spool opening is ``max(1, flow_gain_ratio) kv u_max`` and the
    laminar leak adds ``2 gamma R T G / V_dead`` (``G = q_leak / (Ps - Patm)``).

    With the supply reservoir the pressure mode of a chamber coupled to the reservoir is
    faster by the reservoir's own rate, the same flow slope over ``V_s`` plus its line:
    ``gamma R T (C1 Kf o a / sqrt(T) + 2 G + G_s) / V_s`` (0 with the ideal supply), added.
    """
    k = params.derived if isinstance(params, ParamArrays) else kernel_constants(params.as_dict())
    grt, coeff, slope_a = k[:, K_GAMMA_R_T], k[:, K_FLOW_COEFF], k[:, K_REG_SLOPE]
    opening = k[:, K_XV_MAX] * np.maximum(k[:, K_RETRACT_GAIN], 1.0) + 2.0 * k[:, K_X_LEAK]
    leak = k[:, K_LEAK_CONDUCTANCE]
    chambers = grt * coeff * opening * slope_a / k[:, K_V_DEAD] + grt * 2.0 * leak / k[:, K_V_DEAD]
    reservoir = grt * k[:, K_INV_SUPPLY_VOLUME] * (coeff * opening * slope_a + 2.0 * leak
                                                   + k[:, K_SUPPLY_CONDUCTANCE])
    return np.asarray(chambers + reservoir)


def friction_stiffness_bound(params: ParamsLike) -> np.ndarray:
    """Upper bound of the friction eigenvalue ``|dv'/dv|`` of the Stribeck curve [1/s].

    The slope of ``(Fs - Fc) exp(-(v / v_stribeck)^2)`` is largest at ``v = v_stribeck /
    sqrt(2)``: ``sqrt(2) exp(-1/2) (Fs - Fc) / v_stribeck``; divided by ``M``. 0 with friction
    off.
    """
    k = params.derived if isinstance(params, ParamArrays) else kernel_constants(params.as_dict())
    return np.asarray(math.sqrt(2.0) * math.exp(-0.5) * k[:, K_STRIBECK_DROP]
                      * k[:, K_INV_V_STRIBECK] * k[:, K_INV_MASS])
