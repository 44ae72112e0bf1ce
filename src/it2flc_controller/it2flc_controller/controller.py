"""PD-like IT2 fuzzy controller (paper 2.2, Fig. 4) and its baselines behind one interface.

Signal flow of one step (all three ``controller_type`` values share it)::

    e  = r - y                                      error [m]
    de = D(s) e  or  -D(s) y                        filtered error rate [m/s],
         D(s) = s / (tau_d s + 1)                   (derivative_on = 'error' | 'measurement')
    x1 = sat(Kp e),  x2 = sat(Kd de)                scaled inputs, clipped to the universe [-]
    'it2': [z_l, z_r] = FLS(x1, x2)                 Table 2 rule base, KM (eqs 14-18)
           core = Ka (z_l + z_r) / 2                eq 19 [V]
    't1' : same with zero footprint (sigma = (sigma_lower + sigma_upper)/2, level midpoints)
    'pid': core = Ka (Kp e + Kd de) + w             w: integral term [V], back-calculation
                                                    (none when Ka Ki = 0)
    F  = A (p1 - p2),  F_hp = W(s) F,  W(s) = tau_w s / (tau_w s + 1)   piston force [N]
    cmd_unsat = core - k_pf F_hp                    [V]
    command   = clip(cmd_unsat, u_min, u_max)       [V]

Input scaling: ``Kp`` is in 1/m (``Kp e`` is in universe units), ``Kd`` in s/m, ``Ka`` in V per
output unit. The PID baseline uses the same scaling with the linear surface ``z = x1 + x2``
and no universe clipping, so ``Ka Kp`` is its proportional gain [V/m], ``Ka Kd`` its derivative
gain [V s/m] and ``Ka Ki`` its integral gain [V/(m s)].

Pressure feedback (beyond the paper, off by default, ``k_pf = 0`` is exactly the paper's
controller): the piston force ``A (p1 - p2)`` through a washout filter acts like acceleration
feedback (damps the pneumatic spring-mass resonance) and, because the washout blocks DC, adds
nothing in steady state under a constant load force.

Discretization (backward Euler at the measured ``dt``)::

    de_k   = (tau_d de_{k-1} + s_k - s_{k-1}) / (tau_d + dt)      s = e or -y
    F_hp,k = tau_w / (tau_w + dt) (F_hp,{k-1} + F_k - F_{k-1})
    w_k    = w_{k-1} + dt Ka Ki e_k + min(kt dt, 1) (command_{k-1} - cmd_unsat_{k-1})
                                                              if Ka Ki > 0, else w_k = 0

The integral state ``w`` is the integral term itself [V]: the integral of
``Ka Ki e + kt (command - cmd_unsat)`` (back-calculation, ``kt = 1/T_t``; the term ``kt dt`` is
capped at 1 so that a large ``kt dt`` cannot overshoot). As in textbook back-calculation
(Astrom & Hagglund; control_toolbox ``Pid`` updates ``i_term`` only for a nonzero ``i_gain``),
the tracking term only corrects an integrator that exists: with ``Ka Ki = 0`` (a PD) there is
no integral state, ``w`` is exactly 0 whatever the saturation (otherwise the tracking term
alone would integrate the saturation excess into a permanent offset), and a ``w`` left by an
earlier config with ``Ki > 0`` is dropped at the next step.

The first step after construction or :meth:`Controller.reset` has no ``dt``: the rate and the
washout output are 0 and the integrator does not move (no kick at start-up).

Time: ``dt = t_s - t_prev``. ``dt == 0`` returns the previous output unchanged (no state
change). ``dt < 0`` raises :class:`FuzzyError` and changes nothing; the caller decides (the
node resets on clock jumps).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from types import MappingProxyType
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np
import numpy.typing as npt

from .errors import FuzzyError
from .rules import (N_LEVELS, N_SETS, IT2FLS, CompiledFLS, StackedFLS, compiled_eval,
                    compiled_eval_batch, stack_compiled)
from .sets import GaussianUncertainStd

__all__ = ['ANTIWINDUP_STRATEGIES', 'CONTROLLER_TYPES', 'DEFAULT_GAINS', 'DERIVATIVE_SOURCES',
           'ENGINES', 'PARAM_RANGES', 'BatchController', 'BatchOutput', 'Controller',
           'ControllerConfig', 'ParamRange', 'StepOutput', 'fls_from_config']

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
#: (z_l + z_r)/2 unchanged (DESIGN §3); it records the consequent uncertainty and gives the
#: tuner uneven widths to work from.
DEFAULT_LEVELS_LOWER = (-1.05, -0.55, -0.05, 0.45, 0.95)
#: Consequent levels L1..L5, upper ends.
DEFAULT_LEVELS_UPPER = (-0.95, -0.45, 0.05, 0.55, 1.05)

#: Gains of the fuzzy types (it2 and t1): ``kp`` 1/m, ``kd`` s/m, ``ka`` V (see
#: :class:`ControllerConfig` and the README: universe edge at e = 0.2 m and de = 10 m/s,
#: 12 V at the corner output; small-signal 21 V/m and 0.42 V s/m for 'it2').
_FUZZY_GAINS = {'kp': 5.0, 'kd': 0.1, 'ka': 12.0}

#: PD baseline gains: ``ka = 1`` so ``kp`` = 15 V/m and ``kd`` = 0.2 V s/m are the proportional
#: and derivative gains themselves, ``ki = 0`` (the shared default).
#:
#: Designed on the nominal linearization (``pneu_plant_sim.linear.plant_tf`` at
#: ``PlantParams.nominal()``: G = 1723.1 / ((tau_v s + 1) s (s^2 + 36.65 s + 2055.8)) m/V,
#: an integrator with the lightly damped pneumatic mode at 45.3 rad/s, zeta 0.40, which bounds
#: the gain) with the loop of ``ca_tuner.evaluate.loop_tf`` (tau_d = 2 ms, derivative on the
#: measurement, half-period ZOH delay at 1 kHz) and ``pneu_plant_sim.linear.margins``: a grid
#: kp 5..60 V/m x kd 0..1 V s/m (ka = 1) kept the points with GM >= 6 dB and PM >= 45 deg,
#: then a 0.1 m step on the nonlinear nominal plant (``ca_tuner.closed_loop``, 1 ms, 3 s) and
#: on the 32 Table 1 corners ranked them (settling, worst-corner GM). kp = 15, kd = 0.2 keeps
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
#: not give them (or gives ``None``); given values always win. Every entry is stable with
#: margin on the nominal plant (tested in ``ca_tuner/test/test_defaults.py``).
DEFAULT_GAINS: Mapping[str, Mapping[str, float]] = MappingProxyType({
    'it2': MappingProxyType(dict(_FUZZY_GAINS)),
    't1': MappingProxyType(dict(_FUZZY_GAINS)),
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
    'ki': ParamRange(0.0, 1.0e5, '1/(m s)', 'pid only: integral gain (ka ki is in V/(m s))'),
    'kt': ParamRange(0.0, 1.0e5, '1/s', 'pid only: anti-windup back-calculation gain'),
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
}

_CHOICES: dict[str, tuple[str, ...]] = {
    'controller_type': CONTROLLER_TYPES,
    'derivative_on': DERIVATIVE_SOURCES,
    'antiwindup_strategy': ANTIWINDUP_STRATEGIES,
}
_TUPLE_LEN = {'e_centers': N_SETS, 'e_sigma_lower': N_SETS, 'e_sigma_upper': N_SETS,
              'de_centers': N_SETS, 'de_sigma_lower': N_SETS, 'de_sigma_upper': N_SETS,
              'levels_lower': N_LEVELS, 'levels_upper': N_LEVELS}


@dataclass(frozen=True)
class ControllerConfig:
    """Configuration of one controller; validated on construction (:meth:`validate`).

    Attributes
    ----------
    controller_type : str
        ``'it2'`` (IT2-FLC, the paper's), ``'t1'`` (type-1 FLC, same structure, zero
        footprint) or ``'pid'`` (PID with anti-windup).
    kp : float
        Error scaling [1/m]. Default per type (:data:`DEFAULT_GAINS`, used when not given or
        ``None``): 5 for 'it2' and 't1', the universe edge at e = 0.2 m, so a 0.1 m step starts
        on the linear-ish part of the surface (x1 = 0.5); 15 for 'pid' (15 V/m with ka = 1).
    kd : float
        Error-rate scaling [s/m]. Default 0.1 for the fuzzy types: the edge at 10 m/s (above
        the axis' top speed); 0.2 for 'pid' (0.2 V s/m).
    ka : float
        Output gain [V]. Default 12 for the fuzzy types: the corner z(1, 1) = 0.88 maps to
        about the 10 V limit; small-signal proportional gain Ka Kp dz/dx1(0) = 12 * 5 * 0.35 =
        21 V/m. 1 for 'pid' (``kp``, ``kd`` are then the PD gains themselves).
    ki : float
        PID integral gain [1/(m s)] (``Ka Ki`` in V/(m s)); ignored by the fuzzy types. 0 (the
        default) is a PD: no integral state at all, whatever ``antiwindup_strategy``.
    kt : float
        PID back-calculation gain [1/s] (inverse tracking time constant); acts only when
        ``Ka Ki > 0``.
    antiwindup_strategy : str
        ``'back_calculation'`` or ``'none'`` (PID only).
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

    def __post_init__(self) -> None:
        # Fill the per-type gain defaults, normalize (ROS hands over lists and ints), then
        # validate.
        if any(getattr(self, k) is None for k in _TYPE_GAIN_FIELDS):
            ctype = self.controller_type
            if not isinstance(ctype, str) or ctype not in DEFAULT_GAINS:
                msg = f'controller_type={ctype!r} is not one of {CONTROLLER_TYPES!r}'
                raise FuzzyError(msg)
            for k, v in DEFAULT_GAINS[ctype].items():
                if getattr(self, k) is None:
                    object.__setattr__(self, k, v)
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in _CHOICES:
                continue
            if f.name in _TUPLE_LEN:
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
        for name, choices in _CHOICES.items():
            v = getattr(self, name)
            if v not in choices:
                msg = f'{name}={v!r} is not one of {choices!r}'
                raise FuzzyError(msg)
        for name, rng in PARAM_RANGES.items():
            v = getattr(self, name)
            if name in _TUPLE_LEN:
                if len(v) != _TUPLE_LEN[name]:
                    msg = f'{name}={v!r} must have {_TUPLE_LEN[name]} entries'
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


class _Consts(NamedTuple):
    kind: int  # 0 fuzzy, 1 pid
    fls: CompiledFLS
    kp: float
    kd: float
    ka: float
    ki: float
    kt: float
    integral: bool  # pid with Ka Ki > 0: has an integral state
    antiwindup: bool
    meas: bool
    tau_d: float
    umin: float
    umax: float
    u_min: float
    u_max: float
    k_pf: float
    tau_w: float
    area: float


def _consts(config: ControllerConfig) -> _Consts:
    if not isinstance(config, ControllerConfig):
        msg = f'config={config!r} is not a ControllerConfig'
        raise FuzzyError(msg)
    return _Consts(
        kind=1 if config.controller_type == 'pid' else 0,
        fls=fls_from_config(config).compile(),
        kp=config.kp, kd=config.kd, ka=config.ka, ki=config.ki, kt=config.kt,
        integral=config.controller_type == 'pid' and config.ka * config.ki != 0.0,
        antiwindup=config.antiwindup_strategy == 'back_calculation',
        meas=config.derivative_on == 'measurement', tau_d=config.tau_d,
        umin=config.universe_min, umax=config.universe_max,
        u_min=config.u_min, u_max=config.u_max,
        k_pf=config.k_pf, tau_w=config.tau_w, area=config.piston_area_m2)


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
        self._c = _consts(self._config)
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
        """PID integral state ``w`` [V] (the integral term; 0 without one, ``Ka Ki = 0``)."""
        return self._w

    def reset(self) -> None:
        """Forget all filter and integrator states and the previous time."""
        self._t: float | None = None
        self._y = 0.0
        self._r = 0.0
        self._d = 0.0
        self._f = 0.0
        self._fhp = 0.0
        self._w = 0.0
        self._last: StepOutput | None = None

    def set_config(self, config: ControllerConfig) -> None:
        """Apply a new (validated) config atomically; filter and integrator states are kept."""
        c = _consts(config)
        self._config, self._c = config, c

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
        c = self._c
        t_prev = self._t
        e = r - y
        force = c.area * (p1 - p2)
        w = self._w
        if t_prev is None:
            d = 0.0
            fhp = 0.0
        else:
            dt = t_s - t_prev
            if dt <= 0.0:
                if dt == 0.0:
                    return self._last  # type: ignore[return-value]
                msg = f'time went backwards: t_s={t_s!r} < previous t_s={t_prev!r}'
                raise FuzzyError(msg)
            ds = (self._y - y) if c.meas else (e - (self._r - self._y))
            d = (c.tau_d * self._d + ds) / (c.tau_d + dt)
            fhp = c.tau_w / (c.tau_w + dt) * (self._fhp + force - self._f)
            if c.integral:
                w = w + dt * c.ka * c.ki * e
                if c.antiwindup:
                    last: StepOutput = self._last  # type: ignore[assignment]
                    g = c.kt * dt
                    w = w + (g if g < 1.0 else 1.0) * (last.command - last.cmd_unsat)
        if not c.integral:
            w = 0.0  # no integral term: a PD (Ka Ki = 0) or a fuzzy type
        if c.kind == 0:
            x1 = c.kp * e
            x1 = c.umin if x1 < c.umin else (c.umax if x1 > c.umax else x1)
            x2 = c.kd * d
            x2 = c.umin if x2 < c.umin else (c.umax if x2 > c.umax else x2)
            zl, zr = compiled_eval(c.fls, x1, x2)
            core = c.ka * (0.5 * (zl + zr))
        else:
            zl = zr = _NAN
            core = c.ka * (c.kp * e + c.kd * d) + w
        pt = c.k_pf * fhp
        u = core - pt
        cmd = c.u_min if u < c.u_min else (c.u_max if u > c.u_max else u)
        out = StepOutput(cmd, u, cmd != u, e, d, zl, zr, pt)
        self._t = t_s
        self._y = y
        self._r = r
        self._d = d
        self._f = force
        self._fhp = fhp
        self._w = w
        self._last = out
        return out


ENGINES = ('auto', 'fast', 'reference')


def _load_fast(engine: str) -> Any:
    """The :mod:`.fast` module for ``engine`` ('fast', or 'auto' with numba), else None."""
    if engine not in ENGINES:
        msg = f'engine={engine!r} is not one of {ENGINES!r}'
        raise FuzzyError(msg)
    if engine == 'reference':
        return None
    try:
        from . import fast
    except ImportError as err:
        if engine == 'auto':
            return None
        msg = f"engine='fast' needs numba, which does not import: {err}"
        raise FuzzyError(msg) from err
    return fast


class BatchOutput(NamedTuple):
    """Result of one :meth:`BatchController.step`: the fields of :class:`StepOutput` as (B,)
    arrays."""

    command: np.ndarray
    cmd_unsat: np.ndarray
    saturated: np.ndarray
    error: np.ndarray
    error_rate: np.ndarray
    z_lower: np.ndarray
    z_upper: np.ndarray
    pressure_term: np.ndarray


class BatchController:
    """``B`` independent controllers stepped together on arrays of shape (B,).

    Each member has its own config (gains, sets, levels, type may differ). Results equal
    :class:`Controller` member by member (up to ``numpy.exp`` vs ``math.exp`` rounding,
    < 1e-12 in the tests).

    Two engines compute the same equations:

    * ``'reference'``: numpy operations on (B,) arrays (about 160 us per step for 20 members,
      numpy call overhead);
    * ``'fast'``: the compiled kernel :func:`it2flc_controller.fast.batch_step` (numba) on
      preallocated arrays, a few us per step; equal to the reference to rounding (tests).

    Parameters
    ----------
    configs : ControllerConfig or sequence of ControllerConfig
        One config per member, or one config shared by ``n`` members.
    n : int, optional
        Number of members when ``configs`` is a single config.
    engine : {'auto', 'fast', 'reference'}
        ``'auto'`` is ``'fast'`` when numba imports, else ``'reference'``.

    Raises
    ------
    FuzzyError
        Bad member counts or configs, an unknown engine, or ``engine='fast'`` without numba.

    Examples
    --------
    >>> import numpy as np
    >>> cfgs = [ControllerConfig(kp=k) for k in (10.0, 20.0)]
    >>> b = BatchController(cfgs)
    >>> out = b.step(0.0, np.full(2, 0.1), np.zeros(2), np.zeros(2), np.zeros(2))
    >>> out.command.shape
    (2,)
    """

    def __init__(self, configs: ControllerConfig | Sequence[ControllerConfig],
                 n: int | None = None, engine: str = 'auto') -> None:
        if isinstance(configs, ControllerConfig):
            if n is None or n < 1:
                msg = f'n={n!r} must be a positive member count for a single config'
                raise FuzzyError(msg)
            configs = [configs] * int(n)
        else:
            configs = list(configs)
            if len(configs) == 0 or (n is not None and n != len(configs)):
                msg = f'got {len(configs)!r} configs for n={n!r} members'
                raise FuzzyError(msg)
        self._fast: Any = _load_fast(engine)
        self.set_configs(configs)
        self.reset()

    @classmethod
    def from_arrays(cls, base: ControllerConfig, n: int, *, engine: str = 'auto',
                    **arrays: npt.ArrayLike) -> BatchController:
        """Members that differ from ``base`` in the given fields.

        ``arrays[name]`` has shape (n,) for a scalar field or (n, k) for a tuple field, e.g.
        ``from_arrays(base, 20, kp=kp, kd=kd, ka=ka)`` for a population of the tuner;
        ``engine`` as for the constructor.
        """
        cols = {k: np.asarray(v) for k, v in arrays.items()}
        for k, v in cols.items():
            if v.shape[:1] != (n,):
                msg = f'{k} has shape {v.shape!r}, expected ({n!r}, ...)'
                raise FuzzyError(msg)
        configs = [base.replace(**{k: (tuple(v[i]) if v.ndim > 1 else v[i].item())
                                   for k, v in cols.items()}) for i in range(n)]
        return cls(configs, engine=engine)

    @property
    def n(self) -> int:
        """Number of members B."""
        return len(self._configs)

    @property
    def engine(self) -> str:
        """The engine in use, ``'fast'`` or ``'reference'``."""
        return 'reference' if self._fast is None else 'fast'

    @property
    def configs(self) -> tuple[ControllerConfig, ...]:
        """The members' configs."""
        return self._configs

    def set_configs(self, configs: Sequence[ControllerConfig]) -> None:
        """Apply new configs (same count) atomically; states are kept."""
        configs = tuple(configs)
        if hasattr(self, '_configs') and len(configs) != len(self._configs):
            msg = f'got {len(configs)!r} configs for {len(self._configs)!r} members'
            raise FuzzyError(msg)
        for c in configs:
            if not isinstance(c, ControllerConfig):
                msg = f'config={c!r} is not a ControllerConfig'
                raise FuzzyError(msg)
        if self._fast is not None:
            packed = self._fast.pack_constants(configs)
            self._configs, self._k = configs, packed
            return
        cache: dict[int, _Consts] = {}
        consts = [cache[id(c)] if id(c) in cache else cache.setdefault(id(c), _consts(c))
                  for c in configs]

        def col(name: str) -> np.ndarray:
            return np.array([getattr(k, name) for k in consts], dtype=float)

        arr = {name: col(name) for name in ('kp', 'kd', 'ka', 'ki', 'kt', 'tau_d', 'umin',
                                            'umax', 'u_min', 'u_max', 'k_pf', 'tau_w', 'area')}
        arr['pid'] = np.array([k.kind == 1 for k in consts])
        arr['aw'] = np.array([k.antiwindup for k in consts])
        arr['integral'] = np.array([k.integral for k in consts])
        arr['meas'] = np.array([k.meas for k in consts])
        fls: StackedFLS = stack_compiled([k.fls for k in consts])
        self._configs, self._a, self._fls = configs, arr, fls
        self._any_fuzzy = not bool(arr['pid'].all())
        self._any_pid = bool(arr['pid'].any())
        self._any_integral = bool(arr['integral'].any())

    def reset(self, mask: npt.ArrayLike | None = None) -> None:
        """Reset all members, or those where the boolean ``mask`` (B,) is true."""
        b = self.n
        if self._fast is not None:
            if mask is None or not hasattr(self, '_state'):
                f = self._fast
                self._state = np.zeros((f.N_STATE, b))
                self._in = np.zeros((f.N_IN, b))
            if mask is not None:
                self._fast.reset_state(self._state, np.asarray(mask, dtype=bool))
            return
        if mask is None or not hasattr(self, '_t'):
            self._t = np.full(b, np.nan)
            self._y = np.zeros(b)
            self._r = np.zeros(b)
            self._d = np.zeros(b)
            self._f = np.zeros(b)
            self._fhp = np.zeros(b)
            self._w = np.zeros(b)
            self._last = BatchOutput(*(np.zeros(b) if i != 2 else np.zeros(b, bool)
                                       for i in range(8)))
            if mask is None:
                return
        m = np.asarray(mask, dtype=bool)
        for name in ('_y', '_r', '_d', '_f', '_fhp', '_w'):
            getattr(self, name)[m] = 0.0
        self._t[m] = np.nan

    @property
    def integral(self) -> np.ndarray:
        """PID integral states ``w`` [V], shape (B,) (0 where ``Ka Ki = 0``)."""
        if self._fast is not None:
            return self._state[6].copy()
        return self._w.copy()

    def step(self, t_s: npt.ArrayLike, r: npt.ArrayLike, y: npt.ArrayLike, p1: npt.ArrayLike,
             p2: npt.ArrayLike) -> BatchOutput:
        """Advance every member; arguments broadcast to (B,). Same units as
        :meth:`Controller.step`; members with ``dt == 0`` hold their last output.

        Raises
        ------
        FuzzyError
            On non-finite inputs, inputs that do not broadcast to (B,), or if any member's
            time goes backwards (nothing changes).
        """
        if self._fast is not None:
            return self._step_fast(t_s, r, y, p1, p2)
        return self._step_reference(t_s, r, y, p1, p2)

    def _step_fast(self, t_s: npt.ArrayLike, r: npt.ArrayLike, y: npt.ArrayLike,
                   p1: npt.ArrayLike, p2: npt.ArrayLike) -> BatchOutput:
        """:meth:`step` with the compiled kernel: inputs copied into a preallocated (5, B)
        buffer (numpy broadcasting), one kernel call, outputs in fresh arrays."""
        inp = self._in
        try:
            inp[0] = t_s
            inp[1] = r
            inp[2] = y
            inp[3] = p1
            inp[4] = p2
        except (TypeError, ValueError) as err:
            msg = f'controller inputs do not broadcast to ({self.n!r},): {err}'
            raise FuzzyError(msg) from err
        out = np.empty((7, inp.shape[1]))
        sat = np.empty(inp.shape[1], dtype=np.bool_)
        k = self._k
        status = self._fast.batch_step(inp, k.cst, k.fls, k.order_l, k.order_u, self._state,
                                       out, sat)
        if status:
            self._raise_status(status)
        cmd, unsat, e, d, zl, zr, pt = out
        return BatchOutput(cmd, unsat, sat, e, d, zl, zr, pt)

    def _raise_status(self, status: int) -> None:
        """Translate a nonzero :func:`~it2flc_controller.fast.batch_step` status."""
        if status > 0:
            msg = 'non-finite controller input in t_s, r, y, p1 or p2'
            raise FuzzyError(msg)
        i = -status - 1
        t, t_prev = float(self._in[0, i]), float(self._state[0, i])
        msg = f'time went backwards for member {i!r}: t_s={t!r} < previous {t_prev!r}'
        raise FuzzyError(msg)

    def _step_reference(self, t_s: npt.ArrayLike, r: npt.ArrayLike, y: npt.ArrayLike,
                        p1: npt.ArrayLike, p2: npt.ArrayLike) -> BatchOutput:
        """:meth:`step` in numpy operations on (B,) arrays (the reference engine)."""
        b = self.n
        t, r, y, p1, p2 = (np.broadcast_to(np.asarray(v, dtype=float), (b,))
                           for v in (t_s, r, y, p1, p2))
        if not all(np.isfinite(v).all() for v in (t, r, y, p1, p2)):
            msg = 'non-finite controller input in t_s, r, y, p1 or p2'
            raise FuzzyError(msg)
        a = self._a
        first = np.isnan(self._t)
        dt = np.where(first, 1.0, t - np.where(first, 0.0, self._t))
        if (dt < 0.0).any():
            i = int(np.argmax(dt < 0.0))
            msg = f'time went backwards for member {i!r}: t_s={t[i]!r} < previous {self._t[i]!r}'
            raise FuzzyError(msg)
        hold = (dt == 0.0) & ~first
        if hold.any():  # held members keep their output: any dt > 0 avoids 0/0 below
            dt = np.where(hold, 1.0, dt)
        e = r - y
        force = a['area'] * (p1 - p2)
        ds = np.where(a['meas'], self._y - y, e - (self._r - self._y))
        d = np.where(first, 0.0, (a['tau_d'] * self._d + ds) / (a['tau_d'] + dt))
        fhp = np.where(first, 0.0, a['tau_w'] / (a['tau_w'] + dt) * (self._fhp + force - self._f))
        w = self._w
        if self._any_integral:
            w_new = w + dt * a['ka'] * a['ki'] * e
            g = np.minimum(a['kt'] * dt, 1.0)
            w_aw = w_new + g * (self._last.command - self._last.cmd_unsat)
            w_new = np.where(a['aw'], w_aw, w_new)
            w = np.where(a['integral'] & ~first, w_new, w)
        w = np.where(a['integral'], w, 0.0)  # no integral term: PD (Ka Ki = 0) or fuzzy
        if self._any_fuzzy:
            x1 = np.clip(a['kp'] * e, a['umin'], a['umax'])
            x2 = np.clip(a['kd'] * d, a['umin'], a['umax'])
            zl, zr = compiled_eval_batch(self._fls, x1, x2)
            core_f = a['ka'] * (0.5 * (zl + zr))
        else:
            zl = zr = core_f = np.zeros(b)
        if self._any_pid:
            core_p = a['ka'] * (a['kp'] * e + a['kd'] * d) + w
            core = np.where(a['pid'], core_p, core_f)
            zl = np.where(a['pid'], np.nan, zl)
            zr = np.where(a['pid'], np.nan, zr)
        else:
            core = core_f
        pt = a['k_pf'] * fhp
        u = core - pt
        cmd = np.clip(u, a['u_min'], a['u_max'])
        new = BatchOutput(cmd, u, cmd != u, e, d, zl, zr, pt)
        if hold.any():
            new = BatchOutput(*(np.where(hold, old, nw) for old, nw in zip(self._last, new)))
            keep = ~hold
            self._t = np.where(keep, t, self._t)
            self._y = np.where(keep, y, self._y)
            self._r = np.where(keep, r, self._r)
            self._d = np.where(keep, d, self._d)
            self._f = np.where(keep, force, self._f)
            self._fhp = np.where(keep, fhp, self._fhp)
            self._w = np.where(keep, w, self._w)
        else:
            self._t = t.copy()
            self._y = y.copy()
            self._r = r.copy()
            self._d = d
            self._f = force
            self._fhp = fhp
            self._w = np.asarray(w, dtype=float).copy()
        self._last = new
        return new
