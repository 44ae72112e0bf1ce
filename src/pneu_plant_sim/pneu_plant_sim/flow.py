"""Orifice flow of the valve, paper eq (6) (Sanville), regularized near pressure ratio 1.

Mass flow from an upstream port at ``Pu`` to a downstream port at ``Pd`` through an opening
``a`` [m] of a metering edge::

    q(Pu, Pd, a) = C1 Kf a Pu phi(Pd/Pu) / sqrt(T),   q(Pu, Pd) = -q(Pd, Pu)            (6)

with ``phi(r) = 1`` for ``r <= Pcr`` (choked) and ``sqrt(1 - ((r - Pcr)/(1 - Pcr))^2)`` for
``Pcr < r < 1 - lin_width`` (subsonic). Over ``1 - lin_width <= r <= 1`` the subsonic branch
(infinite slope at ``r = 1``) is replaced by ``a z + c z^2``, ``z = 1 - r``, joined with equal
value and slope (see :func:`regularization_coefficients`).

Also the two omitted values that follow from eq (6): the null pressure ``P0`` of a symmetric
critical-centre valve (:func:`null_pressure`) and the orifice gain ``Kf`` that gives Table 1's
flow gain (:func:`kf_for_flow_gain`).

Functions of plain numbers and arrays only (no parameter records), so that both the records
(:mod:`pneu_plant_sim.params`, which computes the nominal ``P0`` and ``Kf`` with them) and the
model (:mod:`pneu_plant_sim.model`, :func:`~pneu_plant_sim.model.mass_flow`) import them.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import PlantError

__all__ = [
    'GAMMA_AIR',
    'LIN_WIDTH',
    'P_CRIT_SANVILLE',
    'R_AIR',
    'T_SUPPLY_K',
    'c1_constant',
    'flow_ratio_factor',
    'kf_for_flow_gain',
    'null_pressure',
    'regularization_coefficients',
]


#: Ratio of specific heats of air [-].
GAMMA_AIR = 1.4
#: Gas constant of air [J/(kg K)].
R_AIR = 287.0
#: Supply air temperature [K].
T_SUPPLY_K = 300.0
#: Critical pressure ratio of eq (6) [-] (Sanville).
P_CRIT_SANVILLE = 0.2
#: Width of the regularized region of eq (6) near ``Pd/Pu = 1`` [-].
LIN_WIDTH = 0.01


def c1_constant(gamma: float, R: float) -> float:
    """Sanville's constant ``C1 = sqrt(gamma/R (2/(gamma+1))^((gamma+1)/(gamma-1)))`` (eq 6).

    Units [sqrt(K) s / m]; 0.040418 for air (gamma 1.4, R 287).

    Examples
    --------
    >>> round(c1_constant(1.4, 287.0), 6)
    0.040418
    """
    return math.sqrt(gamma / R * (2.0 / (gamma + 1.0)) ** ((gamma + 1.0) / (gamma - 1.0)))


def regularization_coefficients(pcr: np.ndarray | float, lin_width: np.ndarray | float
                                ) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients ``(a, c)`` of the regularized region ``phi = a z + c z^2``, ``z = 1 - r``.

    Chosen so that ``phi`` and its slope match eq (6) at ``r_lin = 1 - lin_width`` (a C1 joint):
    ``a = 2 phi_l / w - t_l``, ``c = (t_l w - phi_l) / w^2`` with ``w = lin_width``,
    ``phi_l = phi(r_lin)`` and ``t_l = -dphi/dr (r_lin) = s_l / ((1 - Pcr) sqrt(1 - s_l^2))``.
    ``a`` is the (finite) slope ``-dphi/dr`` at ``r = 1``: 23.7 at Pcr 0.2, width 0.01.
    """
    pcr = np.asarray(pcr, dtype=np.float64)
    w = np.asarray(lin_width, dtype=np.float64)
    s_l = (1.0 - w - pcr) / (1.0 - pcr)
    phi_l = np.sqrt(1.0 - s_l * s_l)
    t_l = s_l / ((1.0 - pcr) * phi_l)
    return 2.0 * phi_l / w - t_l, (t_l * w - phi_l) / (w * w)


