"""The closed loop of controller and plant without ROS: batched for the tuner, scalar for checks.

One control period of ``dt_s`` (1 ms by default) does what the ROS graph does
(doc/ros.md, section 'Real time and lockstep'):

1. the plant state ``x_k`` is sampled at ``t_k = k dt_s`` (the ``state`` message; a
   :class:`~pneu_plant_sim.integrate.SensorModel` may add noise and quantization),
2. the controller computes the command ``u_k`` from that sample and the setpoint ``r(t_k)``
   (``Controller.step(t_k, r_k, y_k, p1_k, p2_k)``),
3. the plant integrates over ``[t_k, t_k + dt_s)`` with ``u_k`` held (zero-order hold) and the
   disturbance force sampled at ``t_k``.

A run over ``t_end_s`` has ``N = round(t_end_s / dt_s)`` periods and ``N + 1`` samples
``t_0 .. t_N``; the command at ``t_N`` is computed (and recorded) but not applied, so every
sample carries the command computed from it, as a recorded bag does.

``command_delay_steps = d`` (default 0) adds a transport delay of ``d`` periods between the
controller and the valve (a slow network or driver): the command held over period ``k`` is the
one computed at ``t_{k-d}``, and 0 V (centred spool) over the first ``d`` periods. The recorded
``command_v`` stays the computed command, so the applied one is ``command_v[k - d]``.

Batch members are (controller config, plant parameter set) pairs; :func:`pair_members` flattens
a population times a set of plants (e.g. the 32 Table 1 corners) into one batch, member
``i * P + j`` = config ``i`` on plant ``j``. Per period there is one
:func:`~pneu_plant_sim.integrate.step_batch` call for the whole batch and one controller call:

:meth:`it2flc_controller.controller.BatchController.step`, the controller package's own
batched path; ``engine`` selects its engine (``BatchController(configs, engine=...)``):

* ``engine='fast'`` (``'auto'`` when numba is available): the controller package's compiled
  kernel (:mod:`it2flc_controller.fast`), about 9 us per call for 20 members;
* ``engine='reference'``: its numpy path, about 160 us per call for 20 members (numpy call
  overhead); equal to the fast one to rounding (tested in both packages).

The controller equations live only in the controller package; this module adds the plant
(about 11 us per :func:`~pneu_plant_sim.integrate.step_batch` call for 20 members) and the
recording into preallocated ``(N + 1, B)`` arrays (``record='full'``: one ``(N + 1, B, 5)``
array of the states, split into fields at the end).

Setpoints are :class:`Profile` records relative to each member's initial position
(``r(t) = x_0 + offset(t)``), so one profile serves every Table 1 corner, whose operating
positions ``x_init`` differ.

:func:`simulate_scalar` is the single-trajectory loop with the scalar
:class:`~it2flc_controller.controller.Controller` and
:class:`~pneu_plant_sim.integrate.PlantStepper`, i.e. what the ROS nodes compute in lockstep; the
tests check that both batched engines agree with it.

This module is longer than 400 lines: one concept (the closed loop), two engines that the tests
compare sample for sample, kept side by side so that they stay alike.

Length: about 550 lines, 55 of them the description above; the batched and the scalar loop stay
together because the scalar one is the reference the batched one is tested against, period by
period.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError
from ca_tuner.records import Trace
from ca_tuner.scoring.profile import Profile
from it2flc_controller import BatchController, Controller, ControllerConfig
from it2flc_controller.errors import FuzzyError
from pneu_plant_sim.disturbance import Disturbance
from pneu_plant_sim.errors import PlantError
from pneu_plant_sim.integrate import PlantStepper, choose_substeps, step_batch
from pneu_plant_sim.model import N_STATE, P1, P2, XV, V, X, as_state, initial_state, project
from pneu_plant_sim.params import ParamArrays, PlantParams, stack
from pneu_plant_sim.sensor import SensorModel

__all__ = [
    'ClosedLoopResult',
    'pair_members',
    'simulate_closed_loop',
    'simulate_scalar',
]

Array = NDArray[np.float64]
PlantsInput = PlantParams | ParamArrays | Sequence[PlantParams]
ControllersInput = ControllerConfig | Sequence[ControllerConfig] | BatchController
Engine = Literal['auto', 'fast', 'reference']

# ------------------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class ClosedLoopResult:
    """Batched closed-loop run: samples ``(N + 1, B)`` at ``t_k = k dt_s``.

    Attributes
    ----------
    t_s : ndarray (N + 1,)
        Sample times [s].
    setpoint_m : ndarray (N + 1, B)
        Setpoint r at each sample [m].
    position_m, velocity_m_s, pressure_1_pa, pressure_2_pa, spool_m : ndarray (N + 1, B)
        True plant state at each sample [m], [m/s], [Pa abs], [Pa abs], [m]; the last four are
        None unless ``record='full'``.
    measured_m : ndarray (N + 1, B)
        Position the controller saw [m] (``position_m`` itself without a sensor model).
    command_v : ndarray (N + 1, B)
        Valve command computed from each sample [V] (applied over the following period).
    saturated : ndarray (N + 1, B) of bool
        The controller clipped the command.
    hit_stop : ndarray (B,) of bool
        The piston reached an end stop at some sample.
    initial_position_m : ndarray (B,)
        ``x_0`` of each member [m].
    dt_s : float
        Control period [s].
    u_limits : ndarray (B, 2)
        ``(u_min, u_max)`` of each member's controller [V].
    """

    t_s: Array
    setpoint_m: Array
    position_m: Array
    measured_m: Array
    command_v: Array
    saturated: NDArray[np.bool_]
    hit_stop: NDArray[np.bool_]
    initial_position_m: Array
    dt_s: float
    u_limits: Array
    velocity_m_s: Array | None = None
    pressure_1_pa: Array | None = None
    pressure_2_pa: Array | None = None
    spool_m: Array | None = None

    @property
    def n_members(self) -> int:
        """Batch size B."""
        return int(self.position_m.shape[1])

    def trace(self, i: int) -> Trace:
        """Member ``i`` as a :class:`~ca_tuner.records.Trace` (measured position, as a bag)."""
        def col(a: Array | None) -> Array:
            return np.empty(0) if a is None else np.ascontiguousarray(a[:, i])

        return Trace(t_s=self.t_s.copy(), setpoint_m=col(self.setpoint_m),
                     position_m=col(self.measured_m), command_v=col(self.command_v),
                     velocity_m_s=col(self.velocity_m_s), pressure_1_pa=col(self.pressure_1_pa),
                     pressure_2_pa=col(self.pressure_2_pa),
                     saturated=np.ascontiguousarray(self.saturated[:, i]))

    def traces(self) -> list[Trace]:
        """Every member as a :class:`~ca_tuner.records.Trace`."""
        return [self.trace(i) for i in range(self.n_members)]


# ------------------------------------------------------------------------------- helpers
def pair_members(configs: Sequence[ControllerConfig], plants: Sequence[PlantParams]
                 ) -> tuple[list[ControllerConfig], list[PlantParams]]:
    """Flatten configs x plants into one batch: member ``i * P + j`` = config i on plant j.

    Parameters
    ----------
    configs : sequence of ControllerConfig, length C
    plants : sequence of PlantParams, length P

    Returns
    -------
    (list of ControllerConfig, list of PlantParams), both of length C * P
    """
    configs = list(configs)
    plants = list(plants)
    if not configs or not plants:
        msg = f'need at least one config and one plant, got {len(configs)} and {len(plants)}'
        raise TunerError(msg)
    return ([c for c in configs for _ in plants], [p for _ in configs for p in plants])


def _as_params(params: PlantsInput, n: int | None) -> ParamArrays:
    """``params`` as ParamArrays (a single set repeated ``n`` times if ``n`` is given)."""
    try:
        if isinstance(params, ParamArrays):
            return params
        if isinstance(params, PlantParams):
            return stack([params] * (1 if n is None else n))
        return stack(list(params))
    except (PlantError, TypeError) as err:
        msg = f'params must be PlantParams, a sequence of them or ParamArrays: {err}'
        raise TunerError(msg) from err


def _initial_states(batch: ParamArrays, initial_position: ArrayLike | None,
                    x0: ArrayLike | None) -> Array:
    b = len(batch)
    try:
        if x0 is not None:
            s = np.asarray(x0, dtype=np.float64)
            if s.shape not in ((N_STATE,), (b, N_STATE)) or not np.all(np.isfinite(s)):
                msg = f'x0 must have shape (5,) or ({b}, 5) and be finite, got {s.shape!r}'
                raise TunerError(msg)
            if np.any(np.abs(np.broadcast_to(s, (b, N_STATE))[:, X]) > batch.x_stop):
                msg = 'x0 puts a piston beyond its end stops'
                raise TunerError(msg)
            s = project(as_state(np.array(np.broadcast_to(s, (b, N_STATE))), batch), batch)
            return np.ascontiguousarray(s, dtype=np.float64)
        pos = None if initial_position is None else np.broadcast_to(
            np.asarray(initial_position, dtype=np.float64), (b,))
        return np.ascontiguousarray(initial_state(batch, pos))
    except PlantError as err:
        raise TunerError(*err.args) from err


def _member_forces(disturbance: Disturbance | Sequence[Disturbance] | None, t: Array,
                   b: int) -> Array | None:
    """The forces ``(N + 1, B)`` [N] of one disturbance per member; None for a single one."""
    if disturbance is None or isinstance(disturbance, Disturbance):
        return None
    items = list(disturbance)
    if len(items) != b or not all(isinstance(d, Disturbance) for d in items):
        msg = (f'disturbance must be a Disturbance or a sequence of {b} Disturbance records '
               f'(one per member), got {len(items)} items')
        raise TunerError(msg)
    return np.ascontiguousarray(np.column_stack([d.force_at(t) for d in items]))


def _group_streams(rng: object, b: int) -> list[np.random.Generator] | None:
    """The generators of a grouped ``rng`` (a sequence of them), checked; None otherwise."""
    if rng is None or isinstance(rng, (np.random.Generator, int, np.integer)):
        return None
    items = list(rng) if isinstance(rng, Sequence) else None
    if not items or not all(isinstance(g, np.random.Generator) for g in items) \
            or b % len(items) != 0:
        msg = (f'rng must be a Generator, an int, None or a sequence of Generators whose '
               f'count divides the {b} members, got {rng!r}')
        raise TunerError(msg)
    return items


def _group_normals(groups: list[np.random.Generator], n: int, b: int) -> Array:
    """Standard normals ``(n, B, 5)`` of ``n`` samples: group ``g`` from ``groups[g]``."""
    m = b // len(groups)
    out = np.empty((n, b, N_STATE))
    for g, gen in enumerate(groups):
        out[:, g * m:(g + 1) * m, :] = gen.standard_normal((n, m, N_STATE))
    return out


def _check_delay(command_delay_steps: int) -> int:
    d = command_delay_steps
    if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 0:
        msg = f'command_delay_steps={d!r} must be an integer >= 0 [periods]'
        raise TunerError(msg)
    return int(d)


def _check_time(t_end_s: float, dt_s: float) -> int:
    for name, v in (('t_end_s', t_end_s), ('dt_s', dt_s)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) \
                or not math.isfinite(v) or v <= 0.0:
            msg = f'{name}={v!r} [s] must be a positive finite number'
            raise TunerError(msg)
    if dt_s > 1.0:
        msg = f'dt_s={dt_s!r} [s] must be at most 1 s'
        raise TunerError(msg)
    n = int(round(t_end_s / dt_s))
    if n < 1:
        msg = f't_end_s={t_end_s!r} [s] is shorter than one period dt_s={dt_s!r}'
        raise TunerError(msg)
    return n


# ------------------------------------------------------------------------------ batched
def simulate_closed_loop(
    controllers: ControllersInput,
    params: PlantsInput,
    profile: Profile,
    t_end_s: float,
    dt_s: float = 1.0e-3,
    *,
    disturbance: Disturbance | Sequence[Disturbance] | None = None,
    initial_position: ArrayLike | None = None,
    x0: ArrayLike | None = None,
    sensor: SensorModel | None = None,
    rng: np.random.Generator | int | None | Sequence[np.random.Generator] = None,
    substeps: int | None = None,
    engine: Engine = 'auto',
    record: Literal['minimal', 'full'] = 'full',
    command_delay_steps: int = 0,
) -> ClosedLoopResult:
    """Run B closed loops (controller member b on plant set b) in one batch.

    Parameters
    ----------
    controllers : ControllerConfig, sequence of ControllerConfig or BatchController
        One config per member (or one shared by all plant sets). A :class:`BatchController`
        is reset and stepped as is, with its own engine (``engine`` must then be ``'auto'``).
    params : PlantParams, sequence of PlantParams or ParamArrays
        One plant parameter set per member (or one shared by all controllers).
    profile : Profile
        Setpoint relative to each member's initial position.
    t_end_s : float
        Duration [s]; ``N = round(t_end_s / dt_s)`` periods, ``N + 1`` samples.
    dt_s : float
        Control period [s] (the ROS loop's 1 ms by default).
    disturbance : Disturbance or sequence of Disturbance (B,), optional
        Step force [N] on every member, or one per member, sampled at the start of each
        period.
    initial_position : float or array_like (B,), optional
        Initial piston position(s) [m] at rest, chambers at P0; default each set's
        ``x_init``.
    x0 : array_like (5,) or (B, 5), optional
        Full initial state(s) instead (overrides ``initial_position``).
    sensor : SensorModel, optional
        Measurement model applied to the sampled state before the controller sees it.
    rng : numpy.random.Generator, int, None or sequence of numpy.random.Generator
        Noise source of the sensor model. A sequence of ``G`` generators (``G`` dividing B)
        gives each group of ``m = B / G`` consecutive members a stream of its own: the
        noise of members ``g m .. (g + 1) m - 1`` is drawn from generator ``g``, ``(m, 5)``
        standard normals per sample in member order (drawn ahead in blocks of samples, the
        same numbers), so a member's noise depends on its group's generator only, not on the
        batch it runs in (:mod:`ca_tuner.scoring.noise`: one generator per candidate).
    substeps : int, optional
        RK4 substeps per period (default :func:`~pneu_plant_sim.integrate.choose_substeps`).
    engine : {'auto', 'fast', 'reference'}
        Engine of the :class:`BatchController` built from the configs (module docstring);
        ``'auto'`` is ``'fast'`` when numba is available, else ``'reference'``.
    record : {'minimal', 'full'}
        ``'minimal'`` skips velocity, pressures and spool (less memory for large batches).
    command_delay_steps : int
        Transport delay ``d`` [periods] from controller to valve (module docstring): the
        command applied over period ``k`` is the one computed at ``t_{k-d}``; 0 V before.

    Returns
    -------
    ClosedLoopResult

    Raises
    ------
    TunerError
        Bad arguments (sizes, times, positions).
    """
    if not isinstance(profile, Profile):
        msg = f'profile must be a Profile, got {profile!r}'
        raise TunerError(msg)
    n_per = _check_time(t_end_s, dt_s)
    delay = _check_delay(command_delay_steps)
    if engine not in ('auto', 'fast', 'reference'):
        msg = f'engine={engine!r} is not one of auto, fast, reference'
        raise TunerError(msg)
    if record not in ('minimal', 'full'):
        msg = f'record={record!r} is not one of minimal, full'
        raise TunerError(msg)
    batch_ctrl: BatchController | None = None
    if isinstance(controllers, BatchController):
        if engine != 'auto':
            msg = (f'engine={engine} takes configs; a BatchController runs with its own '
                   f'engine ({controllers.engine!r}): pass engine=auto')
            raise TunerError(msg)
        batch_ctrl = controllers
        configs: list[ControllerConfig] = list(controllers.configs)
    elif isinstance(controllers, ControllerConfig):
        configs = [controllers]
    else:
        configs = list(controllers)
        if not configs or not all(isinstance(c, ControllerConfig) for c in configs):
            msg = f'controllers must be ControllerConfig records, got {controllers!r}'
            raise TunerError(msg)
    batch = _as_params(params, None)
    if len(batch) == 1 and len(configs) > 1:
        batch = _as_params([batch.row(0)] * len(configs), None)
    elif len(configs) == 1 and len(batch) > 1 and batch_ctrl is None:
        configs = configs * len(batch)
    b = len(batch)
    if len(configs) != b:
        msg = f'got {len(configs)} controllers for {b} plant parameter sets'
        raise TunerError(msg)
    try:
        n_sub = choose_substeps(batch, dt_s) if substeps is None else int(substeps)
    except PlantError as err:
        raise TunerError(*err.args) from err
    try:
        ctrl = batch_ctrl if batch_ctrl is not None else BatchController(configs, engine=engine)
    except FuzzyError as err:
        raise TunerError(*err.args) from err
    x = _initial_states(batch, initial_position, x0)
    x_init = x[:, X].copy()
    t = cast(Array, np.arange(n_per + 1) * dt_s)  # int64 * float: float64
    t_list = t.tolist()
    # one force for every member (a list of floats), or one per member ((N + 1, B) array)
    fd_members = _member_forces(disturbance, t, b)
    single = disturbance if isinstance(disturbance, Disturbance) else None
    fd_t = (np.zeros(n_per + 1) if single is None else single.force_at(t)).tolist()
    fd = np.zeros(b)
    gen = None
    groups = None
    if sensor is not None:
        groups = _group_streams(rng, b)
        if groups is None:
            gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(
                cast(int | None, rng))
    shape = (n_per + 1, b)
    # recordings: the setpoint is known up front; with record='full' one copy of the whole
    # state per period into an (N + 1, B, 5) array, else only the position
    rec_r = x_init[None, :] + profile.offset(t)[:, None]
    # x has 6 columns with a supply reservoir (pneu_plant_sim.model.state_size)
    rec_x = np.empty((n_per + 1, b, x.shape[1])) if record == 'full' else None
    rec_y = np.empty(shape) if rec_x is None else None
    rec_ym = np.empty(shape) if sensor is not None else None
    rec_u = np.empty(shape)
    rec_sat = np.empty(shape, dtype=bool)
    u_limits = np.array([[c.u_min, c.u_max] for c in configs])

    # commands on their way to the valve: slot k % d holds the one computed at t_{k-d}
    pending = np.zeros((delay, b))
    ctrl.reset()
    step = ctrl.step
    # x is updated in place by the plant, so its column views stay valid
    y_true = x[:, X]
    y_m, p1_m, p2_m = y_true, x[:, P1], x[:, P2]
    fd_now = 0.0
    # grouped streams: standard normals (n, B, 5) drawn ahead, about 8 MB a block
    draws = groups is not None and bool(np.any(sensor.std > 0.0))  # type: ignore[union-attr]
    n_block = max(1, min(n_per + 1, (1 << 20) // (b * N_STATE)))
    block = np.empty((0, b, N_STATE))
    for k in range(n_per + 1):
        if gen is not None or groups is not None:
            if not draws:
                xm = sensor.apply(x, gen)  # type: ignore[union-attr]
            else:
                if k % n_block == 0:
                    block = _group_normals(cast(list[np.random.Generator], groups),
                                           min(n_block, n_per + 1 - k), b)
                xm = sensor.apply(x, normals=block[k % n_block])  # type: ignore[union-attr]
            y_m, p1_m, p2_m = xm[:, X], xm[:, P1], xm[:, P2]
            rec_ym[k] = y_m  # type: ignore[index]
        try:
            out = step(t_list[k], rec_r[k], y_m, p1_m, p2_m)
        except FuzzyError as err:
            raise TunerError(*err.args) from err
        cmd = out.command
        rec_u[k] = cmd
        rec_sat[k] = out.saturated
        if rec_x is not None:
            rec_x[k] = x
        else:
            rec_y[k] = y_true  # type: ignore[index]
        if k < n_per:
            if fd_members is not None:
                fd[:] = fd_members[k]
            elif fd_t[k] != fd_now:
                fd_now = fd_t[k]
                fd[:] = fd_now
            if delay:
                applied = pending[k % delay].copy()
                pending[k % delay] = cmd
                cmd = applied
            step_batch(x, cmd, fd, batch, dt_s, n_sub, out=x)
    extra: list[Array | None] = [None] * 4
    if rec_x is not None:
        rec_y = np.ascontiguousarray(rec_x[:, :, X])
        extra = [np.ascontiguousarray(rec_x[:, :, i]) for i in (V, P1, P2, XV)]
        del rec_x
    assert rec_y is not None
    hit = cast(NDArray[np.bool_], (np.abs(rec_y) >= batch.x_stop).any(axis=0))  # (B,)
    return ClosedLoopResult(
        t_s=t, setpoint_m=rec_r, position_m=rec_y,
        measured_m=rec_y if rec_ym is None else rec_ym,
        command_v=rec_u, saturated=rec_sat, hit_stop=hit, initial_position_m=x_init,
        dt_s=float(dt_s), u_limits=u_limits, velocity_m_s=extra[0], pressure_1_pa=extra[1],
        pressure_2_pa=extra[2], spool_m=extra[3])


# ------------------------------------------------------------------------------- scalar
def simulate_scalar(
    config: ControllerConfig | Controller,
    params: PlantParams,
    profile: Profile,
    t_end_s: float,
    dt_s: float = 1.0e-3,
    *,
    disturbance: Disturbance | None = None,
    initial_position: float | None = None,
    x0: ArrayLike | None = None,
    sensor: SensorModel | None = None,
    rng: np.random.Generator | int | None = None,
    substeps: int | None = None,
    command_delay_steps: int = 0,
) -> Trace:
    """One closed loop with the scalar :class:`Controller` and :class:`PlantStepper`.

    The same sampling, ordering and zero-order hold as :func:`simulate_closed_loop` (and as the
    ROS nodes in lockstep): sample at ``t_k``, command from the sample, hold over the period.

    Parameters
    ----------
    config : ControllerConfig or Controller
        A controller is reset before the run.
    params : PlantParams
    profile, t_end_s, dt_s, disturbance, initial_position, x0, sensor, rng, substeps
        As for :func:`simulate_closed_loop` (scalars).
    command_delay_steps : int
        As for :func:`simulate_closed_loop`: the command computed at ``t_{k-d}`` is applied
        over period ``k``, 0 V over the first ``d`` periods.

    Returns
    -------
    Trace
        Measured position (true position without a sensor), velocity and pressures as
        measured, command and saturation flags at every sample.
    """
    if not isinstance(profile, Profile):
        msg = f'profile must be a Profile, got {profile!r}'
        raise TunerError(msg)
    n_per = _check_time(t_end_s, dt_s)
    delay = _check_delay(command_delay_steps)
    ctrl = config if isinstance(config, Controller) else Controller(config)
    ctrl.reset()
    try:
        if x0 is None and initial_position is not None:
            x0 = initial_state(params, float(initial_position))
        stepper = PlantStepper(params, None if x0 is None else np.asarray(x0, dtype=float),
                               dt=dt_s, substeps=substeps)
    except PlantError as err:
        raise TunerError(*err.args) from err
    gen = None
    if sensor is not None:
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    t = cast(Array, np.arange(n_per + 1) * dt_s)  # int64 * float: float64
    state = stepper.state
    x_init = float(state[X])
    off = profile.offset(t)
    n = n_per + 1
    rec = {name: np.empty(n) for name in ('r', 'y', 'v', 'p1', 'p2', 'u')}
    sat = np.zeros(n, dtype=bool)
    pending = [0.0] * delay   # slot k % d: the command computed at t_{k-d}
    for k in range(n):
        xm = state if sensor is None else sensor.apply(state, gen)
        r = x_init + float(off[k])
        out = ctrl.step(float(t[k]), r, float(xm[X]), float(xm[P1]), float(xm[P2]))
        rec['r'][k] = r
        rec['y'][k] = xm[X]
        rec['v'][k] = xm[V]
        rec['p1'][k] = xm[P1]
        rec['p2'][k] = xm[P2]
        rec['u'][k] = out.command
        sat[k] = out.saturated
        if k < n_per:
            fd = 0.0 if disturbance is None else float(disturbance.force_at(t[k]))
            u = out.command
            if delay:
                u, pending[k % delay] = pending[k % delay], u
            state = stepper.step(u, fd)
    return Trace(t_s=t, setpoint_m=rec['r'], position_m=rec['y'], command_v=rec['u'],
                 velocity_m_s=rec['v'], pressure_1_pa=rec['p1'], pressure_2_pa=rec['p2'],
                 saturated=sat)
