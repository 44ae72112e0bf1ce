"""Plant parameters of the pneumatic servo actuator (paper Table 1 plus the omitted values).

Every quantity is in SI units: [kg], [m], [s], [Pa abs], [V], [K].

Table 1 of the paper mixes two kinds of "ranges":

* **parameters** of the plant, uncertain within a range: load mass ``M`` (1.81..2.01 kg),
  viscous damping ``b`` (60..80 N s/m), valve time constant ``tau_v`` (3.6..5 ms) and the valve
  flow gain ``Cf`` (8..13.6 kg/(s m)), which for a given supply and null pressure is the orifice
  gain ``Kf`` scaled by ``Cf / 13.6``;
* **operating-point quantities** that follow from where the piston is and what it carries, not
  from the hardware: the chamber pressures ``P1`` (3.7..4.5 bar) and ``P2`` (2.3..3.7 bar) are the
  pressures that balance a load force (``A (P1 - P2) = Fd``), the chamber volumes ``V1``, ``V2``
  (1.32..3.96e-4 m^3) are ``V10 + A x`` and ``V20 - A x`` for a piston position
  ``x`` in +-0.1245 m, ``xvo`` (0..0.125 mm) is the spool opening that holds such a load with a
  leaking valve, and ``Cf``, ``Cp`` are slopes of eq (6) evaluated there.

The 5 uncertain parameters of the "32 Table 1 corners" (``UNCERTAIN``) are therefore
``M``, ``b``, ``tau_v``, ``Kf`` (Cf 8..13.6) and ``x_init``, the operating position about which a
step is taken; ``x_init`` spans Table 1's V1/V2 range (1.32..3.96e-4 m^3), so the corners cover the
stiffest and the softest pneumatic spring. The pressures are not made uncertain: they are set by
the load and the valve, not chosen.

Omitted values, chosen once here (see ``README.md``, "Model and parameters"):

* ``Patm = 101325 Pa`` (standard atmosphere), ``Ps = 5.0e5 Pa abs``: with a symmetric
  critical-centre valve the null pressure, where supply inflow equals exhaust outflow per unit of
  spool opening, ``Ps phi(P0/Ps) = P0 phi(Patm/P0)`` (eq 6), is then ``P0 = 3.7023 bar``, i.e.
  Table 1's 3.7 bar. ``P0`` is computed by :func:`pneu_plant_sim.flow.null_pressure`, not typed
  in.
* ``Kf`` [m] (orifice area per unit spool travel) is derived by
  :func:`pneu_plant_sim.flow.kf_for_flow_gain` so that
  the linearized flow gain ``Cf = dm1/dxv`` at the nominal operating point (x = 0, P1 = P2 = P0,
  xv = 0) equals Table 1's 13.6 kg/(s m): ``Kf = 0.015809 m``. At the null the supply-side and
  exhaust-side slopes are equal, so ``Cf1 = Cf2 = 13.6`` from either side.
* ``u_max = 10 V`` (the common industrial +-10 V valve input), so the spool stroke is
  ``kv u_max = 2.5 mm``.
* ``V_dead = 1.0e-5 m^3`` (10 cm^3, about 4 % of V10: ports and a short tube): a floor on each
  chamber volume. The paper's ``V10 = 2.64e-4 m^3`` is almost exactly ``A x_stop = 2.65e-4 m^3``,
  i.e. a chamber would vanish at the stop; with the floor ``V1 = max(V10 + A x, V_dead)``.
* ``lin_width = 0.01``: the subsonic branch of eq (6) is replaced by a quadratic to zero flow,
  joined with equal value and slope, over the pressure ratios ``1 - lin_width <= Pd/Pu <= 1``;
  see :func:`pneu_plant_sim.flow.flow_ratio_factor`.
* ``x_leak = 0`` (ideal critical-centre valve, Table 1's Cp = 0 at null); a positive value opens
  every metering edge by ``x_leak`` [m] and makes the null pressure an attracting equilibrium.

Optional effects of real servo-pneumatic axes, all off by default (the paper's plant; doc/model.md,
section 'Optional plant effects'):

* friction beside the viscous term ``b``: Coulomb ``Fc`` [N] and static ``Fs`` [N] friction with
  a Stribeck curve of velocity ``v_stribeck`` [m/s], and the Karnopp stick band ``v_stick``
  [m/s] (off while ``Fs = 0``);
* valve: spool overlap ``x_overlap`` [m] (a dead band of ``x_overlap / kv`` [V] around 0 V),
  laminar null leakage ``q_leak`` [kg/s] and the flow gain ratio ``flow_gain_ratio`` [-] of
  retraction to extension (off at 0, 0 and 1);
* supply: a reservoir of volume ``supply_volume`` [m^3] at the valve's supply port, fed from
  the ideal source at ``Ps`` through the line conductance ``supply_conductance`` [kg/(s Pa)]
  and drained by the valve, so that the supply pressure sags with the flow drawn (off while
  ``supply_volume = 0``: the ideal supply at ``Ps``).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import PlantError
from .flow import (
    GAMMA_AIR,
    LIN_WIDTH,
    P_CRIT_SANVILLE,
    R_AIR,
    T_SUPPLY_K,
    kf_for_flow_gain,
    null_pressure,
)
from .kernel_constants import kernel_constants

__all__ = [
    'CF_NOMINAL',
    'FIELD_NAMES',
    'FRICTION_FIELDS',
    'PARAM_RANGES',
    'PARAM_UNITS',
    'SUPPLY_FIELDS',
    'UNCERTAIN',
    'VALVE_EFFECT_FIELDS',
    'ParamArrays',
    'PlantParams',
    'corners',
    'sample',
    'stack',
]

#: Table 1 nominal flow gain Cf1 = Cf2 [kg/(s m)].
CF_NOMINAL = 13.6
#: Table 1 minimum flow gain [kg/(s m)].
CF_MIN = 8.0
#: Table 1 chamber volume range [m^3] (operating-point quantity, see module docstring).
V_TABLE_MIN = 1.32e-4

_P_ATM_PA = 101325.0
_P_SUPPLY_PA = 5.0e5



_P0_NOMINAL = null_pressure(_P_SUPPLY_PA, _P_ATM_PA, P_CRIT_SANVILLE, LIN_WIDTH)
_KF_NOMINAL = kf_for_flow_gain(CF_NOMINAL, _P_SUPPLY_PA, _P0_NOMINAL)


#: Valid range (inclusive) of every field, for validation and ROS parameter descriptors.
PARAM_RANGES: dict[str, tuple[float, float]] = {
    'M': (0.1, 100.0),            # [kg]
    'b': (0.0, 5000.0),           # [N s/m]
    'A': (1.0e-5, 1.0e-2),        # [m^2]
    'R': (100.0, 1000.0),         # [J/(kg K)]
    'T': (200.0, 400.0),          # [K]
    'gamma': (1.01, 1.67),        # [-]
    'alpha': (0.1, 2.0),          # [-]
    'kv': (1.0e-6, 1.0e-2),       # [m/V]
    'tau_v': (1.0e-4, 0.1),       # [s]
    'Ps': (1.5e5, 1.2e6),         # [Pa abs]
    'Patm': (5.0e4, 1.2e5),       # [Pa abs]
    'u_max': (0.1, 24.0),         # [V]
    'Kf': (1.0e-4, 0.1),          # [m]
    'Pcr': (0.0, 0.6),            # [-]
    'V10': (1.0e-6, 1.0e-2),      # [m^3]
    'V20': (1.0e-6, 1.0e-2),      # [m^3]
    'V_dead': (1.0e-6, 1.0e-3),   # [m^3]
    'x_stop': (1.0e-3, 2.0),      # [m]
    'P0': (5.0e4, 1.2e6),         # [Pa abs]
    'x_init': (-2.0, 2.0),        # [m]
    'x_leak': (0.0, 1.0e-4),      # [m]
    'lin_width': (1.0e-4, 0.1),   # [-]
    'Fc': (0.0, 5000.0),          # [N]
    'Fs': (0.0, 5000.0),          # [N]
    'v_stribeck': (1.0e-4, 1.0),  # [m/s]
    'v_stick': (1.0e-6, 1.0e-2),  # [m/s]
    'x_overlap': (0.0, 5.0e-3),   # [m]
    'q_leak': (0.0, 1.0e-2),      # [kg/s]
    'flow_gain_ratio': (0.25, 4.0),  # [-]
    'supply_volume': (0.0, 1.0),  # [m^3]
    'supply_conductance': (1.0e-9, 1.0e-4),  # [kg/(s Pa)]
}

#: Unit of every field, for messages and ROS parameter descriptions.
PARAM_UNITS: dict[str, str] = {
    'M': 'kg', 'b': 'N s/m', 'A': 'm^2', 'R': 'J/(kg K)', 'T': 'K', 'gamma': '-', 'alpha': '-',
    'kv': 'm/V', 'tau_v': 's', 'Ps': 'Pa abs', 'Patm': 'Pa abs', 'u_max': 'V', 'Kf': 'm',
    'Pcr': '-', 'V10': 'm^3', 'V20': 'm^3', 'V_dead': 'm^3', 'x_stop': 'm', 'P0': 'Pa abs',
    'x_init': 'm', 'x_leak': 'm', 'lin_width': '-', 'Fc': 'N', 'Fs': 'N', 'v_stribeck': 'm/s',
    'v_stick': 'm/s', 'x_overlap': 'm', 'q_leak': 'kg/s', 'flow_gain_ratio': '-',
    'supply_volume': 'm^3', 'supply_conductance': 'kg/(s Pa)',
}

#: Fields of the optional friction effect (off while ``Fs = 0``).
FRICTION_FIELDS: tuple[str, ...] = ('Fc', 'Fs', 'v_stribeck', 'v_stick')
#: Fields of the optional valve effects (off at ``x_overlap = q_leak = 0``,
#: ``flow_gain_ratio = 1``).
VALVE_EFFECT_FIELDS: tuple[str, ...] = ('x_overlap', 'q_leak', 'flow_gain_ratio')
#: Fields of the optional supply reservoir (off while ``supply_volume = 0``: ideal supply).
SUPPLY_FIELDS: tuple[str, ...] = ('supply_volume', 'supply_conductance')


@dataclass(frozen=True)
class PlantParams:
    """Parameters of the nonlinear plant, eqs (1)-(6), SI units.

    Attributes
    ----------
    M : float
        Moving mass, piston and load [kg] (Table 1: 1.81..1.91..2.01).
    b : float
        Viscous damping [N s/m] (Table 1: 60..70..80).
    A : float
        Piston annulus area [m^2] (Table 1: 10.6 cm^2).
    R : float
        Gas constant of air [J/(kg K)] (287).
    T : float
        Supply air temperature [K] (300).
    gamma : float
        Ratio of specific heats [-] (1.4).
    alpha : float
        Pressure-volume work correction factor [-] (0.89).
    kv : float
        Spool position gain [m/V] (Table 1: 0.25 mm/V).
    tau_v : float
        Valve time constant [s] (Table 1: 3.6..4.2..5 ms).
    Ps : float
        Supply pressure [Pa abs] (omitted in the paper; 5.0e5).
    Patm : float
        Exhaust (atmospheric) pressure [Pa abs] (omitted; 101325).
    u_max : float
        Valve input limit [V]; the voltage is saturated to +-u_max (omitted; 10).
    Kf : float
        Orifice gain [m]: open area = Kf |xv| (omitted; derived from Cf = 13.6).
    Pcr : float
        Critical pressure ratio of eq (6) [-] (Sanville: 0.2).
    V10, V20 : float
        Chamber volumes at mid stroke x = 0 [m^3] (Table 1: 2.64e-4).
    V_dead : float
        Floor of each chamber volume [m^3] (omitted; 1.0e-5).
    x_stop : float
        End stops at +-x_stop [m] (500 mm stroke: 0.25).
    P0 : float
        Initial and null chamber pressure [Pa abs] (Table 1: 3.7 bar; computed).
    x_init : float
        Default initial / operating position [m] (0; uncertain +-0.1245 for the corners).
    x_leak : float
        Leakage opening of every metering edge [m] (0: ideal critical centre).
    lin_width : float
        Width of the linear region of eq (6) near Pd/Pu = 1 [-] (0.01).
    Fc : float
        Coulomb friction force [N] of the sliding piston (0: off). Sliding friction
        ``(Fc + (Fs - Fc) exp(-(v/v_stribeck)^2)) sign(v)`` beside ``b v`` in eq (2).
    Fs : float
        Static (breakaway) friction force [N], ``Fs >= Fc`` (0: no friction at all). While
        ``|v| <= v_stick`` and the applied force ``|A (P1 - P2) - fd| <= Fs`` the piston sticks.
    v_stribeck : float
        Stribeck velocity [m/s]: the friction falls from ``Fs`` towards ``Fc`` over about this
        speed (default 0.02; used only with friction on).
    v_stick : float
        Half-width of the Karnopp stick band [m/s], below ``v_stribeck`` (default 1e-4; used
        only with friction on).
    x_overlap : float
        Spool overlap [m]: each metering edge opens only when the spool travels beyond
        ``x_overlap``, a dead band of ``+-x_overlap / kv`` [V] around 0 V (0: critical centre).
    q_leak : float
        Null leakage [kg/s]: laminar clearance flow across the closed metering edges; the
        valve's total supply-to-exhaust flow with both working ports blocked (0: none).
    flow_gain_ratio : float
        Flow gain of retraction (xv < 0) over that of extension (xv > 0) [-] (1: symmetric).
    supply_volume : float
        Volume of the supply reservoir at the valve's supply port (hose, manifold, a local air
        tank) [m^3] (0: ideal supply, the valve sees ``Ps`` at any flow). With a volume the
        reservoir pressure is a sixth state ``PS`` of the model
        (:mod:`pneu_plant_sim.model`).
    supply_conductance : float
        Laminar conductance of the line from the ideal source at ``Ps`` to the reservoir
        [kg/(s Pa)]: inflow ``supply_conductance (Ps - P_supply)`` (default 2e-6; used only
        with ``supply_volume > 0``). A steady draw ``q`` [kg/s] sags the supply by
        ``q / supply_conductance`` [Pa]; a closed valve recovers with the time constant
        ``supply_volume / (gamma R T supply_conductance)`` [s].
    """

    M: float = 1.91
    b: float = 70.0
    A: float = 10.6e-4
    R: float = R_AIR
    T: float = T_SUPPLY_K
    gamma: float = GAMMA_AIR
    alpha: float = 0.89
    kv: float = 0.25e-3
    tau_v: float = 4.2e-3
    Ps: float = _P_SUPPLY_PA
    Patm: float = _P_ATM_PA
    u_max: float = 10.0
    Kf: float = _KF_NOMINAL
    Pcr: float = P_CRIT_SANVILLE
    V10: float = 2.64e-4
    V20: float = 2.64e-4
    V_dead: float = 1.0e-5
    x_stop: float = 0.25
    P0: float = _P0_NOMINAL
    x_init: float = 0.0
    x_leak: float = 0.0
    lin_width: float = LIN_WIDTH
    Fc: float = 0.0
    Fs: float = 0.0
    v_stribeck: float = 0.02
    v_stick: float = 1.0e-4
    x_overlap: float = 0.0
    q_leak: float = 0.0
    flow_gain_ratio: float = 1.0
    supply_volume: float = 0.0
    supply_conductance: float = 2.0e-6

    @property
    def friction(self) -> bool:
        """Whether the Coulomb/static friction effect is on (``Fs > 0``)."""
        return self.Fs > 0.0

    @property
    def valve_effects(self) -> bool:
        """Whether any valve effect is on (overlap, null leakage, unequal flow gains)."""
        return self.x_overlap > 0.0 or self.q_leak > 0.0 or self.flow_gain_ratio != 1.0

    @property
    def supply(self) -> bool:
        """Whether the supply reservoir is modelled (``supply_volume > 0``): the state then has
        the sixth component ``PS``, the supply pressure at the valve."""
        return self.supply_volume > 0.0

    @property
    def supply_time_constant(self) -> float:
        """Time constant of the supply reservoir with the valve closed [s]:
        ``supply_volume / (gamma R T supply_conductance)`` (0 with the ideal supply)."""
        return self.supply_volume / (self.gamma * self.R * self.T * self.supply_conductance)

    @classmethod
    def nominal(cls) -> PlantParams:
        """Table 1 nominal values with the omitted ones (the field defaults).

        ``P0`` and ``Kf`` are computed at import by :func:`~pneu_plant_sim.flow.null_pressure`
        and :func:`~pneu_plant_sim.flow.kf_for_flow_gain`, not typed in.

        Examples
        --------
        >>> p = PlantParams.nominal()
        >>> round(p.P0), round(p.Kf, 6)
        (370225, 0.015809)
        """
        return cls().validate()

    def replace(self, **changes: float) -> PlantParams:
        """Return a validated copy with ``changes`` applied (field names as keywords)."""
        unknown = sorted(set(changes) - set(FIELD_NAMES))
        if unknown:
            raise PlantError(f'unknown plant parameter(s) {unknown!r}')
        return dataclasses.replace(self, **changes).validate()

    def as_dict(self) -> dict[str, float]:
        """Fields as a plain ``{name: value}`` dict (SI units)."""
        return {name: float(getattr(self, name)) for name in FIELD_NAMES}

    def validate(self) -> PlantParams:
        """Check every field and the relations between them; return ``self``.

        Raises
        ------
        PlantError
            Naming the first offending value.
        """
        for name in FIELD_NAMES:
            value = getattr(self, name)
            lo, hi = PARAM_RANGES[name]
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise PlantError(f'{name} = {value!r} is not a real number')
            if not math.isfinite(value) or not lo <= value <= hi:
                raise PlantError(
                    f'{name} = {value!r} [{PARAM_UNITS[name]}] is outside [{lo!r}, {hi!r}]')
        # PARAM_RANGES alone guarantee Patm < Ps and Pcr + lin_width < 1.
        if not self.Patm <= self.P0 <= self.Ps:
            raise PlantError(
                f'P0 = {self.P0!r} must lie in [Patm, Ps] = [{self.Patm!r}, {self.Ps!r}] [Pa abs]')
        if abs(self.x_init) > self.x_stop:
            raise PlantError(
                f'x_init = {self.x_init!r} lies beyond the end stops +-{self.x_stop!r} [m]')
        if self.V_dead >= min(self.V10, self.V20):
            raise PlantError(
                f'V_dead = {self.V_dead!r} must be below V10 = {self.V10!r} and '
                f'V20 = {self.V20!r} [m^3]')
        if self.Fs < self.Fc:
            raise PlantError(
                f'Fs = {self.Fs!r} must not be below Fc = {self.Fc!r} [N] (static friction is '
                'at least the Coulomb friction)')
        if self.v_stick >= self.v_stribeck:
            raise PlantError(
                f'v_stick = {self.v_stick!r} must be below v_stribeck = {self.v_stribeck!r} '
                '[m/s]')
        if self.x_overlap >= self.kv * self.u_max:
            raise PlantError(
                f'x_overlap = {self.x_overlap!r} must be below the spool stroke kv u_max = '
                f'{self.kv * self.u_max!r} [m]')
        return self


FIELD_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(PlantParams))


def _uncertain_ranges() -> dict[str, tuple[float, float]]:
    nom = PlantParams.nominal()
    x_span = (nom.V10 - V_TABLE_MIN) / nom.A
    return {
        'M': (1.81, 2.01),
        'b': (60.0, 80.0),
        'tau_v': (3.6e-3, 5.0e-3),
        'Kf': (nom.Kf * CF_MIN / CF_NOMINAL, nom.Kf),
        'x_init': (-x_span, x_span),
    }


#: Table 1 ranges of the 5 uncertain parameters, ``name: (min, max)`` in SI units.
#: ``Kf`` spans Cf = 8..13.6 kg/(s m); ``x_init`` spans V1, V2 = 1.32..3.96e-4 m^3.
UNCERTAIN: dict[str, tuple[float, float]] = _uncertain_ranges()


def _base(base: PlantParams | None) -> PlantParams:
    if base is None:
        return PlantParams.nominal()
    if not isinstance(base, PlantParams):
        raise PlantError(f'base must be PlantParams or None, got {base!r}')
    return base


def corners(base: PlantParams | None = None) -> list[tuple[str, PlantParams]]:
    """All 2^5 = 32 min/max combinations of the ``UNCERTAIN`` parameters.

    Parameters
    ----------
    base : PlantParams, optional
        Values of the other fields (default: nominal).

    Returns
    -------
    list of (str, PlantParams)
        Names like ``'M- b+ tau_v- Kf+ x_init-'`` ('-' = Table 1 min, '+' = max).
    """
    base = _base(base)
    names = list(UNCERTAIN)
    out: list[tuple[str, PlantParams]] = []
    for signs in itertools.product((0, 1), repeat=len(names)):
        changes = {n: UNCERTAIN[n][s] for n, s in zip(names, signs)}
        label = ' '.join(f'{n}{"-+"[s]}' for n, s in zip(names, signs))
        out.append((label, dataclasses.replace(base, **changes).validate()))
    return out


def sample(n: int, rng: np.random.Generator | int | None = None,
           base: PlantParams | None = None) -> list[PlantParams]:
    """Draw ``n`` parameter sets uniformly inside the ``UNCERTAIN`` ranges.

    Parameters
    ----------
    n : int
        Number of sets, ``n >= 0``.
    rng : numpy.random.Generator or int or None
        Random source or seed; the same seed gives the same sets.
    base : PlantParams, optional
        Values of the other fields (default: nominal).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise PlantError(f'n must be a non-negative integer, got {n!r}')
    gen = np.random.default_rng(rng)
    base = _base(base)
    names = list(UNCERTAIN)
    lo = np.array([UNCERTAIN[k][0] for k in names])
    hi = np.array([UNCERTAIN[k][1] for k in names])
    draws = lo + (hi - lo) * gen.random((int(n), len(names)))
    return [dataclasses.replace(base, **{k: float(v) for k, v in zip(names, row)}).validate()
            for row in draws]


