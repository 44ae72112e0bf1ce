"""PD-like IT2 fuzzy controller (paper 2.2, Fig. 4) and its baselines behind one interface.

Each type is a PD (the PD-like FLC of the paper for the fuzzy types) for ``Ki = 0`` and gets
the same integral path ``w`` (with the same anti-windup and rest-zone freezing) for
``Ka Ki > 0``: the PID-like fuzzy controller is the PD-like FLC plus an integral term.

Signal flow of one step (all three ``controller_type`` values share it)::

    e  = r - y                                      error [m]
    de = D(s) e  or  -D(s) y                        filtered error rate [m/s],
         D(s) = s / (tau_d s + 1)                   (derivative_on = 'error' | 'measurement')
    x1 = sat(Kp e),  x2 = sat(Kd de)                scaled inputs, clipped to the universe [-]
    'it2': [z_l, z_r] = FLS(x1, x2)                 Table 2 rule base, KM (eqs 14-18)
           core = Ka (z_l + z_r) / 2 + w            eq 19 [V], plus the integral term
    't1' : same with zero footprint (sigma = (sigma_lower + sigma_upper)/2, level midpoints)
    'pid': core = Ka (Kp e + Kd de) + w
           w: integral term [V] of every type, back-calculation anti-windup
              (no integral state when Ka Ki = 0: w = 0, the PD and the PD-like FLCs)
    F  = A (p1 - p2),  F_hp = W(s) F,  W(s) = tau_w s / (tau_w s + 1)   piston force [N]
    u  = core - k_pf F_hp                           normal law [V]
    compensation (every field 0 = off, below)       u -> u_c [V]
    cmd_unsat = u_c;  command = clip(u_c, u_min, u_max)   [V]

Friction and overlap compensation (doc/controller.md, section 'Friction and overlap
compensation'; :data:`~.config.COMPENSATION_FIELDS`, all 0 by default, and then ``u_c = u``
exactly)::

    rest_k = |e| <= e_rest + e_rest_hyst   if rest_{k-1}     rest zone with hysteresis
             |e| <  e_rest                 otherwise         (never with e_rest = 0)
    entry_k = F_k if rest_k and not rest_{k-1}, else entry_{k-1}   force at zone entry [N]
    rest:      u_c = -k_rest (F - hold_share entry)          hold law (0 V for k_rest = 0)
    otherwise: v_a = -sign(e) de                             approach speed [m/s]
               u = u - k_brake (v_a - sqrt(2 a_brake |e|)) sign(e)
                                if v_a > sqrt(2 a_brake |e|) braking curve (k_brake > 0)
               u = u + kd_fine de   if |e| < e_fine          fine-zone damping, the term
                                                             clipped to +-u_fine_max if > 0
               u = u + u_breakaway sign(e)                   breakaway feed-forward
               g_k = g_{k-1}^+ + stall_rate dt   if |de| < v_stall, |e| >= e_fine, e > 0
                     g_{k-1}^- - stall_rate dt   if |de| < v_stall, |e| >= e_fine, e < 0
                     0                           otherwise (moving, fine or rest zone)
               u = u + g_k                                   stall ramp (stall_rate > 0)
               u_c = u + u_overlap s(u),                     overlap inverse
               s(u) = clip(u / u_overlap_band, -1, 1)
               (s = sign(u) for u_overlap_band = 0; u_c = u for u_overlap = 0)

(``g^+ = max(g, 0)``, ``g^- = min(g, 0)``: the ramp [V] starts again from 0 when the error
changes sign; ``dt`` is 0 at the first step.) The braking curve caps the approach speed at
that of a constant deceleration ``a_brake`` to the target: a normal law tuned to approach
fast no longer arrives at the band at speed. The bound ``u_fine_max`` keeps the fine-zone
damping of a creeping piston and limits its kicks on a piston that enters the zone fast. The
stall ramp breaks a piston away that stalls outside the fine zone (stiction, the valve's
overlap and null leakage against a small command): it grows the command towards the target
until the piston moves and drops back to 0 at once, when the friction falls from static to
Coulomb, so the slip is not driven further; inside the fine zone the breakaway is left to
``u_breakaway`` and ``kd_fine``.

The hold law is sent without the overlap inverse: it acts through the valve's own overlap,
so it drives the force towards ``hold_share entry`` only while ``|k_rest (F - hold_share
entry)|`` is beyond the dead band and leaves the valve closed once it is close, however noisy
the pressures. ``hold_share = 0`` vents the chambers (reference 0 N); ``hold_share = 1`` holds
the force with which the piston reached the target, i.e. the load it carries, against the
valve's null leakage (doc/controller.md, 'The hold law under a load').

In the rest zone the integral is frozen (neither the error nor the back-calculation moves
it); the filters keep running, so the normal law resumes without a kick. The outputs
``error_rate``, ``z_lower``, ``z_upper`` and ``pressure_term`` are the normal law's also in the
rest zone; ``cmd_unsat`` is always ``u_c``.

Input scaling: ``Kp`` is in 1/m (``Kp e`` is in universe units), ``Kd`` in s/m, ``Ka`` in V per
output unit. The PID baseline uses the same scaling with the linear surface ``z = x1 + x2``
and no universe clipping, so ``Ka Kp`` is its proportional gain [V/m], ``Ka Kd`` its derivative
gain [V s/m] and ``Ka Ki`` its integral gain [V/(m s)]. For the fuzzy types ``Ka Ki`` is the
integral gain too [V/(m s)]: the integral path integrates the error itself, not a fuzzy output
(it is not clipped to the universe), beside the small-signal PD gains ``Ka Kp dz/dx1`` and
``Ka Kd dz/dx2`` of the surface at the origin.

Pressure feedback (beyond the paper, off by default, ``k_pf = 0`` is exactly the paper's
controller): the piston force ``A (p1 - p2)`` through a washout filter acts like acceleration
feedback (damps the pneumatic spring-mass resonance) and, because the washout blocks DC, adds
nothing in steady state under a constant load force.

Discretization (backward Euler at the measured ``dt``)::

    de_k   = (tau_d de_{k-1} + s_k - s_{k-1}) / (tau_d + dt)      s = e or -y
    F_hp,k = tau_w / (tau_w + dt) (F_hp,{k-1} + F_k - F_{k-1})
    w_k    = w_{k-1} + dt Ka Ki e_k + min(kt dt, 1) (command_{k-1} - cmd_unsat_{k-1})
                                                  if Ka Ki > 0 (any type), else w_k = 0

The integral state ``w`` is the integral term itself [V]: the integral of
``Ka Ki e + kt (command - cmd_unsat)`` (back-calculation, ``kt = 1/T_t``; the term ``kt dt`` is
capped at 1 so that a large ``kt dt`` cannot overshoot). As in textbook back-calculation
(Astrom & Hagglund; control_toolbox ``Pid`` updates ``i_term`` only for a nonzero ``i_gain``),
the tracking term only corrects an integrator that exists: with ``Ka Ki = 0`` (a PD, or a
PD-like FLC) there is no integral state, ``w`` is exactly 0 whatever the saturation
(otherwise the tracking term alone would integrate the saturation excess into a permanent
offset), and a ``w`` left by an earlier config with ``Ki > 0`` is dropped at the next step.
The fuzzy types add ``w`` to their core only when they have an integral state, so with
``Ki = 0`` their outputs are those of the PD-like FLC bit for bit.

The first step after construction or :meth:`Controller.reset` has no ``dt``: the rate and the
washout output are 0 and the integrator does not move (no kick at start-up).

Time: ``dt = t_s - t_prev``. ``dt == 0`` returns the previous output unchanged (no state
change). ``dt < 0`` raises :class:`FuzzyError` and changes nothing; the caller decides (the
node resets on clock jumps).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ..errors import FuzzyError
from ..fuzzy.compiled import evaluate_levels, level_table
from ..fuzzy.rules import CompiledFLS
from .config import ControllerConfig, fls_from_config

__all__ = ['Controller', 'ControllerConstants', 'StepOutput', 'controller_constants']


class StepOutput(NamedTuple):
    """Result of one :meth:`Controller.step` (immutable).

    Attributes
    ----------
    command : float
        Saturated valve command [V].
    cmd_unsat : float
        Command before saturation [V].
    saturated : bool
        ``command != cmd_unsat``.
    error : float
        ``e = r - y`` [m].
    error_rate : float
        Filtered error rate ``de`` [m/s] (``-dy/dt`` for ``derivative_on='measurement'``).
    z_lower, z_upper : float
        Type-reduced interval ``[z_l, z_r]`` [-] (equal for ``'t1'``; NaN for ``'pid'``).
    pressure_term : float
        ``k_pf F_hp`` [V], subtracted from the command.
    """

    command: float
    cmd_unsat: float
    saturated: bool
    error: float
    error_rate: float
    z_lower: float
    z_upper: float
    pressure_term: float


class ControllerConstants(NamedTuple):
    """What one step needs of a :class:`~.config.ControllerConfig`, precomputed (SI units)."""

    is_pid: bool
    fls: CompiledFLS
    # fls as a one-member stack for fuzzy.compiled.evaluate_levels
    level_tables: tuple[tuple[float, ...]]  # (level_table(fls),)
    orders_lower: tuple[tuple[int, ...]]  # (fls.order_lower,)
    orders_upper: tuple[tuple[int, ...]]  # (fls.order_upper,)
    kp: float
    kd: float
    ka: float
    ki: float
    kt: float
    has_integral: bool  # Ka Ki != 0 (any type): has an integral state
    back_calculation: bool  # antiwindup_strategy == 'back_calculation'
    derivative_on_measurement: bool
    tau_d: float
    universe_min: float
    universe_max: float
    u_min: float
    u_max: float
    k_pf: float
    tau_w: float
    piston_area_m2: float
    u_overlap: float
    u_overlap_band: float
    e_rest: float
    e_rest_hyst: float
    k_rest: float
    hold_share: float
    e_fine: float
    kd_fine: float
    u_breakaway: float
    v_stall: float
    stall_rate: float
    a_brake: float
    k_brake: float
    u_fine_max: float


def controller_constants(config: ControllerConfig) -> ControllerConstants:
    """The :class:`ControllerConstants` of ``config`` (:class:`FuzzyError` if not a config)."""
    if not isinstance(config, ControllerConfig):
        msg = f'config={config!r} is not a ControllerConfig'
        raise FuzzyError(msg)
    fls = fls_from_config(config).compile()
    return ControllerConstants(
        is_pid=config.controller_type == 'pid', fls=fls, level_tables=(level_table(fls),),
        orders_lower=(fls.order_lower,), orders_upper=(fls.order_upper,),
        kp=config.kp, kd=config.kd, ka=config.ka, ki=config.ki, kt=config.kt,
        has_integral=config.ka * config.ki != 0.0,
        back_calculation=config.antiwindup_strategy == 'back_calculation',
        derivative_on_measurement=config.derivative_on == 'measurement', tau_d=config.tau_d,
        universe_min=config.universe_min, universe_max=config.universe_max,
        u_min=config.u_min, u_max=config.u_max,
        k_pf=config.k_pf, tau_w=config.tau_w, piston_area_m2=config.piston_area_m2,
        u_overlap=config.u_overlap, u_overlap_band=config.u_overlap_band, e_rest=config.e_rest,
        e_rest_hyst=config.e_rest_hyst, k_rest=config.k_rest, hold_share=config.hold_share,
        e_fine=config.e_fine, kd_fine=config.kd_fine, u_breakaway=config.u_breakaway,
        v_stall=config.v_stall, stall_rate=config.stall_rate,
        a_brake=config.a_brake, k_brake=config.k_brake,
        u_fine_max=config.u_fine_max)


_NAN = math.nan


class Controller:
    """Stateful scalar controller (what the node calls once per state message).

    Parameters
    ----------
    config : ControllerConfig, optional
        Defaults to ``ControllerConfig()``.

    Examples
    --------
    >>> c = Controller()
    >>> out = c.step(0.0, 0.1, 0.0, 3.7e5, 3.7e5)
    >>> round(out.command, 3), out.saturated
    (2.848, False)
    """

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self._config = ControllerConfig() if config is None else config
        self._constants = controller_constants(self._config)
        self.reset()

    @property
    def config(self) -> ControllerConfig:
        """The active configuration."""
        return self._config

    @property
    def last_output(self) -> StepOutput | None:
        """The output of the last step, None after a reset."""
        return self._last

    @property
    def integral(self) -> float:
        """Integral state ``w`` [V] of any type (the integral term; 0 without one,
        ``Ka Ki = 0``)."""
        return self._integral

    @property
    def at_rest(self) -> bool:
        """Whether the last step was in the rest zone (``e_rest``; False after a reset)."""
        return self._rest

    def reset(self) -> None:
        """Forget all filter and integrator states and the previous time."""
        self._t_prev: float | None = None
        self._y_prev = 0.0  # [m]
        self._r_prev = 0.0  # [m]
        self._error_rate = 0.0  # filtered de [m/s]
        self._force_prev = 0.0  # A (p1 - p2) [N]
        self._force_hp = 0.0  # washout output F_hp [N]
        self._integral = 0.0  # integral term w [V]
        self._rest = False  # in the rest zone (e_rest) at the last step
        self._force_entry = 0.0  # A (p1 - p2) at the last rest-zone entry [N]
        self._stall = 0.0  # stall ramp [V]
        self._last: StepOutput | None = None

    def set_config(self, config: ControllerConfig) -> None:
        """Apply a new (validated) config atomically; filter and integrator states are kept."""
        constants = controller_constants(config)
        self._config, self._constants = config, constants

    def with_config(self, config: ControllerConfig) -> Controller:
        """A copy with ``config`` and this controller's states."""
        new = Controller.__new__(Controller)
        new.__dict__.update(self.__dict__)
        new.set_config(config)
        return new

    def step(self, t_s: float, r: float, y: float, p1: float, p2: float) -> StepOutput:
        """Advance to time ``t_s`` and compute the valve command.

        Parameters
        ----------
        t_s : float
            Time of the measurement [s] (message stamp).
        r : float
            Setpoint position [m].
        y : float
            Measured position [m].
        p1, p2 : float
            Chamber pressures [Pa] (absolute or gauge; only the difference is used).

        Returns
        -------
        StepOutput

        Raises
        ------
        FuzzyError
            On a non-finite input or when time goes backwards (``dt < 0``); the state is then
            unchanged.
        """
        isf = math.isfinite
        if not (isf(t_s) and isf(r) and isf(y) and isf(p1) and isf(p2)):
            msg = (f'non-finite controller input t_s={t_s!r}, r={r!r}, y={y!r}, p1={p1!r}, '
                   f'p2={p2!r}')
            raise FuzzyError(msg)
        c = self._constants
        t_prev = self._t_prev
        e = r - y
        force = c.piston_area_m2 * (p1 - p2)
        w = self._integral
        rest = False  # rest zone with hysteresis (off for e_rest = 0)
        force_entry = self._force_entry
        if c.e_rest > 0.0:
            rest = abs(e) <= c.e_rest + c.e_rest_hyst if self._rest else abs(e) < c.e_rest
            if rest and not self._rest:  # entering the zone: the force the hold law refers to
                force_entry = force
        if t_prev is None:
            dt = 0.0
            de = 0.0
            force_hp = 0.0
        else:
            dt = t_s - t_prev
            if dt <= 0.0:
                if dt == 0.0:
                    return self._last  # type: ignore[return-value]
                msg = f'time went backwards: t_s={t_s!r} < previous t_s={t_prev!r}'
                raise FuzzyError(msg)
            if c.derivative_on_measurement:
                ds = self._y_prev - y
            else:
                ds = e - (self._r_prev - self._y_prev)
            de = (c.tau_d * self._error_rate + ds) / (c.tau_d + dt)
            force_hp = c.tau_w / (c.tau_w + dt) * (self._force_hp + force - self._force_prev)
            if c.has_integral and not rest:  # frozen in the rest zone
                w = w + dt * c.ka * c.ki * e
                if c.back_calculation:
                    last: StepOutput = self._last  # type: ignore[assignment]
                    gain = c.kt * dt
                    w = w + (gain if gain < 1.0 else 1.0) * (last.command - last.cmd_unsat)
        if not c.has_integral:
            w = 0.0  # no integral term: a PD or a PD-like FLC (Ka Ki = 0)
        if c.is_pid:
            z_l = z_r = _NAN
            core = c.ka * (c.kp * e + c.kd * de) + w
        else:
            lo, hi = c.universe_min, c.universe_max
            x1 = c.kp * e
            x1 = lo if x1 < lo else (hi if x1 > hi else x1)
            x2 = c.kd * de
            x2 = lo if x2 < lo else (hi if x2 > hi else x2)
            z_l, z_r = evaluate_levels(c.level_tables, 0, c.orders_lower, c.orders_upper, x1, x2,
                                       [0.0] * 5, [0.0] * 5)
            core = c.ka * (0.5 * (z_l + z_r))
            if c.has_integral:  # the PID-like FLC (added only then: Ki = 0 stays bit for bit)
                core = core + w
        pressure_term = c.k_pf * force_hp
        u = core - pressure_term
        stall = 0.0  # stall ramp [V] (0 in the rest zone and while moving)
        if rest:
            u = -(c.k_rest * (force - c.hold_share * force_entry))
        else:
            if c.k_brake > 0.0:  # braking curve: approach speed above sqrt(2 a_brake |e|)
                a2 = 2.0 * c.a_brake
                if e > 0.0:
                    excess = -de - math.sqrt(a2 * e)
                    if excess > 0.0:
                        u = u - c.k_brake * excess
                elif e < 0.0:
                    excess = de - math.sqrt(-a2 * e)
                    if excess > 0.0:
                        u = u + c.k_brake * excess
            if c.kd_fine > 0.0 and abs(e) < c.e_fine:
                if c.u_fine_max > 0.0:  # the damping term bounded to +-u_fine_max
                    u = u + min(max(c.kd_fine * de, -c.u_fine_max), c.u_fine_max)
                else:
                    u = u + c.kd_fine * de
            if c.u_breakaway > 0.0:
                if e > 0.0:
                    u = u + c.u_breakaway
                elif e < 0.0:
                    u = u - c.u_breakaway
            if c.stall_rate > 0.0:  # outside the fine zone
                if abs(de) < c.v_stall and abs(e) >= c.e_fine:
                    prev = self._stall
                    if e > 0.0:
                        stall = (prev if prev > 0.0 else 0.0) + c.stall_rate * dt
                    elif e < 0.0:
                        stall = (prev if prev < 0.0 else 0.0) - c.stall_rate * dt
                u = u + stall
        if c.u_overlap > 0.0 and not rest:  # the hold law acts through the valve's overlap
            band = c.u_overlap_band
            if band > 0.0:
                s = u / band
                s = -1.0 if s < -1.0 else (1.0 if s > 1.0 else s)
            else:
                s = 1.0 if u > 0.0 else (-1.0 if u < 0.0 else 0.0)
            u = u + c.u_overlap * s
        command = c.u_min if u < c.u_min else (c.u_max if u > c.u_max else u)
        out = StepOutput(command, u, command != u, e, de, z_l, z_r, pressure_term)
        self._t_prev = t_s
        self._y_prev = y
        self._r_prev = r
        self._error_rate = de
        self._force_prev = force
        self._force_hp = force_hp
        self._integral = w
        self._rest = rest
        self._force_entry = force_entry
        self._stall = stall
        self._last = out
        return out
