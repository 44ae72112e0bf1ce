"""Configuration of the controller: :class:`ControllerConfig`, its ranges, choices and defaults.

One frozen, validated record of every field of the three controller types (``'it2'``,
``'t1'``, ``'pid'``; equations in :mod:`.controller`), the per-type default gains
:data:`DEFAULT_GAINS`, the inclusive :data:`PARAM_RANGES` (units, descriptions: they feed the
node's parameter descriptors), the string :data:`CHOICES`, and :func:`fls_from_config`, the
fuzzy system of a config. Imported by the scalar controller, the batch controller, both
engines, the node and the tuner; it imports only the fuzzy core.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields, replace
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from ..errors import FuzzyError
from ..fuzzy.rules import IT2FLS, N_LEVELS, N_SETS
from ..fuzzy.sets import GaussianUncertainStd

__all__ = ['ANTIWINDUP_STRATEGIES', 'CHOICES', 'COMPENSATION_FIELDS', 'CONTROLLER_TYPES',
           'DEFAULT_GAINS',
           'DERIVATIVE_SOURCES', 'PARAM_RANGES', 'ControllerConfig', 'ParamRange',
           'fls_from_config']

CONTROLLER_TYPES = ('it2', 't1', 'pid')
DERIVATIVE_SOURCES = ('measurement', 'error')
ANTIWINDUP_STRATEGIES = ('back_calculation', 'none')

# ---------------------------------------------------------------------------------------------
# Defaults (the paper gives none of these; see the README for the reasoning).
#: Universe of both scaled inputs [-]: Kp e and Kd de are clipped to it.
DEFAULT_UNIVERSE = (-1.0, 1.0)
#: Centres of Low, Medium, High [-]: the ends and the middle of the universe.
DEFAULT_CENTERS = (-1.0, 0.0, 1.0)
#: Lower-MF sigma [-]; with the upper 0.6 a +-20 % footprint around sigma 0.5 (neighbours
#: cross at grade exp(-0.5) = 0.61 for sigma 0.5: smooth, monotone surface).
DEFAULT_SIGMA_LOWER = (0.4, 0.4, 0.4)
#: Upper-MF sigma [-] (the wider Gaussian).
DEFAULT_SIGMA_UPPER = (0.6, 0.6, 0.6)
#: Consequent levels L1..L5, lower ends: equally spaced and symmetric about 0 (so e = de = 0
#: gives 0 V), each widened by a common half-width 0.05. A common width leaves
#: (z_l + z_r)/2 unchanged (README, 'Defaults and why'); it records the consequent
#: uncertainty and gives the tuner uneven widths to work from.
DEFAULT_LEVELS_LOWER = (-1.05, -0.55, -0.05, 0.45, 0.95)
#: Consequent levels L1..L5, upper ends.
DEFAULT_LEVELS_UPPER = (-0.95, -0.45, 0.05, 0.55, 1.05)

#: Gains of the fuzzy types: ``kp`` 1/m, ``kd`` s/m, ``ka`` V (see :class:`ControllerConfig`
#: and doc/controller.md, "Default gains"). Both chosen the same way, on the loop of
#: ``ca_tuner.scoring.margins`` (surface slopes at the origin, plant at its operating point):
#: a grid kp 3..8 (0.5) x kd 0.04..0.16 (0.02) x ka 7..13 (1) kept the points that meet
#: ``ca_tuner.scoring.margins.MarginLimits()`` at the nominal plant and every Table 1 corner
#: with GM >= 7 dB (1 dB above the limit), then the fastest worst-corner 2 % settling of a
#: 0.1 m step on the nonlinear plant (1 ms, 3 s; nominal + 32 corners) won. Measured:
#: 'it2' small-signal 15.3 V/m and 0.111 V s/m; worst corner GM 7.11 dB, PM 76.9 deg,
#: DM 98 ms; settling 0.331 s nominal, 0.497 s worst, overshoot <= 2.1 %.
#: 't1' small-signal 15.3 V/m and 0.136 V s/m; worst corner GM 7.16 dB, PM 78.1 deg,
#: DM 99 ms; settling 0.329 s nominal, 0.523 s worst, overshoot <= 0.6 %.
#: (The former shared kp 5, kd 0.1, ka 12 left the worst corner 4.4 dB for 'it2', and 2.7 dB,
#: 22 deg for 't1', whose step then did not settle on the worst corner within 3 s.)
_IT2_GAINS = {'kp': 5.5, 'kd': 0.04, 'ka': 8.0}
_T1_GAINS = {'kp': 4.5, 'kd': 0.04, 'ka': 8.0}

#: PD baseline gains: ``ka = 1`` so ``kp`` = 15 V/m and ``kd`` = 0.2 V s/m are the proportional
#: and derivative gains themselves, ``ki = 0`` (the shared default).
#:
#: Designed on the nominal linearization (``pneu_plant_sim.linear.plant_tf`` at
#: ``PlantParams.nominal()``: G = 1723.1 / ((tau_v s + 1) s (s^2 + 36.65 s + 2055.8)) m/V,
#: an integrator with the lightly damped pneumatic mode at 45.3 rad/s, zeta 0.40, which bounds
#: the gain) with the loop of ``ca_tuner.scoring.margins.loop_tf`` (tau_d = 2 ms,
#: derivative on the measurement, half-period ZOH delay at 1 kHz) and
#: ``pneu_plant_sim.linear.margins``: a grid kp 5..60 V/m x kd 0..1 V s/m (ka = 1) kept the
#: points with GM >= 6 dB and PM >= 45 deg, then a 0.1 m step on the nonlinear nominal plant
#: (``ca_tuner.scoring.closed_loop``, 1 ms, 3 s) and on the 32 Table 1 corners ranked them
#: (settling, worst-corner GM). kp = 15, kd = 0.2 keeps
#: the worst corner's gain margin above 7 dB while settling about as fast as the IT2 default
#: (0.34 s against 0.31 s; kp = 17.5 settles in 0.23 s but leaves the worst corner 6.0 dB).
#: Measured (nominal):
#: GM 10.3 dB at 52 rad/s, PM 81.6 deg at 13.6 rad/s; 0.1 m step: rise (10-90 %) 0.17 s, 2 %
#: settling 0.34 s, overshoot < 0.001 %, no saturation, final error < 1e-14 m; a 40 N load
#: step: peak deviation 10.3 mm, no offset. Worst of the 32 corners: GM 7.4 dB, PM 83 deg,
#: settling 0.57 s, overshoot 0.15 %. (The former defaults, the fuzzy gains read as a PID,
#: 60 V/m and 1.2 V s/m, are linearly unstable: GM -1.3 dB, PM -5.7 deg.)
#: ``ki = 0``: the valve-cylinder integrates, so the PD already has no steady-state error
#: for a step or a constant load (integral action only slows the settling: ki = 5 1/(m s)
#: gave 2.9 % overshoot and 1.7 s settling).
_PID_GAINS = {'kp': 15.0, 'kd': 0.2, 'ka': 1.0}

#: Default ``kp, kd, ka`` per controller type, taken by a :class:`ControllerConfig` that does
#: not give them (or gives ``None``); given values always win. Every entry meets the margin
#: limits at the nominal plant and every Table 1 corner (tested in
#: ``ca_tuner/test/scoring/test_defaults.py``).
DEFAULT_GAINS: Mapping[str, Mapping[str, float]] = MappingProxyType({
    'it2': MappingProxyType(dict(_IT2_GAINS)),
    't1': MappingProxyType(dict(_T1_GAINS)),
    'pid': MappingProxyType(dict(_PID_GAINS)),
})
#: Field default meaning "the controller type's entry of DEFAULT_GAINS".
_TYPE_DEFAULT: Any = None
_TYPE_GAIN_FIELDS = ('kp', 'kd', 'ka')


class ParamRange(NamedTuple):
    """Inclusive range of a numeric config field, its unit and a description (for ROS)."""

    min: float
    max: float
    unit: str
    description: str


#: Ranges of every numeric field (tuple fields: per element), for ROS parameter descriptors.
PARAM_RANGES: dict[str, ParamRange] = {
    'kp': ParamRange(0.0, 1.0e4, '1/m', 'error scaling into the universe (x1 = kp e)'),
    'kd': ParamRange(0.0, 1.0e3, 's/m', 'error-rate scaling into the universe (x2 = kd de)'),
    'ka': ParamRange(0.0, 1.0e3, 'V', 'output gain (u = ka (z_l + z_r) / 2, eq 19)'),
    'ki': ParamRange(0.0, 1.0e5, '1/(m s)',
                     'integral gain of every type: w integrates ka ki e [V/(m s)], 0 = none'),
    'kt': ParamRange(0.0, 1.0e5, '1/s',
                     'anti-windup back-calculation gain of the integral (acts when ka ki > 0)'),
    'e_centers': ParamRange(-100.0, 100.0, '-', 'centres of Low, Medium, High of x1'),
    'e_sigma_lower': ParamRange(1.0e-3, 100.0, '-', 'lower-MF sigmas of x1 sets'),
    'e_sigma_upper': ParamRange(1.0e-3, 100.0, '-', 'upper-MF sigmas of x1 sets'),
    'de_centers': ParamRange(-100.0, 100.0, '-', 'centres of Low, Medium, High of x2'),
    'de_sigma_lower': ParamRange(1.0e-3, 100.0, '-', 'lower-MF sigmas of x2 sets'),
    'de_sigma_upper': ParamRange(1.0e-3, 100.0, '-', 'upper-MF sigmas of x2 sets'),
    'levels_lower': ParamRange(-100.0, 100.0, '-', 'lower ends of consequent levels L1..L5'),
    'levels_upper': ParamRange(-100.0, 100.0, '-', 'upper ends of consequent levels L1..L5'),
    'universe_min': ParamRange(-100.0, 0.0, '-', 'lower clip of the scaled inputs'),
    'universe_max': ParamRange(0.0, 100.0, '-', 'upper clip of the scaled inputs'),
    'tau_d': ParamRange(0.0, 1.0, 's', 'derivative filter time constant'),
    'u_min': ParamRange(-100.0, 0.0, 'V', 'lower valve command limit'),
    'u_max': ParamRange(0.0, 100.0, 'V', 'upper valve command limit'),
    'k_pf': ParamRange(0.0, 1.0, 'V/N', 'pressure (piston force) feedback gain, 0 = paper'),
    'tau_w': ParamRange(1.0e-4, 100.0, 's', 'washout time constant of the force feedback'),
    'piston_area_m2': ParamRange(1.0e-6, 1.0, 'm^2', 'piston area A for F = A (p1 - p2)'),
    # friction and overlap compensation (doc/controller.md, 'Friction and overlap
    # compensation'); every one 0 = off, the controller of the paper
    'u_overlap': ParamRange(0.0, 5.0, 'V',
                            'valve overlap inverse: added to |u| (the dead band x_overlap / kv), '
                            '0 = off'),
    'u_overlap_band': ParamRange(0.0, 5.0, 'V',
                                 'smoothing band of the overlap inverse (linear ramp for '
                                 '|u| < band), 0 = sign step'),
    'e_rest': ParamRange(0.0, 0.1, 'm',
                         'in-position band: the rest zone is entered at |e| < e_rest, 0 = off'),
    'e_rest_hyst': ParamRange(0.0, 0.1, 'm',
                              'rest zone hysteresis: left at |e| > e_rest + e_rest_hyst'),
    'k_rest': ParamRange(0.0, 1.0, 'V/N',
                         'rest zone hold law u = -k_rest (A (p1 - p2) - hold_share F_entry), '
                         'without the overlap inverse, 0 = closed valve'),
    'hold_share': ParamRange(0.0, 1.0, '-',
                             'share of the force F_entry = A (p1 - p2) at rest-zone entry that '
                             'the hold law keeps (1 = holds the load), 0 = vents to zero force'),
    'e_fine': ParamRange(0.0, 1.0, 'm',
                         'fine zone |e| < e_fine outside the rest zone, where kd_fine acts'),
    'kd_fine': ParamRange(0.0, 1.0e3, 'V s/m',
                          'extra damping kd_fine de in the fine zone (stops stick-slip hops)'),
    'u_breakaway': ParamRange(0.0, 5.0, 'V',
                              'breakaway feed-forward u_breakaway sign(e) outside the rest zone '
                              '(needs e_rest > 0)'),
    'v_stall': ParamRange(0.0, 1.0, 'm/s',
                          'stall speed: the stall ramp grows while |de| < v_stall outside the '
                          'fine and rest zones'),
    'stall_rate': ParamRange(0.0, 1.0e3, 'V/s',
                             'rate of the stall ramp towards the target (a stalled piston '
                             'breaks away), 0 = off'),
    'a_brake': ParamRange(0.0, 1.0e3, 'm/s^2',
                          'deceleration of the braking curve |v| <= sqrt(2 a_brake |e|)'),
    'k_brake': ParamRange(0.0, 1.0e3, 'V s/m',
                          'braking gain on the approach speed beyond the braking curve, '
                          '0 = off'),
    'u_fine_max': ParamRange(0.0, 10.0, 'V',
                             'bound of the fine-zone damping |kd_fine de| <= u_fine_max, '
                             '0 = unbounded'),
}

#: The compensation fields (all 0 by default: off); see :class:`ControllerConfig`.
COMPENSATION_FIELDS = ('u_overlap', 'u_overlap_band', 'e_rest', 'e_rest_hyst', 'k_rest',
                       'hold_share', 'e_fine', 'kd_fine', 'u_breakaway', 'v_stall',
                       'stall_rate', 'a_brake', 'k_brake', 'u_fine_max')

#: Allowed values of the string fields.
CHOICES: dict[str, tuple[str, ...]] = {
    'controller_type': CONTROLLER_TYPES,
    'derivative_on': DERIVATIVE_SOURCES,
    'antiwindup_strategy': ANTIWINDUP_STRATEGIES,
}
_TUPLE_LENGTHS = {'e_centers': N_SETS, 'e_sigma_lower': N_SETS, 'e_sigma_upper': N_SETS,
                  'de_centers': N_SETS, 'de_sigma_lower': N_SETS, 'de_sigma_upper': N_SETS,
                  'levels_lower': N_LEVELS, 'levels_upper': N_LEVELS}


@dataclass(frozen=True)
class ControllerConfig:
    """Configuration of one controller; validated on construction (:meth:`validate`).

    Attributes
    ----------
    controller_type : str
        ``'it2'`` (IT2-FLC, the paper's), ``'t1'`` (type-1 FLC, same structure, zero
        footprint) or ``'pid'``; each a PD (PD-like FLC) for ``ki = 0``, with an integral
        path and its anti-windup for ``Ka Ki > 0``.
    kp : float
        Error scaling [1/m]. Default per type (:data:`DEFAULT_GAINS`, used when not given or
        ``None``): 5.5 for 'it2' and 4.5 for 't1' (the universe edge at e = 0.18 m and 0.22 m,
        so a 0.1 m step starts inside the surface); 15 for 'pid' (15 V/m with ka = 1).
    kd : float
        Error-rate scaling [s/m]. Default 0.04 for the fuzzy types (the edge at 25 m/s, far
        above the axis' top speed: a mild derivative); 0.2 for 'pid' (0.2 V s/m).
    ka : float
        Output gain [V]. Default 8 for the fuzzy types (the corner z(1, 1) = 0.88 maps to 7 V);
        small-signal proportional gain Ka Kp dz/dx1(0): 15.3 V/m for both defaults. 1 for
        'pid' (``kp``, ``kd`` are then the PD gains themselves).
    ki : float
        Integral gain [1/(m s)] of every type: the integral term ``w`` [V] integrates
        ``Ka Ki e`` (``Ka Ki`` in V/(m s)) and is added to the PD part, ``Ka (Kp e + Kd de)``
        for ``'pid'``, ``Ka z(Kp e, Kd de)`` for the fuzzy types (a PID-like fuzzy
        controller: the PD-like FLC plus an integral path that bypasses the fuzzy system). 0
        (the default) is the PD (PD-like FLC): no integral state at all, whatever
        ``antiwindup_strategy``. Its scale differs by type: the fuzzy defaults' ``Ka`` is 8 V
        and their small-signal proportional gain ``Ka Kp dz/dx1(0)`` 15.3 V/m, so the same
        integral time ``T_i = (small-signal gain) / (Ka Ki)`` takes a fuzzy ``Ki`` about 8
        times smaller than the PID's (``Ka = 1``).
    kt : float
        Back-calculation gain [1/s] of the integral (inverse tracking time constant), every
        type; acts only when ``Ka Ki > 0``.
    antiwindup_strategy : str
        ``'back_calculation'`` or ``'none'`` (the integral's anti-windup, every type).
    e_centers, de_centers : tuple of 3 float
        Centres of Low, Medium, High of ``x1 = Kp e`` and ``x2 = Kd de`` [-], increasing.
    e_sigma_lower, e_sigma_upper, de_sigma_lower, de_sigma_upper : tuple of 3 float
        Standard deviations of the lower and upper MFs [-], ``lower <= upper``.
    levels_lower, levels_upper : tuple of 5 float
        Consequent intervals of L1..L5 [-], ``lower <= upper``.
    universe_min, universe_max : float
        Clip of the scaled inputs [-].
    tau_d : float
        Derivative filter time constant [s]; 0 is a plain backward difference.
    derivative_on : str
        ``'measurement'`` (``de = -dy/dt``: no derivative kick on setpoint steps) or
        ``'error'``.
    u_min, u_max : float
        Valve command limits [V].
    k_pf : float
        Pressure (piston force) feedback gain [V/N]; 0 = the paper's controller.
    tau_w : float
        Washout time constant of the force feedback [s].
    piston_area_m2 : float
        Piston area A [m^2] (Table 1: 10.6 cm^2).
    u_overlap : float
        Valve overlap inverse [V]: ``u + u_overlap s(u)`` with ``s(u) = clip(u /
        u_overlap_band, -1, 1)`` (``sign(u)`` for a zero band) is sent instead of ``u``, so
        that a valve whose spool overlap is ``u_overlap`` (``x_overlap / kv``) passes flow for
        every ``|u| >= u_overlap_band``; not applied to the hold law of the rest zone. 0 (the
        default) is off.
    u_overlap_band : float
        Smoothing band of the overlap inverse [V]: the inverse is exact for ``|u| >=
        u_overlap_band`` and a linear ramp inside, so noise around 0 V does not switch the
        spool from one control edge to the other.
    e_rest : float
        In-position band [m]: ``|e| < e_rest`` enters the rest zone, where the command is the
        hold law (``k_rest``) and the integral ``w`` is frozen. 0 (the default) is off.
    e_rest_hyst : float
        Hysteresis of the rest zone [m]: it is left when ``|e| > e_rest + e_rest_hyst``, so a
        piston held anywhere in the band by stiction stays held.
    k_rest : float
        Hold law of the rest zone [V/N]: ``u = -k_rest (F - hold_share F_entry)`` with the
        piston force ``F = A (p1 - p2)`` and ``F_entry`` its value at the step that entered
        the zone, sent without the overlap inverse: it drives the force towards its reference
        until ``|u|`` is inside the valve's overlap, and then leaves the valve closed whatever
        the pressure noise; 0 is the closed valve (0 V). With ``hold_share = 0`` (the
        default) the reference is 0 N: the law vents the chambers (a piston that enters the
        band moving loses its driving force; so does a piston that carries a load).
    hold_share : float
        Share [-] of the rest-zone entry force that the hold law keeps, in [0, 1]: 1 holds
        the force the piston had when it came to the target (the load it carries, plus the
        friction and braking force of the approach, which the seals take at rest) against the
        valve's null leakage and the noise; 0 vents it (the law above). Acts only with
        ``k_rest > 0``.
    e_fine : float
        Fine zone [m]: ``|e| < e_fine`` outside the rest zone, where ``kd_fine`` acts.
    kd_fine : float
        Extra damping in the fine zone [V s/m]: ``kd_fine de`` is added to the command, so a
        piston that breaks away from stiction near the target is caught before the Stribeck
        drop of the friction accelerates it into a slip of millimetres.
    u_breakaway : float
        Breakaway feed-forward [V]: ``u_breakaway sign(e)`` is added outside the rest zone, so
        that the valve passes enough flow (against the null leakage) to reach the breakaway
        force for every error outside the band. Needs ``e_rest > 0`` (else a relay at
        ``e = 0``).
    u_fine_max : float
        Bound of the fine-zone damping [V]: ``kd_fine de`` clipped to ``+-u_fine_max``, so a
        piston that enters the fine zone fast gets a bounded kick, a creeping one the full
        damping. 0 (the default) is unbounded.
    v_stall : float
        Stall speed [m/s] of the stall ramp: outside the fine and rest zones the ramp grows
        while ``|de| < v_stall``. 0 (the default): the ramp never acts.
    stall_rate : float
        Rate of the stall ramp [V/s]: ``stall_rate dt`` per step is added to the ramp towards
        the target (``sign(e)``) while the piston is stalled outside the fine and rest zones
        (``|e| >= e_fine``); the ramp is 0 again once ``|de| >= v_stall``, inside those zones
        and when ``e`` changes sign. 0 (the default) is off.
    a_brake : float
        Deceleration of the braking curve [m/s^2]: the approach speed ``-sign(e) de`` is
        capped at ``sqrt(2 a_brake |e|)``.
    k_brake : float
        Braking gain [V s/m]: outside the rest zone, an approach speed ``v_a`` above the
        braking curve subtracts ``k_brake (v_a - sqrt(2 a_brake |e|)) sign(e)`` from the
        command; below the curve, or moving away, nothing. 0 (the default) is off.

    The compensation (:data:`COMPENSATION_FIELDS`, all 0 by default) acts after the normal law
    (equations in :mod:`.controller` and doc/controller.md, 'Friction and overlap
    compensation'); with every field 0 the controller is exactly the one without it.
    """

    controller_type: str = 'it2'
    kp: float = _TYPE_DEFAULT
    kd: float = _TYPE_DEFAULT
    ka: float = _TYPE_DEFAULT
    ki: float = 0.0
    kt: float = 100.0
    antiwindup_strategy: str = 'back_calculation'
    e_centers: tuple[float, ...] = DEFAULT_CENTERS
    e_sigma_lower: tuple[float, ...] = DEFAULT_SIGMA_LOWER
    e_sigma_upper: tuple[float, ...] = DEFAULT_SIGMA_UPPER
    de_centers: tuple[float, ...] = DEFAULT_CENTERS
    de_sigma_lower: tuple[float, ...] = DEFAULT_SIGMA_LOWER
    de_sigma_upper: tuple[float, ...] = DEFAULT_SIGMA_UPPER
    levels_lower: tuple[float, ...] = DEFAULT_LEVELS_LOWER
    levels_upper: tuple[float, ...] = DEFAULT_LEVELS_UPPER
    universe_min: float = DEFAULT_UNIVERSE[0]
    universe_max: float = DEFAULT_UNIVERSE[1]
    tau_d: float = 0.002
    derivative_on: str = 'measurement'
    u_min: float = -10.0
    u_max: float = 10.0
    k_pf: float = 0.0
    tau_w: float = 0.05
    piston_area_m2: float = 10.6e-4
    u_overlap: float = 0.0
    u_overlap_band: float = 0.0
    e_rest: float = 0.0
    e_rest_hyst: float = 0.0
    k_rest: float = 0.0
    hold_share: float = 0.0
    e_fine: float = 0.0
    kd_fine: float = 0.0
    u_breakaway: float = 0.0
    v_stall: float = 0.0
    stall_rate: float = 0.0
    a_brake: float = 0.0
    k_brake: float = 0.0
    u_fine_max: float = 0.0

    def __post_init__(self) -> None:
        # Fill the per-type gain defaults, normalize (ROS hands over lists and ints), then
        # validate.
        if any(getattr(self, k) is None for k in _TYPE_GAIN_FIELDS):
            ctype = self.controller_type
            if not isinstance(ctype, str) or ctype not in DEFAULT_GAINS:
                msg = f'controller_type={ctype!r} is not one of {CONTROLLER_TYPES!r}'
                raise FuzzyError(msg)
            for k, gain in DEFAULT_GAINS[ctype].items():
                if getattr(self, k) is None:
                    object.__setattr__(self, k, gain)
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in CHOICES:
                continue
            if f.name in _TUPLE_LENGTHS:
                try:
                    v = tuple(float(x) for x in v)
                except (TypeError, ValueError) as err:
                    msg = f'{f.name}={v!r} is not a sequence of numbers'
                    raise FuzzyError(msg) from err
            else:
                if isinstance(v, bool) or not isinstance(v, (int, float, np.floating,
                                                             np.integer)):
                    msg = f'{f.name}={v!r} is not a number'
                    raise FuzzyError(msg)
                v = float(v)
            object.__setattr__(self, f.name, v)
        self.validate()

    def validate(self) -> None:
        """Raise :class:`FuzzyError` naming the first offending field; return None if valid."""
        for name, choices in CHOICES.items():
            v = getattr(self, name)
            if v not in choices:
                msg = f'{name}={v!r} is not one of {choices!r}'
                raise FuzzyError(msg)
        for name, rng in PARAM_RANGES.items():
            v = getattr(self, name)
            if name in _TUPLE_LENGTHS:
                if len(v) != _TUPLE_LENGTHS[name]:
                    msg = f'{name}={v!r} must have {_TUPLE_LENGTHS[name]} entries'
                    raise FuzzyError(msg)
                values = v
            else:
                values = (v,)
            for x in values:
                if not math.isfinite(x):
                    msg = f'{name}={v!r} is not finite'
                    raise FuzzyError(msg)
                if not rng.min <= x <= rng.max:
                    msg = f'{name}={v!r} is outside [{rng.min!r}, {rng.max!r}] {rng.unit}'
                    raise FuzzyError(msg)
        if not self.u_min < self.u_max:
            msg = f'u_min={self.u_min!r} must be below u_max={self.u_max!r}'
            raise FuzzyError(msg)
        if not self.universe_min < self.universe_max:
            msg = (f'universe_min={self.universe_min!r} must be below '
                   f'universe_max={self.universe_max!r}')
            raise FuzzyError(msg)
        for inp in ('e', 'de'):
            c = getattr(self, f'{inp}_centers')
            if not all(a < b for a, b in zip(c, c[1:])):
                msg = f'{inp}_centers={c!r} must be strictly increasing (Low < Medium < High)'
                raise FuzzyError(msg)
            lo = getattr(self, f'{inp}_sigma_lower')
            up = getattr(self, f'{inp}_sigma_upper')
            for k, (a, b) in enumerate(zip(lo, up)):
                if a > b:
                    msg = (f'{inp}_sigma_lower[{k}]={a!r} above {inp}_sigma_upper[{k}]={b!r}: '
                           'footprint lower MF above upper MF')
                    raise FuzzyError(msg)
        if self.u_breakaway > 0.0 and self.e_rest == 0.0:
            msg = (f'u_breakaway={self.u_breakaway!r} needs an in-position band e_rest > 0 '
                   f'(got e_rest={self.e_rest!r}): without one the feed-forward is a relay '
                   'at e = 0')
            raise FuzzyError(msg)
        for k, (a, b) in enumerate(zip(self.levels_lower, self.levels_upper)):
            if a > b:
                msg = (f'levels_lower[{k}]={a!r} above levels_upper[{k}]={b!r} '
                       f'(consequent L{k + 1})')
                raise FuzzyError(msg)

    def replace(self, **changes: Any) -> ControllerConfig:
        """A validated copy with ``changes`` applied (:class:`FuzzyError` if invalid).

        The other fields are kept as they are, gains included: ``replace(controller_type=
        'pid')`` keeps the fuzzy gains; add ``kp=None, kd=None, ka=None`` for the new type's
        :data:`DEFAULT_GAINS`.
        """
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            msg = f'unknown config field(s) {sorted(unknown)!r}'
            raise FuzzyError(msg)
        return replace(self, **changes)

    def to_params(self) -> dict[str, Any]:
        """Flat ``name -> value`` (tuples as lists), e.g. for ROS parameters or YAML."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> ControllerConfig:
        """Build from a mapping of field values; missing fields take the defaults, the gains
        ``kp, kd, ka`` those of the given ``controller_type`` (:data:`DEFAULT_GAINS`)."""
        changes = dict(params)
        unknown = set(changes) - {f.name for f in fields(cls)}
        if unknown:
            msg = f'unknown config field(s) {sorted(unknown)!r}'
            raise FuzzyError(msg)
        return cls(**changes)


def fls_from_config(config: ControllerConfig, reducer: str = 'switch') -> IT2FLS:
    """The fuzzy system of a config (for ``'t1'`` the zero-footprint one).

    ``'t1'`` (and ``'pid'``, where the system is unused) replaces each sigma interval by its
    midpoint and each consequent interval by its midpoint.
    """
    t1 = config.controller_type != 'it2'

    def sets(c: Sequence[float], lo: Sequence[float], up: Sequence[float]
             ) -> tuple[GaussianUncertainStd, ...]:
        if t1:
            return tuple(GaussianUncertainStd(m, 0.5 * (a + b), 0.5 * (a + b))
                         for m, a, b in zip(c, lo, up))
        return tuple(GaussianUncertainStd(m, a, b) for m, a, b in zip(c, lo, up))

    lv_lo, lv_up = config.levels_lower, config.levels_upper
    if t1:
        mid = tuple(0.5 * (a + b) for a, b in zip(lv_lo, lv_up))
        lv_lo = lv_up = mid
    return IT2FLS(sets(config.e_centers, config.e_sigma_lower, config.e_sigma_upper),
                  sets(config.de_centers, config.de_sigma_lower, config.de_sigma_upper),
                  lv_lo, lv_up, reducer=reducer)

