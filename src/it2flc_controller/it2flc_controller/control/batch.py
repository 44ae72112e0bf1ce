"""``B`` controllers stepped together on (B,) arrays: :class:`BatchController`.

The equations of :mod:`.controller` (module docstring) for every member, with two engines
that compute them in the same order of floating-point operations:

* ``'reference'``: numpy operations on (B,) arrays (here), the fuzzy part by
  :func:`~it2flc_controller.fuzzy.compiled.compiled_eval_batch`;
* ``'fast'``: one call of the compiled kernel :func:`.fast.batch_step` (numba) per step.

The tuner (``ca_tuner.scoring.closed_loop``) steps this class and keeps no copy of the equations.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from ..errors import FuzzyError
from ..fuzzy.compiled import StackedFLS, compiled_eval_batch, stack_compiled
from .config import ControllerConfig
from .controller import ControllerConstants, controller_constants

__all__ = ['ENGINES', 'BatchController', 'BatchOutput']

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


class _MemberColumns(NamedTuple):
    """The members' :class:`~.controller.ControllerConstants` as (B,) columns (reference)."""

    is_pid: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    ka: np.ndarray
    ki: np.ndarray
    kt: np.ndarray
    has_integral: np.ndarray
    back_calculation: np.ndarray
    derivative_on_measurement: np.ndarray
    tau_d: np.ndarray
    universe_min: np.ndarray
    universe_max: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    k_pf: np.ndarray
    tau_w: np.ndarray
    piston_area_m2: np.ndarray
    u_overlap: np.ndarray
    u_overlap_band: np.ndarray
    e_rest: np.ndarray
    e_rest_hyst: np.ndarray
    k_rest: np.ndarray
    hold_share: np.ndarray
    e_fine: np.ndarray
    kd_fine: np.ndarray
    u_breakaway: np.ndarray
    v_stall: np.ndarray
    stall_rate: np.ndarray
    a_brake: np.ndarray
    k_brake: np.ndarray
    u_fine_max: np.ndarray


_FLAG_COLUMNS = ('is_pid', 'has_integral', 'back_calculation', 'derivative_on_measurement')
#: Filter and integrator states of the reference engine, zeroed by a reset.
_FILTER_STATES = ('_y_prev', '_r_prev', '_error_rate', '_force_prev', '_force_hp', '_integral',
                  '_force_entry', '_stall')


