"""Control surfaces for plots: the output over an ``e x de`` grid."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..errors import FuzzyError
from ..fuzzy.rules import IT2FLS
from .config import ControllerConfig, fls_from_config

__all__ = ['control_surface']


def control_surface(fls_or_config: IT2FLS | ControllerConfig, e_grid: npt.ArrayLike,
                    de_grid: npt.ArrayLike) -> np.ndarray:
    """Output over the grid ``e_grid x de_grid`` (``indexing='ij'``), shape (len(e), len(de)).

    Parameters
    ----------
    fls_or_config : IT2FLS or ControllerConfig
        An :class:`~it2flc_controller.fuzzy.rules.IT2FLS`: the grids are its inputs
        ``x1, x2`` [universe units] and the result is the crisp output
        ``(z_l + z_r) / 2`` [-] (eq 19, no clipping).
        A :class:`~.config.ControllerConfig`: the grids are the error ``e`` [m] and error
        rate ``de`` [m/s] and the result is the static command [V]:
        ``clip(Ka (z_l + z_r)/2, u_min, u_max)`` with the inputs scaled and clipped to the
        universe (for ``'pid'`` the PD part ``Ka (Kp e + Kd de)``): the static PD part of
        every type, without the integral term ``w`` (``ki``) and the pressure term.
    e_grid, de_grid : array_like, 1-D

    Returns
    -------
    ndarray, shape (len(e_grid), len(de_grid))
    """
    e = np.asarray(e_grid, dtype=float)
    de = np.asarray(de_grid, dtype=float)
    if e.ndim != 1 or de.ndim != 1:
        msg = f'grids must be 1-D, got shapes {e.shape!r} and {de.shape!r}'
        raise FuzzyError(msg)
    ee, dd = np.meshgrid(e, de, indexing='ij')
    if isinstance(fls_or_config, IT2FLS):
        return np.asarray(fls_or_config.output(ee, dd), dtype=float)
    if isinstance(fls_or_config, ControllerConfig):
        c = fls_or_config
        if c.controller_type == 'pid':
            u = c.ka * (c.kp * ee + c.kd * dd)
        else:
            x1 = np.clip(c.kp * ee, c.universe_min, c.universe_max)
            x2 = np.clip(c.kd * dd, c.universe_min, c.universe_max)
            u = c.ka * np.asarray(fls_from_config(c).output(x1, x2))
        surface: np.ndarray = np.clip(u, c.u_min, c.u_max)
        return surface
    msg = f'fls_or_config={fls_or_config!r} is neither an IT2FLS nor a ControllerConfig'
    raise FuzzyError(msg)
