"""Fixed-step integration of the plant with a zero-order hold of the valve voltage.

The valve voltage ``u`` and the disturbance ``fd`` are held constant over each control period
``dt`` (default 1 ms); the period is split into ``n`` classic RK4 substeps of ``h = dt / n``,
each followed by :func:`pneu_plant_sim.model.project` (end stops, pressure bounds, spool stroke).

Step size. The fastest dynamics of the model are

* the valve, ``1/tau_v <= 278 1/s`` (tau_v >= 3.6 ms),
* the mechanical and pneumatic-spring modes, < 300 rad/s even at the dead-volume floor,
* the pressure-flow eigenvalue ``|dP'/dP| = gamma R T |dm/dP| / V``. Near pressure ratio 1 the
  exact eq (6) has an infinite slope; with the regularized region of width ``lin_width = 0.01``
  the slope is bounded, and the worst case (spool fully open, chamber at the ``V_dead`` floor)
  is :func:`pneu_plant_sim.model.flow_stiffness_bound` = 2.63e4 1/s at nominal.

RK4 is stable on the negative real axis for ``lambda h <= 2.785``, and its amplification factor
stays positive there (no sign-alternating chatter). :func:`choose_substeps` takes the smallest
``n`` with ``h <= H_ACCURACY = 100 us`` (``tau_v,min / 36``, for accuracy) and
``lambda_max h <= LAMBDA_H = 2`` (amplification <= 1/3 on the stiffest mode). At nominal and at
every Table 1 corner this gives ``n = 14`` substeps per 1 ms period (``h = 71.4 us``); the test
suite shows the error against a 10x finer reference.

States have 5 columns, or 6 with the supply reservoir (``supply_volume > 0``; its pressure is
the sixth, :data:`pneu_plant_sim.model.PR`): :func:`pneu_plant_sim.model.state_size`. The
stepping functions return the states in the columns of the model of their parameters;
:func:`step_batch` and :func:`step_batch_numpy` refuse 5-column states of a batch with a
reservoir (its pressure would be lost between the periods).

Two implementations: a pure numpy batched path (:func:`step_batch_numpy`, the reference built
on :func:`pneu_plant_sim.model.rhs`) and the compiled path (:func:`step_batch`,
:class:`PlantStepper`, :func:`simulate` with ``fast=True``) on the kernels of
:mod:`pneu_plant_sim.kernels`, whose one right-hand side is tested against the reference; the
tests compare the paths too.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .disturbance import Disturbance
from .errors import PlantError
from .kernels import advance_one, simulate_kernel, step_batch_kernel
from .model import (
    N_STATE,
    N_STATE_SUPPLY,
    PR,
    as_state,
    flow_stiffness_bound,
    friction_mode,
    friction_stiffness_bound,
    initial_state,
    project,
    rhs,
    state_size,
    stick,
)
from .params import ParamArrays, PlantParams, stack

__all__ = [
    'DT_DEFAULT',
    'H_ACCURACY',
    'LAMBDA_H',
    'PlantStepper',
    'choose_substeps',
    'simulate',
    'step_batch',
    'step_batch_numpy',
]

#: Default control period [s].
DT_DEFAULT = 1.0e-3
#: Largest substep allowed for accuracy [s] (tau_v,min / 36).
H_ACCURACY = 1.0e-4
#: Largest ``lambda_max h`` allowed on the stiffest pressure mode [-].
LAMBDA_H = 2.0

ParamsInput = PlantParams | ParamArrays | Sequence[PlantParams]


def choose_substeps(params: PlantParams | ParamArrays, dt: float = DT_DEFAULT) -> int:
    """Smallest number of RK4 substeps per period that is accurate and stable.

    ``n = max(ceil(dt / H_ACCURACY), ceil(dt lambda_max / LAMBDA_H))`` with ``lambda_max`` from
    :func:`pneu_plant_sim.model.flow_stiffness_bound` (largest over a batch), or the Stribeck
    slope of :func:`pneu_plant_sim.model.friction_stiffness_bound` where that is larger.

    Examples
    --------
    >>> choose_substeps(PlantParams.nominal(), 1e-3)
    14
    """
    _check_dt(dt)
    lam = max(float(np.max(flow_stiffness_bound(params))),
              float(np.max(friction_stiffness_bound(params))))
    return max(1, math.ceil(dt / H_ACCURACY - 1e-9), math.ceil(dt * lam / LAMBDA_H - 1e-9))


def _check_dt(dt: float) -> None:
    if not isinstance(dt, (int, float)) or not math.isfinite(dt) or not 0.0 < dt <= 1.0:
        raise PlantError(f'dt = {dt!r} [s] must be a finite period in (0, 1]')


def _check_substeps(substeps: int) -> None:
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) \
            or not 1 <= substeps <= 100000:
        raise PlantError(f'substeps = {substeps!r} must be an integer in [1, 100000]')


def _as_batch(params: ParamsInput) -> ParamArrays:
    if isinstance(params, ParamArrays):
        return params
    if isinstance(params, PlantParams):
        return stack([params])
    try:
        return stack(list(params))
    except TypeError as err:
        raise PlantError(f'expected PlantParams, ParamArrays or a sequence, got {params!r}') \
            from err


class PlantStepper:
    """One plant trajectory advanced one control period at a time (the sim node's path).

    Parameters
    ----------
    params : PlantParams
    x0 : array_like, shape (5,) or (6,), optional
        Initial state (default :func:`pneu_plant_sim.model.initial_state`); a 5-column state
        of a plant with the supply reservoir has it charged to ``Ps``.
    dt : float
        Control period [s] (default 1 ms).
    substeps : int, optional
        RK4 substeps per period (default :func:`choose_substeps`).

    Examples
    --------
    >>> st = PlantStepper(PlantParams.nominal())
    >>> s = st.step(1.0)
    >>> st.t, s.shape
    (0.001, (5,))
    """

    def __init__(self, params: PlantParams, x0: np.ndarray | None = None,
                 dt: float = DT_DEFAULT, substeps: int | None = None) -> None:
        if not isinstance(params, PlantParams):
            raise PlantError(f'params must be PlantParams, got {params!r}')
        params.validate()
        _check_dt(dt)
        n = choose_substeps(params, dt) if substeps is None else substeps
        _check_substeps(n)
        self._params = params
        self._dt = float(dt)
        self._n = int(n)
        self._h = self._dt / self._n
        self._constants = stack(params).derived_t
        self._size = state_size(params)
        # the kernels' six states; the sixth, the reservoir pressure, is Ps with ideal supply
        self._s = np.empty(N_STATE_SUPPLY)
        self._t = 0.0
        self._steps = 0
        self.reset(x0)

    @property
    def params(self) -> PlantParams:
        """The parameter set."""
        return self._params

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self._dt

    @property
    def substeps(self) -> int:
        """RK4 substeps per control period."""
        return self._n

    @property
    def state(self) -> np.ndarray:
        """Copy of the current state: (5,), or (6,) with the supply reservoir."""
        return self._s[:self._size].copy()

    @property
    def supply_pressure(self) -> float:
        """Pressure at the valve's supply port [Pa abs]: the reservoir pressure, or ``Ps``."""
        return float(self._s[PR])

    @property
    def t(self) -> float:
        """Simulated time [s] since the last reset (steps * dt)."""
        return self._steps * self._dt + self._t

    def reset(self, x0: np.ndarray | None = None, t: float = 0.0) -> np.ndarray:
        """Set the state (default: at rest at ``x_init``, chambers at P0, a reservoir charged
        to ``Ps``) and time [s]; ``x0`` may have 5 or 6 columns (:func:`~pneu_plant_sim.
        model.as_state`). Returns the state (:attr:`state`)."""
        if x0 is None:
            s = initial_state(self._params)
        else:
            s = np.asarray(x0, dtype=np.float64)
            if s.shape not in ((N_STATE,), (N_STATE_SUPPLY,)) or not np.all(np.isfinite(s)):
                raise PlantError(f'x0 must be 5 finite numbers, got {x0!r} (6 with the supply '
                                 'reservoir)')
            s = project(as_state(s, self._params), self._params)
        if not isinstance(t, (int, float)) or not math.isfinite(t):
            raise PlantError(f't = {t!r} [s] must be finite')
        self._s[:N_STATE] = s[:N_STATE]
        self._s[PR] = s[PR] if s.shape[0] == N_STATE_SUPPLY else self._params.Ps
        self._t = float(t)
        self._steps = 0
        return self.state

    def step(self, u_volts: float, fd_newtons: float = 0.0) -> np.ndarray:
        """Advance one control period with ``u_volts`` [V] and ``fd_newtons`` [N] held.

        Returns
        -------
        ndarray, shape (5,) or (6,)
            The state at the end of the period (a copy, :attr:`state`).
        """
        u = float(u_volts)
        fd = float(fd_newtons)
        if not (math.isfinite(u) and math.isfinite(fd)):
            raise PlantError(f'inputs must be finite, got u={u_volts!r}, fd={fd_newtons!r}')
        advance_one(self._s, u, fd, self._constants, self._h, self._n)
        self._steps += 1
        return self._s[:self._size].copy()


def step_batch(x: np.ndarray, u: np.ndarray, fd: np.ndarray, params: ParamArrays,
               dt: float = DT_DEFAULT, substeps: int = 10,
               out: np.ndarray | None = None) -> np.ndarray:
    """Advance B trajectories by one control period (numba; the tuner's closed-loop path).

    No argument checks beyond what numba enforces (hot path) but one: ``x`` float64
    C-contiguous (B, 5), or (B, 6) with the supply reservoir (required when ``params`` has
    one), ``u`` and ``fd`` float64 (B,), ``params`` a :class:`ParamArrays` of size B, finite
    inputs. Choose ``substeps`` once with :func:`choose_substeps`.

    Parameters
    ----------
    x : ndarray (B, 5) or (B, 6)
        States at the start of the period.
    u : ndarray (B,)
        Valve voltages [V] held over the period (saturated to +-u_max).
    fd : ndarray (B,)
        Disturbance forces [N] held over the period.
    params : ParamArrays
    dt : float
        Control period [s].
    substeps : int
        RK4 substeps per period.
    out : ndarray, shape of ``x``, optional
        Output buffer; may be ``x`` itself (in-place update).

    Returns
    -------
    ndarray, shape of ``x``
        ``out``.

    Raises
    ------
    PlantError
        5-column states of a batch with a supply reservoir.
    """
    if params.supply and x.shape[1] != N_STATE_SUPPLY:
        raise PlantError(f'states of shape {x.shape!r}: a batch with a supply reservoir '
                         '(supply_volume > 0) needs 6 columns (model.as_state)')
    if out is None:
        out = np.empty_like(x)
    step_batch_kernel(x, u, fd, params.derived_t, dt / substeps, substeps, out)
    return out


def step_batch_numpy(x: np.ndarray, u: np.ndarray | float, fd: np.ndarray | float,
                     params: ParamArrays | PlantParams, dt: float = DT_DEFAULT,
                     substeps: int = 10) -> np.ndarray:
    """Reference numpy path of :func:`step_batch` (RK4 on :func:`pneu_plant_sim.model.rhs`,
    each substep followed by :func:`~pneu_plant_sim.model.project`; with friction the mode of
    :func:`~pneu_plant_sim.model.friction_mode` at the substep's start is held over it and
    :func:`~pneu_plant_sim.model.stick` follows the projection)."""
    _check_dt(dt)
    _check_substeps(substeps)
    s = np.asarray(x, dtype=np.float64)
    if params.supply and s.shape[-1] != N_STATE_SUPPLY:
        raise PlantError(f'states of shape {s.shape!r}: a batch with a supply reservoir '
                         '(supply_volume > 0) needs 6 columns (model.as_state)')
    h = dt / substeps
    u_arr = np.nan_to_num(np.asarray(u, dtype=np.float64))
    fd_arr = np.nan_to_num(np.asarray(fd, dtype=np.float64))
    friction = bool(np.any(np.asarray(params.Fs) > 0.0))
    for _ in range(substeps):
        d = friction_mode(s, fd_arr, params) if friction else None
        k1 = rhs(0.0, s, u_arr, params, fd_arr, d)
        k2 = rhs(0.0, s + 0.5 * h * k1, u_arr, params, fd_arr, d)
        k3 = rhs(0.0, s + 0.5 * h * k2, u_arr, params, fd_arr, d)
        k4 = rhs(0.0, s + h * k3, u_arr, params, fd_arr, d)
        s = project(s + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4), params)
        if d is not None:
            s = stick(s, d, fd_arr, params)
    return s