class BatchOutput(NamedTuple):
    """Result of one :meth:`BatchController.step`: the fields of
    :class:`~.controller.StepOutput` as (B,) arrays."""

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
    :class:`~.controller.Controller` member by member (up to ``numpy.exp`` vs ``math.exp``
    rounding, < 1e-12 in the tests).

    Two engines compute the same equations:

    * ``'reference'``: numpy operations on (B,) arrays (about 160 us per step for 20 members,
      numpy call overhead);
    * ``'fast'``: the compiled kernel :func:`.fast.batch_step` (numba) on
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

    _configs: tuple[ControllerConfig, ...]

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
            self._configs, self._packed = configs, packed
            return
        cache: dict[int, ControllerConstants] = {}
        members = [cache[id(c)] if id(c) in cache
                   else cache.setdefault(id(c), controller_constants(c)) for c in configs]
        columns = _MemberColumns(**{
            name: np.array([getattr(m, name) for m in members],
                           dtype=bool if name in _FLAG_COLUMNS else float)
            for name in _MemberColumns._fields})
        fls: StackedFLS = stack_compiled([m.fls for m in members])
        self._configs, self._columns, self._fls = configs, columns, fls
        self._any_fuzzy = not bool(columns.is_pid.all())
        self._any_pid = bool(columns.is_pid.any())
        self._any_integral = bool(columns.has_integral.any())
        self._any_rest = bool((columns.e_rest > 0.0).any())
        self._any_fine = bool((columns.kd_fine > 0.0).any())
        self._any_breakaway = bool((columns.u_breakaway > 0.0).any())
        self._any_overlap = bool((columns.u_overlap > 0.0).any())
        self._any_stall = bool((columns.stall_rate > 0.0).any())
        self._any_brake = bool((columns.k_brake > 0.0).any())

    def reset(self, mask: npt.ArrayLike | None = None) -> None:
        """Reset all members, or those where the boolean ``mask`` (B,) is true."""
        b = self.n
        if self._fast is not None:
            if mask is None or not hasattr(self, '_state'):
                fast = self._fast
                self._state = np.zeros((fast.N_STATE, b))
                self._in = np.zeros((fast.N_IN, b))
            if mask is not None:
                self._fast.reset_state(self._state, np.asarray(mask, dtype=bool))
            return
        if mask is None or not hasattr(self, '_t_prev'):
            self._t_prev = np.full(b, np.nan)  # NaN: no previous step (no dt yet)
            self._y_prev = np.zeros(b)
            self._r_prev = np.zeros(b)
            self._error_rate = np.zeros(b)
            self._force_prev = np.zeros(b)
            self._force_hp = np.zeros(b)
            self._integral = np.zeros(b)
            self._force_entry = np.zeros(b)  # A (p1 - p2) at the last rest-zone entry [N]
            self._stall = np.zeros(b)  # stall ramp [V]
            self._rest = np.zeros(b, dtype=bool)
            self._last = BatchOutput(*(np.zeros(b) if name != 'saturated' else np.zeros(b, bool)
                                       for name in BatchOutput._fields))
            if mask is None:
                return
        m = np.asarray(mask, dtype=bool)
        for name in _FILTER_STATES:
            getattr(self, name)[m] = 0.0
        self._rest[m] = False
        self._t_prev[m] = np.nan

    @property
    def integral(self) -> np.ndarray:
        """Integral states ``w`` [V] of every type, shape (B,) (0 where ``Ka Ki = 0``)."""
        if self._fast is not None:
            integral: np.ndarray = self._state[self._fast.STATE_INTEGRAL].copy()
            return integral
        return self._integral.copy()

    @property
    def at_rest(self) -> np.ndarray:
        """Which members were in the rest zone at their last step, bool (B,)."""
        if self._fast is not None:
            rest: np.ndarray = self._state[self._fast.STATE_REST] != 0.0
            return rest
        return self._rest.copy()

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
        fast = self._fast
        inp = self._in
        try:
            inp[fast.IN_T] = t_s
            inp[fast.IN_R] = r
            inp[fast.IN_Y] = y
            inp[fast.IN_P1] = p1
            inp[fast.IN_P2] = p2
        except (TypeError, ValueError) as err:
            msg = f'controller inputs do not broadcast to ({self.n!r},): {err}'
            raise FuzzyError(msg) from err
        out = np.empty((fast.N_OUT, inp.shape[1]))
        saturated = np.empty(inp.shape[1], dtype=np.bool_)
        k = self._packed
        status = fast.batch_step(inp, k.members, k.level_tables, k.order_lower, k.order_upper,
                                 self._state, out, saturated)
        if status:
            self._raise_status(status)
        return BatchOutput(out[fast.OUT_COMMAND], out[fast.OUT_CMD_UNSAT], saturated,
                           out[fast.OUT_ERROR], out[fast.OUT_ERROR_RATE], out[fast.OUT_Z_LOWER],
                           out[fast.OUT_Z_UPPER], out[fast.OUT_PRESSURE_TERM])

    def _raise_status(self, status: int) -> None:
        """Translate a nonzero :func:`.fast.batch_step` status."""
        if status > 0:
            msg = 'non-finite controller input in t_s, r, y, p1 or p2'
            raise FuzzyError(msg)
        i = -status - 1
        t = float(self._in[self._fast.IN_T, i])
        t_prev = float(self._state[self._fast.STATE_T_PREV, i])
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
        col = self._columns
        first = np.isnan(self._t_prev)
        dt = np.where(first, 1.0, t - np.where(first, 0.0, self._t_prev))
        if (dt < 0.0).any():
            i = int(np.argmax(dt < 0.0))
            msg = (f'time went backwards for member {i!r}: t_s={t[i]!r} < previous '
                   f'{self._t_prev[i]!r}')
            raise FuzzyError(msg)
        hold = (dt == 0.0) & ~first
        if hold.any():  # held members keep their output: any dt > 0 avoids 0/0 below
            dt = np.where(hold, 1.0, dt)
        e = r - y
        force = col.piston_area_m2 * (p1 - p2)
        ds = np.where(col.derivative_on_measurement, self._y_prev - y,
                      e - (self._r_prev - self._y_prev))
        de = np.where(first, 0.0, (col.tau_d * self._error_rate + ds) / (col.tau_d + dt))
        force_hp = np.where(first, 0.0, col.tau_w / (col.tau_w + dt)
                            * (self._force_hp + force - self._force_prev))
        w = self._integral
        if self._any_rest:  # rest zone with hysteresis (never where e_rest = 0)
            ae = np.abs(e)
            rest = (col.e_rest > 0.0) & np.where(self._rest, ae <= col.e_rest + col.e_rest_hyst,
                                                 ae < col.e_rest)
            force_entry = np.where(rest & ~self._rest, force, self._force_entry)  # at entry
        else:
            rest = np.zeros(b, dtype=bool)
            force_entry = self._force_entry
        if self._any_integral:
            w_new = w + dt * col.ka * col.ki * e
            gain = np.minimum(col.kt * dt, 1.0)
            w_tracked = w_new + gain * (self._last.command - self._last.cmd_unsat)
            w_new = np.where(col.back_calculation, w_tracked, w_new)
            w = np.where(col.has_integral & ~first & ~rest, w_new, w)  # frozen at rest
        w = np.where(col.has_integral, w, 0.0)  # no integral term: Ka Ki = 0 (any type)
        if self._any_fuzzy:
            x1 = np.clip(col.kp * e, col.universe_min, col.universe_max)
            x2 = np.clip(col.kd * de, col.universe_min, col.universe_max)
            z_l, z_r = compiled_eval_batch(self._fls, x1, x2)
            core_fuzzy = col.ka * (0.5 * (z_l + z_r))
            if self._any_integral:  # PID-like FLC: w added only where there is one
                core_fuzzy = np.where(col.has_integral, core_fuzzy + w, core_fuzzy)
        else:
            z_l = z_r = core_fuzzy = np.zeros(b)
        if self._any_pid:
            core_pid = col.ka * (col.kp * e + col.kd * de) + w
            core = np.where(col.is_pid, core_pid, core_fuzzy)
            z_l = np.where(col.is_pid, np.nan, z_l)
            z_r = np.where(col.is_pid, np.nan, z_r)
        else:
            core = core_fuzzy
        pressure_term = col.k_pf * force_hp
        u = core - pressure_term
        u, stall = self._compensate(u, e, de, force, rest, force_entry,
                                    np.where(first, 0.0, dt))
        command = np.clip(u, col.u_min, col.u_max)
        new = BatchOutput(command, u, command != u, e, de, z_l, z_r, pressure_term)
        if hold.any():
            new = BatchOutput(*(np.where(hold, old, nw) for old, nw in zip(self._last, new)))
            keep = ~hold
            self._t_prev = np.where(keep, t, self._t_prev)
            self._y_prev = np.where(keep, y, self._y_prev)
            self._r_prev = np.where(keep, r, self._r_prev)
            self._error_rate = np.where(keep, de, self._error_rate)
            self._force_prev = np.where(keep, force, self._force_prev)
            self._force_hp = np.where(keep, force_hp, self._force_hp)
            self._integral = np.where(keep, w, self._integral)
            self._force_entry = np.where(keep, force_entry, self._force_entry)
            self._stall = np.where(keep, stall, self._stall)
            self._rest = np.where(keep, rest, self._rest)
        else:
            self._t_prev = t.copy()
            self._y_prev = y.copy()
            self._r_prev = r.copy()
            self._error_rate = de
            self._force_prev = force
            self._force_hp = force_hp
            self._integral = np.asarray(w, dtype=float).copy()
            self._force_entry = np.asarray(force_entry, dtype=float).copy()
            self._stall = stall
            self._rest = rest
        self._last = new
        return new

    def _compensate(self, u: np.ndarray, e: np.ndarray, de: np.ndarray, force: np.ndarray,
                    rest: np.ndarray, force_entry: np.ndarray, dt: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Friction and overlap compensation of the normal law ``u`` [V] (module docstring of
        :mod:`.controller`), the same operations as the scalar controller, member by member;
        and the new stall ramp [V] (``dt`` [s] is 0 at a first step)."""
        col = self._columns
        if self._any_brake:  # braking curve: approach speed above sqrt(2 a_brake |e|)
            excess = np.where(e > 0.0, -de, de) - np.sqrt(2.0 * col.a_brake * np.abs(e))
            act = (col.k_brake > 0.0) & (excess > 0.0)
            u = np.where(act & (e > 0.0), u - col.k_brake * excess,
                         np.where(act & (e < 0.0), u + col.k_brake * excess, u))
        if self._any_fine:
            fine = (col.kd_fine > 0.0) & (np.abs(e) < col.e_fine)
            term = col.kd_fine * de
            term = np.where(col.u_fine_max > 0.0,
                            np.clip(term, -col.u_fine_max, col.u_fine_max), term)
            u = np.where(fine, u + term, u)
        if self._any_breakaway:
            u = np.where(col.u_breakaway > 0.0, u + col.u_breakaway * np.sign(e), u)
        stall = np.zeros(u.shape)
        if self._any_stall:
            slow = ((col.stall_rate > 0.0) & (np.abs(de) < col.v_stall)
                    & (np.abs(e) >= col.e_fine) & ~rest)  # outside the fine zone
            step = col.stall_rate * dt
            up = np.where(self._stall > 0.0, self._stall, 0.0) + step
            down = np.where(self._stall < 0.0, self._stall, 0.0) - step
            stall = np.where(slow & (e > 0.0), up, np.where(slow & (e < 0.0), down, 0.0))
            u = np.where(col.stall_rate > 0.0, u + stall, u)
        if self._any_rest:
            u = np.where(rest, -(col.k_rest * (force - col.hold_share * force_entry)), u)
        if self._any_overlap:
            band = col.u_overlap_band
            ramp = np.clip(u / np.where(band > 0.0, band, 1.0), -1.0, 1.0)
            s = np.where(band > 0.0, ramp, np.sign(u))
            u = np.where((col.u_overlap > 0.0) & ~rest, u + col.u_overlap * s, u)
        return u, stall