def flow_ratio_factor(r: np.ndarray | float, pcr: np.ndarray | float,
                      lin_width: np.ndarray | float) -> np.ndarray:
    """Pressure-ratio factor ``phi(r)`` of eq (6), regularized near ``r = 1`` [-].

    ``phi = 1`` for ``r <= Pcr`` (choked), ``sqrt(1 - ((r - Pcr)/(1 - Pcr))^2)`` for
    ``Pcr < r < r_lin`` (subsonic, Sanville), and ``a z + c z^2`` with ``z = 1 - r`` for
    ``r_lin <= r <= 1``, ``r_lin = 1 - lin_width`` (see :func:`regularization_coefficients`);
    0 for ``r > 1``. The regularized piece joins the curve with equal value and slope at
    ``r_lin`` and reaches zero flow at ``r = 1`` with the finite slope ``a`` (the exact curve has
    an infinite slope there, which makes a fixed-step integrator chatter). It is monotone and
    nearly linear (``dphi/dz`` falls from ``a`` to the curve's slope across the region).

    Parameters
    ----------
    r : array_like
        Downstream over upstream pressure ``Pd / Pu`` [-], ``r >= 0``.
    pcr : array_like
        Critical pressure ratio [-].
    lin_width : array_like
        Width of the regularized region [-], ``0 < lin_width < 1 - pcr``.
    """
    r = np.asarray(r, dtype=np.float64)
    one_m = 1.0 - pcr
    r_lin = 1.0 - np.asarray(lin_width, dtype=np.float64)
    qa, qc = regularization_coefficients(pcr, lin_width)
    s = np.clip((r - pcr) / one_m, 0.0, 1.0)
    sub = np.sqrt(np.maximum(1.0 - s * s, 0.0))
    z = np.clip(1.0 - r, 0.0, None)
    reg = z * (qa + qc * z)
    return np.asarray(np.where(r <= pcr, 1.0, np.where(r < r_lin, sub, reg)))


def null_pressure(Ps: float, Patm: float, Pcr: float = P_CRIT_SANVILLE,
                  lin_width: float = LIN_WIDTH) -> float:
    """Null pressure of a symmetric critical-centre valve [Pa abs] (eq 6).

    The chamber pressure ``P0`` at which the mass flow per unit opening from supply into the
    chamber equals the flow from the chamber to atmosphere:
    ``Ps phi(P0/Ps) = P0 phi(Patm/P0)``.

    Parameters
    ----------
    Ps, Patm : float
        Supply and atmospheric pressure [Pa abs], ``Patm < Ps``.
    Pcr : float
        Critical pressure ratio [-] (Sanville: 0.2).
    lin_width : float
        Width of the regularized region of eq (6) [-].

    Returns
    -------
    float
        ``P0`` [Pa abs], strictly between ``Patm`` and ``Ps``.

    Examples
    --------
    >>> round(null_pressure(5.0e5, 101325.0) / 1e5, 4)
    3.7023
    """
    from scipy.optimize import brentq

    if not (0.0 < Patm < Ps) or not math.isfinite(Ps):
        raise PlantError(f'need 0 < Patm < Ps, got Patm={Patm!r}, Ps={Ps!r}')

    def balance(p: float) -> float:
        inflow = Ps * float(flow_ratio_factor(p / Ps, Pcr, lin_width))
        outflow = p * float(flow_ratio_factor(Patm / p, Pcr, lin_width))
        return inflow - outflow

    return float(brentq(balance, Patm, Ps, xtol=1e-9, rtol=1e-15))


def kf_for_flow_gain(cf: float, Ps: float, P0: float, T: float = T_SUPPLY_K,
                     gamma: float = GAMMA_AIR, R: float = R_AIR, Pcr: float = P_CRIT_SANVILLE,
                     lin_width: float = LIN_WIDTH) -> float:
    """Orifice gain Kf [m] that gives the flow gain ``cf`` [kg/(s m)] at the null (eqs 6-7).

    ``Cf = dm1/dxv = C1 Kf Ps phi(P0/Ps) / sqrt(T)`` at ``xv = 0+``, chamber at ``P0``.

    Examples
    --------
    >>> round(kf_for_flow_gain(13.6, 5.0e5, null_pressure(5.0e5, 101325.0)), 6)
    0.015809
    """
    phi = float(flow_ratio_factor(P0 / Ps, Pcr, lin_width))
    return cf * math.sqrt(T) / (c1_constant(gamma, R) * Ps * phi)