def simulate(params_or_batch: ParamsInput, u: np.ndarray | float, dt: float = DT_DEFAULT,
             t_end: float | None = None, x0: np.ndarray | None = None,
             disturbance: Disturbance | None = None, fast: bool = True,
             substeps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Open-loop simulation with the voltage held over each control period.

    Parameters
    ----------
    params_or_batch : PlantParams, ParamArrays or sequence of PlantParams
        One set (single run) or B sets (batch).
    u : float or ndarray, shape (N,) or (B, N)
        Voltage per control period [V]; a scalar needs ``t_end``.
    dt : float
        Control period [s].
    t_end : float, optional
        Duration [s]; ``N = round(t_end / dt)`` periods (``u`` must then have at least N).
    x0 : ndarray, shape (5,) or (B, 5), or 6 columns, optional
        Initial state(s) (default: :func:`pneu_plant_sim.model.initial_state`); converted to
        the columns of the model (:func:`pneu_plant_sim.model.as_state`).
    disturbance : Disturbance, optional
        Step force, sampled at the start of each period.
    fast : bool
        numba path (default) or the numpy reference.
    substeps : int, optional
        Default :func:`choose_substeps`.

    Returns
    -------
    t : ndarray (N + 1,)
        Times [s].
    X : ndarray (N + 1, C), or (B, N + 1, C) for a batch
        States at the period boundaries; C = 5, or 6 if a set has the supply reservoir
        (:func:`pneu_plant_sim.model.state_size`).
    """
    _check_dt(dt)
    single = isinstance(params_or_batch, PlantParams)
    batch = _as_batch(params_or_batch)
    nb = len(batch)
    u_arr = np.asarray(u, dtype=np.float64)
    if t_end is not None:
        if not isinstance(t_end, (int, float)) or not math.isfinite(t_end) or t_end <= 0.0:
            raise PlantError(f't_end = {t_end!r} [s] must be positive and finite')
        n_per = int(round(t_end / dt))
    elif u_arr.ndim == 0:
        raise PlantError(f'a scalar u = {u!r} needs t_end')
    else:
        n_per = u_arr.shape[-1]
    if u_arr.ndim == 0:
        u_arr = np.full((nb, n_per), float(u_arr))
    elif u_arr.ndim == 1:
        u_arr = np.broadcast_to(u_arr, (nb, u_arr.shape[0]))
    elif u_arr.ndim != 2 or u_arr.shape[0] != nb:
        raise PlantError(f'u must have shape (N,) or ({nb}, N), got {u_arr.shape!r}')
    if u_arr.shape[1] < n_per:
        raise PlantError(f'u has {u_arr.shape[1]!r} periods, t_end needs {n_per!r}')
    u_arr = np.ascontiguousarray(u_arr[:, :n_per])
    if not np.all(np.isfinite(u_arr)):
        raise PlantError('u contains non-finite voltages')
    t = np.arange(n_per + 1) * dt
    fd_row = np.zeros(n_per) if disturbance is None else disturbance.force_at(t[:-1])
    fd_arr = np.ascontiguousarray(np.broadcast_to(fd_row, (nb, n_per)))
    if x0 is None:
        s0 = initial_state(batch)
    else:
        s0 = np.asarray(x0, dtype=np.float64)
        cols = s0.shape[-1:]
        if cols not in ((N_STATE,), (N_STATE_SUPPLY,)) or s0.shape not in (cols, (nb,) + cols) \
                or not np.all(np.isfinite(s0)):
            raise PlantError(f'x0 must have shape (5,) or ({nb}, 5) (6 columns with the '
                             f'supply reservoir), finite, got {s0.shape!r}')
        s0 = project(as_state(np.broadcast_to(s0, (nb,) + cols), batch), batch)
    s0 = np.ascontiguousarray(s0, dtype=np.float64)
    n_cols = s0.shape[1]
    n = choose_substeps(batch, dt) if substeps is None else substeps
    _check_substeps(n)
    if fast:
        out = np.empty((nb, n_per + 1, n_cols))
        # writable C-contiguous copies: one numba specialization (and one cache entry) only
        u_t = np.array(u_arr.T, dtype=np.float64, order='C', copy=True)
        fd_t = np.array(fd_arr.T, dtype=np.float64, order='C', copy=True)
        simulate_kernel(np.array(s0, order='C', copy=True), u_t, fd_t, batch.derived_t, dt / n,
                        int(n), out)
    else:
        out = np.empty((nb, n_per + 1, n_cols))
        out[:, 0] = s0
        s = s0
        for i in range(n_per):
            s = step_batch_numpy(s, u_arr[:, i], fd_arr[:, i], batch, dt, n)
            out[:, i + 1] = s
    return t, (out[0] if single else out)
