"""Small-signal loop margins of a controller config on the plant, and margin limits for the cost.

The loop (eq 12's ``Gc Gs Gd``, broken at the valve input) is linearized twice:

* the plant by the corrected eqs 8-11 at its operating position
  (:func:`pneu_plant_sim.linear.plant_tf`, voltage to position [m/V]);
* the controller by the slopes of its static control surface at ``e = de = 0``
  (:func:`linearize_controller`; exactly ``Ka Kp`` and ``Ka Kd`` for the PID), with its
  derivative filter, the integral term ``Ka Ki / s`` (every type with ``Ka Ki > 0``: the
  integral path of the PID-like FLC bypasses the fuzzy surface), the washed-out pressure
  feedback through eq (2) and the zero-order hold's half-period delay as a first-order Pade
  approximant (:func:`loop_tf`).

:func:`loop_margins` gives the gain, phase and delay margins of that loop
(:func:`pneu_plant_sim.linear.stability_margins`, python-control) and whether its closed loop is
stable, as a :class:`~ca_tuner.records.LoopMargins`; :func:`margins_at_plants` does so at every
plant of a list, by default the nominal plant and the 32 Table 1 corners
(:func:`margin_plants`).

:class:`MarginLimits` are lower bounds on those margins that the robust cost can impose
(``make_cost(..., margin_limits=MarginLimits())``; off by default). Its
:meth:`MarginLimits.violation` is a dimensionless measure of how far a candidate is from
meeting them::

    V = v(PM_nom; PM_nom_min) + max_j v(PM_j; PM_min) + max_j v(GM_j; GM_min)
        + max_j v(DM_j; DM_min)

over the plants ``j`` (the nominal one included), with ``v(m; m_min) = min(1, (m_min - m) /
m_min)`` for ``m < m_min`` and 0 otherwise (for ``m_min = 0``: 1 for a negative margin), ``v = 1``
for every term of a plant whose closed loop is unstable or whose margin is NaN; so
``0 <= V <= 4``. The penalty is ``weight (1 + V)`` [m^2 s] for ``V > 0`` and 0 otherwise:
any violation costs more than ``weight`` (100 m^2 s by default, far above the cost of any
trajectory that stays inside the stroke, and below the failure cost of 1e3 m^2 s), and a larger
violation costs more, so the optimizer is led back to the feasible region.

Small-signal only: a 0.1 m step drives the fuzzy surfaces far from the origin, where their
slopes differ; the margins say how the loop behaves near the set point.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import cast

import numpy as np
from numpy.typing import NDArray

from ca_tuner.errors import TunerError
from ca_tuner.records import LoopMargins
from it2flc_controller import ControllerConfig, control_surface
from pneu_plant_sim.linear import operating_point, plant_tf, stability_margins
from pneu_plant_sim.params import PlantParams, corners

__all__ = [
    'MarginLimits',
    'linearize_controller',
    'loop_margins',
    'loop_tf',
    'margin_plants',
    'margins_at_plants',
    'margins_of_tf',
]

Array = NDArray[np.float64]


# ------------------------------------------------------------------------------ the loop
def linearize_controller(config: ControllerConfig, h_e_m: float = 1.0e-6,
                         h_de_m_s: float = 1.0e-5) -> tuple[float, float]:
    """Small-signal slopes of the static control surface at the origin.

    Central differences of :func:`it2flc_controller.surface.control_surface`:
    ``du/de`` [V/m] and ``du/d(de)`` [V s/m] at ``e = de = 0`` (for ``'pid'`` exactly
    ``Ka Kp`` and ``Ka Kd``).

    Parameters
    ----------
    config : ControllerConfig
    h_e_m : float
        Step of the error [m].
    h_de_m_s : float
        Step of the error rate [m/s].
    """
    ue = control_surface(config, [-h_e_m, h_e_m], [0.0])[:, 0]
    ud = control_surface(config, [0.0], [-h_de_m_s, h_de_m_s])[0, :]
    return float((ue[1] - ue[0]) / (2 * h_e_m)), float((ud[1] - ud[0]) / (2 * h_de_m_s))


@functools.lru_cache(maxsize=256)
def _plant_polys(params: PlantParams) -> tuple[Array, Array]:
    """:func:`pneu_plant_sim.linear.plant_tf` at the plant's operating position (cached: the
    cost asks for the same plants for every candidate; the arrays are never written)."""
    num, den = plant_tf(params, operating_point(params))
    return cast(Array, num), cast(Array, den)


def _loop_polys(config: ControllerConfig, params: PlantParams, k_e: float, k_de: float,
                dt_s: float) -> tuple[Array, Array]:
    ng, dg = _plant_polys(params)
    den_c = np.polymul([config.tau_d, 1.0], [config.tau_w, 1.0])
    num_c = np.polymul([k_e], den_c)
    num_c = np.polyadd(num_c, np.polymul([k_de, 0.0], [config.tau_w, 1.0]))
    if config.k_pf > 0.0:
        pf = np.polymul([config.k_pf * config.tau_w, 0.0], [params.M, params.b, 0.0])
        num_c = np.polyadd(num_c, np.polymul(pf, [config.tau_d, 1.0]))
    if config.ka * config.ki > 0.0:  # the integral term of every type (controller.py)
        num_c = np.polyadd(np.polymul(num_c, [1.0, 0.0]),
                           np.polymul([config.ka * config.ki], den_c))
        den_c = np.polymul(den_c, [1.0, 0.0])
    pade_n, pade_d = [-dt_s / 4.0, 1.0], [dt_s / 4.0, 1.0]
    num = cast(Array, np.polymul(np.polymul(num_c, ng), pade_n))  # numpy: floating[Any]
    den = cast(Array, np.polymul(np.polymul(den_c, dg), pade_d))
    return np.trim_zeros(num, 'f'), np.trim_zeros(den, 'f')


def loop_tf(config: ControllerConfig, params: PlantParams, dt_s: float = 1.0e-3
            ) -> tuple[Array, Array, dict[str, float]]:
    """Open loop ``L(s)``, broken at the valve input, of the linearized controller and plant.

    ``L = [k_e + k_de s / (tau_d s + 1) + Ka Ki / s + k_pf tau_w s / (tau_w s + 1) (M s^2 + b s)]
    G(s) P(s)`` with ``k_e, k_de`` from :func:`linearize_controller` (the surface slopes for the
    fuzzy types, ``Ka Kp`` and ``Ka Kd`` for ``'pid'``), the integral term ``Ka Ki / s`` for
    every type with ``Ka Ki > 0`` (the integral integrates the error itself, so it is the same
    term for the fuzzy types and the PID; none for ``Ki = 0``), the pressure term from eq (2)
    (``A (P1 - P2) = M x'' + b x'`` without a load), ``G`` the voltage-to-position TF of
    :func:`pneu_plant_sim.linear.plant_tf` (eqs 8-11) at the plant's operating position and
    ``P = (1 - s dt/4) / (1 + s dt/4)`` the first-order Pade approximant of the zero-order
    hold's half-period delay.

    Parameters
    ----------
    config : ControllerConfig
    params : PlantParams
    dt_s : float
        Control period [s].

    Returns
    -------
    num, den : ndarray
        Polynomials of ``L`` (highest power first).
    info : dict
        ``du_de_v_per_m``, ``du_dde_v_s_per_m`` (the slopes) and ``ki_v_per_m_s`` (``Ka Ki``,
        the integral gain [V/(m s)]; 0 without an integral).
    """
    k_e, k_de = linearize_controller(config)
    num, den = _loop_polys(config, params, k_e, k_de, dt_s)
    return num, den, {'du_de_v_per_m': k_e, 'du_dde_v_s_per_m': k_de,
                      'ki_v_per_m_s': config.ka * config.ki}


def margins_of_tf(num: Array, den: Array) -> LoopMargins:
    """:class:`~ca_tuner.records.LoopMargins` of an open loop ``num / den`` (highest power
    first): the margins of :func:`pneu_plant_sim.linear.stability_margins` and the sign of the
    real parts of the roots of ``den + num`` (the closed loop with unit negative feedback)."""
    m = stability_margins(num, den)
    cl = np.roots(np.polyadd(den, num))
    return LoopMargins(gain_margin_db=m.gain_margin_db, phase_margin_deg=m.phase_margin_deg,
                       delay_margin_s=m.delay_margin_s,
                       gain_crossover_rad_s=m.gain_crossover_rad_s,
                       phase_crossover_rad_s=m.phase_crossover_rad_s,
                       closed_loop_stable=bool(np.all(cl.real < 0.0)))


def loop_margins(config: ControllerConfig, params: PlantParams, dt_s: float = 1.0e-3
                 ) -> LoopMargins:
    """Margins of the loop of :func:`loop_tf` (``config`` on ``params``, period ``dt_s``
    [s])."""
    num, den, _ = loop_tf(config, params, dt_s)
    return margins_of_tf(num, den)


def margin_plants(base: PlantParams | None = None) -> list[tuple[str, PlantParams]]:
    """``('nominal', base)`` followed by the 32 Table 1 corners of ``base``
    (:func:`pneu_plant_sim.params.corners`; default base ``PlantParams.nominal()``)."""
    nominal = PlantParams.nominal() if base is None else base
    return [('nominal', nominal), *corners(nominal)]


def margins_at_plants(config: ControllerConfig,
                      plants: Sequence[tuple[str, PlantParams]] | None = None,
                      dt_s: float = 1.0e-3) -> list[tuple[str, LoopMargins]]:
    """Margins of one controller config at every plant of a list.

    The controller is linearized once (its slopes do not depend on the plant); each plant's
    transfer function is cached.

    Parameters
    ----------
    config : ControllerConfig
    plants : sequence of (name, PlantParams), optional
        Default :func:`margin_plants` (nominal and the 32 corners).
    dt_s : float
        Control period [s].

    Returns
    -------
    list of (name, LoopMargins)
        In the order of ``plants``.
    """
    items = margin_plants() if plants is None else list(plants)
    if not items:
        msg = 'plants is empty'
        raise TunerError(msg)
    k_e, k_de = linearize_controller(config)
    out = []
    for i, item in enumerate(items):
        if not (isinstance(item, tuple) and len(item) == 2
                and isinstance(item[1], PlantParams)):
            msg = f'plants[{i}]={item!r} is not a (name, PlantParams) pair'
            raise TunerError(msg)
        num, den = _loop_polys(config, item[1], k_e, k_de, dt_s)
        out.append((str(item[0]), margins_of_tf(num, den)))
    return out


# ---------------------------------------------------------------------------- the limits
def _shortfall(value: float, limit: float) -> float:
    """``v(m; m_min)`` of the module docstring, in [0, 1]."""
    if math.isnan(value):
        return 1.0
    if value >= limit:
        return 0.0
    if limit == 0.0:
        return 1.0
    return min(1.0, (limit - value) / limit)


@dataclass(frozen=True)
class MarginLimits:
    """Lower bounds on the small-signal margins at every plant (module docstring).

    Attributes
    ----------
    min_phase_margin_deg : float
        Phase margin [deg] at every plant (nominal and corners).
    min_gain_margin_db : float
        Gain margin [dB] at every plant.
    min_delay_margin_s : float
        Delay margin [s] at every plant (3 ms: three control periods of extra latency).
    min_nominal_phase_margin_deg : float
        Phase margin [deg] at the nominal plant.
    weight : float
        Penalty scale [m^2 s]: a violation ``V`` costs ``weight (1 + V)``.
    """

    min_phase_margin_deg: float = 35.0
    min_gain_margin_db: float = 6.0
    min_delay_margin_s: float = 0.003
    min_nominal_phase_margin_deg: float = 45.0
    weight: float = 100.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0.0:
                msg = f'MarginLimits.{f.name}={v!r} must be a finite number >= 0'
                raise TunerError(msg)
            object.__setattr__(self, f.name, float(v))
        if self.weight <= 0.0:
            msg = f'MarginLimits.weight={self.weight!r} [m^2 s] must be positive'
            raise TunerError(msg)

    def violation(self, nominal: LoopMargins, plants: Sequence[LoopMargins]) -> float:
        """``V`` in [0, 4] (module docstring) of the margins at the nominal plant and at every
        plant of ``plants`` (the nominal one may be among them)."""
        every = [nominal, *plants]
        v_nom = 1.0 if not nominal.closed_loop_stable else _shortfall(
            nominal.phase_margin_deg, self.min_nominal_phase_margin_deg)
        v_pm = v_gm = v_dm = 0.0
        for m in every:
            if not m.closed_loop_stable:
                v_pm = v_gm = v_dm = 1.0
                break
            v_pm = max(v_pm, _shortfall(m.phase_margin_deg, self.min_phase_margin_deg))
            v_gm = max(v_gm, _shortfall(m.gain_margin_db, self.min_gain_margin_db))
            v_dm = max(v_dm, _shortfall(m.delay_margin_s, self.min_delay_margin_s))
        return float(v_nom + v_pm + v_gm + v_dm)

    def failures(self, named: Sequence[tuple[str, LoopMargins]]) -> list[str]:
        """What misses the limits, one phrase each (empty if nothing: exactly when
        :meth:`violation` is 0), for margins at named plants, the nominal one first (as
        :func:`margins_at_plants` returns them).

        E.g. ``['gain margin 4.43 dB < 6 dB at M+ b- ...']``: per limit the worst plant; an
        unstable linearization or an undefined (NaN) margin is named as such.
        """
        if not named:
            msg = 'no margins given'
            raise TunerError(msg)
        out = [f'closed loop unstable at {name}' for name, m in named
               if not m.closed_loop_stable]
        if out:
            return out
        checks = [('nominal phase margin', 'phase_margin_deg', 'deg', 1.0,
                   self.min_nominal_phase_margin_deg, named[:1]),
                  ('phase margin', 'phase_margin_deg', 'deg', 1.0, self.min_phase_margin_deg,
                   named),
                  ('gain margin', 'gain_margin_db', 'dB', 1.0, self.min_gain_margin_db, named),
                  ('delay margin', 'delay_margin_s', 'ms', 1e3, self.min_delay_margin_s, named)]
        for label, attr, unit, k, limit, where in checks:
            values = [(float(getattr(m, attr)), name) for name, m in where]
            nan = [name for v, name in values if math.isnan(v)]
            if nan:
                out.append(f'{label} undefined at {nan[0]}')
                continue
            worst, name = min(values)
            if _shortfall(worst, limit) > 0.0:
                out.append(f'{label} {worst * k:.3g} {unit} < {limit * k:.3g} {unit} at {name}')
        return out

    def penalty(self, nominal: LoopMargins, plants: Sequence[LoopMargins]) -> float:
        """``weight (1 + V)`` [m^2 s] if ``V > 0``, else 0 (module docstring)."""
        v = self.violation(nominal, plants)
        return self.weight * (1.0 + v) if v > 0.0 else 0.0

    def to_dict(self) -> dict[str, float]:
        """The limits as a dict."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}