@dataclass(frozen=True)
class ParamArrays:
    """Structure of arrays of B parameter sets: every field of :class:`PlantParams`, shape (B,).

    Build with :func:`stack`. ``supply`` tells whether some set models the supply reservoir.
    ``derived`` holds the per-set constants of the compiled kernels
    (shape (B, N_CONSTANTS), see :func:`pneu_plant_sim.kernel_constants.kernel_constants`),
    ``derived_t`` its transpose (N_CONSTANTS, B), C-contiguous, the table the kernels read.
    """

    M: np.ndarray
    b: np.ndarray
    A: np.ndarray
    R: np.ndarray
    T: np.ndarray
    gamma: np.ndarray
    alpha: np.ndarray
    kv: np.ndarray
    tau_v: np.ndarray
    Ps: np.ndarray
    Patm: np.ndarray
    u_max: np.ndarray
    Kf: np.ndarray
    Pcr: np.ndarray
    V10: np.ndarray
    V20: np.ndarray
    V_dead: np.ndarray
    x_stop: np.ndarray
    P0: np.ndarray
    x_init: np.ndarray
    x_leak: np.ndarray
    lin_width: np.ndarray
    Fc: np.ndarray
    Fs: np.ndarray
    v_stribeck: np.ndarray
    v_stick: np.ndarray
    x_overlap: np.ndarray
    q_leak: np.ndarray
    flow_gain_ratio: np.ndarray
    supply_volume: np.ndarray
    supply_conductance: np.ndarray
    derived: np.ndarray = field(init=False, repr=False, compare=False)
    derived_t: np.ndarray = field(init=False, repr=False, compare=False)
    #: whether some set models the supply reservoir (its states then have 6 columns)
    supply: bool = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        d = kernel_constants({k: getattr(self, k) for k in FIELD_NAMES})
        object.__setattr__(self, 'derived', d)
        object.__setattr__(self, 'derived_t', np.ascontiguousarray(d.T))
        object.__setattr__(self, 'supply', bool(np.any(np.asarray(self.supply_volume) > 0.0)))

    def __len__(self) -> int:
        return int(self.M.shape[0])

    @property
    def size(self) -> int:
        """Number of parameter sets B."""
        return len(self)

    def row(self, i: int) -> PlantParams:
        """The i-th parameter set as :class:`PlantParams`."""
        return PlantParams(**{k: float(getattr(self, k)[i]) for k in FIELD_NAMES})


def stack(params_list: Sequence[PlantParams] | PlantParams) -> ParamArrays:
    """Stack parameter sets into a :class:`ParamArrays` (each field shape (B,)).

    Parameters
    ----------
    params_list : sequence of PlantParams, or one PlantParams (B = 1)
    """
    if isinstance(params_list, PlantParams):
        params_list = [params_list]
    items = list(params_list)
    if not items:
        raise PlantError(f'need at least one PlantParams, got {params_list!r}')
    for i, p in enumerate(items):
        if not isinstance(p, PlantParams):
            raise PlantError(f'item {i} is not PlantParams: {p!r}')
        p.validate()
    cols: dict[str, Any] = {
        k: np.ascontiguousarray([float(getattr(p, k)) for p in items], dtype=np.float64)
        for k in FIELD_NAMES}
    return ParamArrays(**cols)
