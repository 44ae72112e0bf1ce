"""Per-parameter-set constants of the compiled kernels (:mod:`pneu_plant_sim.kernels`).

The kernels do not read :class:`~pneu_plant_sim.params.PlantParams` fields; they read one
column of a table of constants derived from them once (reciprocals, products, the
regularization coefficients of eq 6). The row of each constant is named by a ``K_*`` index of
this module; :func:`kernel_constants` builds the table. The rows are in the order in which the
kernels unpack them.

The table is built from plain field values (a mapping ``name -> value or array``), so that the
records module (:class:`~pneu_plant_sim.params.ParamArrays` keeps the table of its sets) and
the model (:func:`~pneu_plant_sim.model.flow_stiffness_bound`) both use it without importing
each other.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .flow import regularization_coefficients

__all__ = ['N_CONSTANTS', 'kernel_constants']

#: End stop ``x_stop`` [m].
K_X_STOP = 0
#: Piston area ``A`` [m^2].
K_AREA = 1
#: Viscous damping ``b`` [N s/m].
K_DAMPING = 2
#: ``1 / M`` [1/kg].
K_INV_MASS = 3
#: Chamber volume floor ``V_dead`` [m^3].
K_V_DEAD = 4
#: Chamber volumes at mid stroke ``V10``, ``V20`` [m^3].
K_V10 = 5
K_V20 = 6
#: Spool stroke ``kv u_max`` [m].
K_XV_MAX = 7
#: Leakage opening of every metering edge ``x_leak`` [m].
K_X_LEAK = 8
#: Supply and atmospheric pressure ``Ps``, ``Patm`` [Pa abs].
K_P_SUPPLY = 9
K_P_ATM = 10
#: Critical pressure ratio ``Pcr`` [-].
K_P_CRIT = 11
#: ``1 / (1 - Pcr)`` [-] (the span of the subsonic branch of eq 6).
K_INV_SUBSONIC_SPAN = 12
#: Start of the regularized region of eq (6), ``r_lin = 1 - lin_width`` [-].
K_R_LIN = 13
#: Coefficients ``a``, ``c`` of the regularized region ``phi = a z + c z^2`` [-].
K_REG_SLOPE = 14
K_REG_CURVATURE = 15
#: Orifice coefficient ``C1 Kf / sqrt(T)`` of eq (6) [s/m].
K_FLOW_COEFF = 16
#: ``gamma R T`` [m^2/s^2] and ``alpha gamma`` [-] of eqs (3)-(4).
K_GAMMA_R_T = 17
K_ALPHA_GAMMA = 18
#: Spool position gain ``kv`` [m/V] and ``1 / tau_v`` [1/s] of eq (5).
K_SPOOL_GAIN = 19
K_INV_TAU_V = 20
#: Valve input limit ``u_max`` [V].
K_U_MAX = 21
#: Optional friction (eq 2): Coulomb force ``Fc`` [N], Stribeck drop ``Fs - Fc`` [N], static
#: force ``Fs`` [N] (0: friction off), ``1 / v_stribeck`` [s/m], stick band ``v_stick`` [m/s].
K_COULOMB = 22
K_STRIBECK_DROP = 23
K_STATIC = 24
K_INV_V_STRIBECK = 25
K_V_STICK = 26
#: Optional valve effects (eq 6): spool overlap ``x_overlap`` [m], opening factor of the
#: retracting edges ``flow_gain_ratio`` [-], laminar leak conductance of every metering edge
#: ``q_leak / (Ps - Patm)`` [kg/(s Pa)].
K_X_OVERLAP = 27
K_RETRACT_GAIN = 28
K_LEAK_CONDUCTANCE = 29
#: Optional supply reservoir: ``1 / supply_volume`` [1/m^3] (0: ideal supply) and the line
#: conductance ``supply_conductance`` [kg/(s Pa)] from the source at ``Ps``.
K_INV_SUPPLY_VOLUME = 30
K_SUPPLY_CONDUCTANCE = 31
#: 1.0 if any optional effect is on (friction, a valve effect or the supply reservoir), else
#: 0.0: the kernels take the paper's plain path for a batch without effects.
K_EFFECTS = 32
#: Number of rows.
N_CONSTANTS = 33


def kernel_constants(fields: Mapping[str, object]) -> np.ndarray:
    """Table of the kernels' constants, shape (B, N_CONSTANTS), one row per parameter set.

    Parameters
    ----------
    fields : mapping
        Every :class:`~pneu_plant_sim.params.PlantParams` field name with a value or an array
        of shape (B,) (SI units); scalars broadcast.

    Returns
    -------
    ndarray, shape (B, N_CONSTANTS)
        Column ``K_*`` holds the constant named by that index (B = 1 for scalar fields).
    """
    gamma = np.atleast_1d(np.asarray(fields['gamma'], dtype=np.float64))
    n = gamma.shape[0]

    def col(name: str) -> np.ndarray:
        return np.broadcast_to(np.asarray(fields[name], dtype=np.float64), (n,))

    c1 = np.sqrt(gamma / col('R')
                 * (2.0 / (gamma + 1.0)) ** ((gamma + 1.0) / (gamma - 1.0)))
    pcr = col('Pcr')
    lw = col('lin_width')
    reg_slope, reg_curvature = regularization_coefficients(pcr, lw)
    k = np.empty((n, N_CONSTANTS))
    k[:, K_X_STOP] = col('x_stop')
    k[:, K_AREA] = col('A')
    k[:, K_DAMPING] = col('b')
    k[:, K_INV_MASS] = 1.0 / col('M')
    k[:, K_V_DEAD] = col('V_dead')
    k[:, K_V10] = col('V10')
    k[:, K_V20] = col('V20')
    k[:, K_XV_MAX] = col('kv') * col('u_max')
    k[:, K_X_LEAK] = col('x_leak')
    k[:, K_P_SUPPLY] = col('Ps')
    k[:, K_P_ATM] = col('Patm')
    k[:, K_P_CRIT] = pcr
    k[:, K_INV_SUBSONIC_SPAN] = 1.0 / (1.0 - pcr)
    k[:, K_R_LIN] = 1.0 - lw
    k[:, K_REG_SLOPE] = reg_slope
    k[:, K_REG_CURVATURE] = reg_curvature
    k[:, K_FLOW_COEFF] = c1 * col('Kf') / np.sqrt(col('T'))
    k[:, K_GAMMA_R_T] = gamma * col('R') * col('T')
    k[:, K_ALPHA_GAMMA] = col('alpha') * gamma
    k[:, K_SPOOL_GAIN] = col('kv')
    k[:, K_INV_TAU_V] = 1.0 / col('tau_v')
    k[:, K_U_MAX] = col('u_max')
    fc = col('Fc')
    fs = col('Fs')
    k[:, K_COULOMB] = fc
    k[:, K_STRIBECK_DROP] = fs - fc
    k[:, K_STATIC] = fs
    k[:, K_INV_V_STRIBECK] = 1.0 / col('v_stribeck')
    k[:, K_V_STICK] = col('v_stick')
    k[:, K_X_OVERLAP] = col('x_overlap')
    k[:, K_RETRACT_GAIN] = col('flow_gain_ratio')
    k[:, K_LEAK_CONDUCTANCE] = col('q_leak') / (col('Ps') - col('Patm'))
    vs = col('supply_volume')
    k[:, K_INV_SUPPLY_VOLUME] = np.divide(1.0, vs, out=np.zeros(n), where=vs > 0.0)
    k[:, K_SUPPLY_CONDUCTANCE] = col('supply_conductance')
    k[:, K_EFFECTS] = ((fs > 0.0) | (col('x_overlap') > 0.0) | (col('q_leak') > 0.0)
                       | (col('flow_gain_ratio') != 1.0) | (vs > 0.0)).astype(np.float64)
    return np.ascontiguousarray(k)
