"""Cost functions of the tuner, built from :func:`ca_tuner.scoring.metrics.step_metrics`.

Per trajectory (one controller on one plant parameter set, a step of size ``S`` [m]):

``J = ISE + S^2 (w_os max(0, OS/100 - a_os) + w_sat sat + w_sse sse / |S|)``  [m^2 s]

* ``ISE`` = integral of ``e^2`` dt over the run (paper eq 20) [m^2 s];
* ``OS`` overshoot [%], ``a_os`` the allowance [fraction] (no penalty below it);
* ``sat`` share of saturated command samples [-];
* ``sse`` steady-state error (mean ``|e|`` over the last 10 % of the run) [m].

The penalties are scaled by ``S^2`` so that the weights ``w_*`` are in seconds and independent
of the step size: ``w_os = 0.2 s`` makes 10 % overshoot beyond the allowance cost as much as
``0.2 * 0.1 = 0.02 s`` of "ISE time" (``ISE / S^2``; about 0.04 s for a well-tuned 0.1 m step
on our plant). With all weights 0 (``CostWeights.ise_only()``) ``J`` is the paper's ISE.

**Failures** give a finite, large, graded cost, never an exception and never a NaN:
``J = failure (1 + min(ISE / (S^2 T), 1))`` in ``[failure, 2 failure]`` (``T`` the run length;
a non-finite ISE counts as 1), so the optimizer still prefers the "less failed" of two failed
candidates. A trajectory has failed when

* any sample of position or command is non-finite, or
* the piston reached an end stop (the plant clamps it there; on hardware this is a crash), or
* it diverged or keeps oscillating: the steady-state error exceeds ``diverge_band |S|``
  (default half the step; not checked for ``S = 0``), or
* its controller config is invalid (e.g. a sigma footprint turned inside out): then
  ``J = 2 failure`` without a simulation.

Over a set of plants (the robust cost), member costs ``J_ij`` (controller i, plant j) are
reduced by ``mode``: ``'nominal'`` (one plant, the nominal one by default), ``'worst'``
(``max_j``) or ``'mean'`` (``mean_j``); a failure on any plant therefore dominates both.

**Margin constraints** (``make_cost(..., margin_limits=MarginLimits())``, off by default): each
valid candidate is also linearized (:mod:`ca_tuner.scoring.margins`: the controller's slopes at
the origin on eqs 8-12, the zero-order hold's delay) at every plant of ``margin_plants`` (default
the nominal plant, first, and the 32 Table 1 corners); if its gain, phase or delay margin is
below a limit at any of them, or its linearized closed loop is unstable there, the aggregated
cost gets ``weight (1 + V)`` [m^2 s] added, ``V`` in (0, 4] the summed relative shortfall
(:class:`~ca_tuner.scoring.margins.MarginLimits`; 100..500 m^2 s with the default weight:
finite, above any trajectory cost, below a failure, and larger for a larger violation). The
member costs stay the trajectory costs; :attr:`CostEvaluation.margin_penalty` holds the
penalties. Without the option nothing is linearized and every cost is what it was.

**Noisy episodes** (``make_cost(..., noise=EpisodeNoise(...))``, off by default): every member
of every call gets its own sensor noise, load step and start position, drawn from the seeded
streams of :class:`~ca_tuner.scoring.noise.EpisodeNoise` (candidate ``r`` of call ``c`` of the
cost draws from ``SeedSequence(seed, spawn_key=(c, r))``, :attr:`BatchCost.noise_calls` counts
the calls), and the trajectory is scored on the measured position, as a rig's bag is. So a
run is reproducible from its seed, while the same gains scored twice differ like two episodes
on a rig (spread of the default gains in :mod:`ca_tuner.scoring.noise`).
:meth:`BatchCost.without_noise` is the same cost without it. Without the option no noise is
drawn and every cost is what it was.

**A candidate's cost does not depend on its batch**: the closed loop steps every member with
the same operations whatever the other members (per-member arithmetic, the same plants in every
batch of whole candidates, the noise drawn per candidate), so a population split into chunks of
rows, each evaluated with ``evaluate(chunk, noise_call=c, first_row=r0)``, gives the costs and
metrics of the whole population evaluated at once, bit for bit (tested; this is what the
distributed evaluation of :mod:`ca_tuner.scoring.distributed` does).

:func:`make_cost` maps decision variables by name to :class:`ControllerConfig` fields
(:class:`ca_tuner.scoring.variables.VariableMap`, case-insensitive: ``'Kp'`` -> ``kp``;
``'e_sigma_upper[1]'`` one element of a tuple field; ``'e_sigma_upper'`` every element; the
set-shape variables ``'e_spread'``, ``'e_sigma'``, ``'e_fou'``, ...) and evaluates the whole
population times the plants in one batched closed-loop run
(:func:`ca_tuner.scoring.closed_loop.simulate_closed_loop`). A candidate whose values make an
invalid config (e.g. centres not increasing) is infeasible: ``2 failure``, as above.

This module is longer than 400 lines: one concept (the tuning cost, from trajectory metrics
to the batched cost over a population and a set of plants), most of it docstrings with units.

Length: about 600 lines, 80 of them the definition above; the per-trajectory cost, the aggregation
over plants, the margin penalty and the batched cost object are one definition of "the cost" and
are read together.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any, Literal, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError
from ca_tuner.optim.space import SearchSpace
from ca_tuner.records import StepMetrics
from ca_tuner.scoring.closed_loop import ClosedLoopResult, Engine, simulate_closed_loop
from ca_tuner.scoring.margins import MarginLimits, margins_at_plants
from ca_tuner.scoring.margins import margin_plants as default_margin_plants
from ca_tuner.scoring.metrics import step_metrics
from ca_tuner.scoring.noise import EpisodeNoise
from ca_tuner.scoring.profile import Profile
from ca_tuner.scoring.variables import VariableMap, resolve_variable
from it2flc_controller import ControllerConfig
from it2flc_controller.errors import FuzzyError
from pneu_plant_sim.errors import PlantError
from pneu_plant_sim.params import ParamArrays, PlantParams, corners, stack

__all__ = [
    'DEFAULT_FAILURE_COST',
    'MODES',
    'BatchCost',
    'CostEvaluation',
    'CostWeights',
    'aggregate',
    'make_cost',
    'resolve_variable',
    'trajectory_cost',
]

#: Cost of a failed trajectory [m^2 s] (x1..x2, graded); far above any ISE of a trajectory
#: that stays within the 0.5 m stroke (at most 0.25 m^2 per second of run).
DEFAULT_FAILURE_COST = 1.0e3

MODES = ('nominal', 'worst', 'mean')
Mode = Literal['nominal', 'worst', 'mean']
PlantsArg = None | PlantParams | Sequence[PlantParams] | Sequence[tuple[str, PlantParams]]


@dataclass(frozen=True)
class CostWeights:
    """Penalty weights of :func:`trajectory_cost` (module docstring).

    Attributes
    ----------
    overshoot : float
        ``w_os`` [s] per unit overshoot fraction beyond ``overshoot_allow``.
    overshoot_allow : float
        Overshoot allowance [fraction of S], e.g. 0.02 for 2 %.
    saturation : float
        ``w_sat`` [s] per unit share of saturated samples.
    sse : float
        ``w_sse`` [s] per unit steady-state error relative to ``|S|``.
    failure : float
        Failure cost [m^2 s] (finite, > 0).
    diverge_band : float
        Steady-state error above ``diverge_band |S|`` is a failure [-].
    """

    overshoot: float = 0.2
    overshoot_allow: float = 0.02
    saturation: float = 0.02
    sse: float = 1.0
    failure: float = DEFAULT_FAILURE_COST
    diverge_band: float = 0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0.0:
                msg = f'CostWeights.{f.name}={v!r} must be a finite number >= 0'
                raise TunerError(msg)
            object.__setattr__(self, f.name, float(v))
        if self.failure <= 0.0 or self.diverge_band <= 0.0:
            msg = (f'CostWeights.failure={self.failure!r} and diverge_band='
                   f'{self.diverge_band!r} must be positive')
            raise TunerError(msg)

    @classmethod
    def ise_only(cls) -> CostWeights:
        """No penalties: the paper's ISE (eq 20), failures still capped."""
        return cls(overshoot=0.0, overshoot_allow=0.0, saturation=0.0, sse=0.0)

    def to_dict(self) -> dict[str, float]:
        """The weights as a dict."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


def trajectory_cost(m: StepMetrics, weights: CostWeights, *, run_s: float,
                    hit_stop: bool = False, finite: bool = True) -> tuple[float, bool]:
    """Cost of one trajectory from its metrics (module docstring).

    Parameters
    ----------
    m : StepMetrics
        Metrics of the run (with the saturation share).
    weights : CostWeights
    run_s : float
        Length of the scored run ``T`` [s] (for the failure grading).
    hit_stop : bool
        The piston reached an end stop.
    finite : bool
        Every position and command sample was finite.

    Returns
    -------
    (float, bool)
        The cost [m^2 s] (always finite) and whether the trajectory failed.
    """
    size = abs(m.step_size_m)
    scale = size * size if size > 0.0 and math.isfinite(size) else 1.0
    ise = m.ise_m2s
    failed = (not finite or hit_stop or not math.isfinite(ise)
              or not math.isfinite(m.steady_state_error_m)
              or (size > 0.0 and m.steady_state_error_m > weights.diverge_band * size))
    if failed:
        grade = ise / (scale * run_s) if math.isfinite(ise) else 1.0
        return weights.failure * (1.0 + min(max(grade, 0.0), 1.0)), True
    pen = 0.0
    if size > 0.0:
        os_frac = m.overshoot_pct / 100.0 if math.isfinite(m.overshoot_pct) else 0.0
        pen += weights.overshoot * max(0.0, os_frac - weights.overshoot_allow)
        pen += weights.sse * m.steady_state_error_m / size
    if math.isfinite(m.saturation_share):
        pen += weights.saturation * m.saturation_share
    return float(ise + scale * pen), False


def aggregate(costs: ArrayLike, mode: Mode) -> NDArray[np.float64]:
    """Reduce member costs ``(C, P)`` over the plants: ``'worst'`` max, ``'mean'`` mean,
    ``'nominal'`` the only column (P must be 1)."""
    c = np.asarray(costs, dtype=float)
    if c.ndim != 2:
        msg = f'costs must have shape (C, P), got {c.shape!r}'
        raise TunerError(msg)
    if mode == 'worst':
        worst: NDArray[np.float64] = c.max(axis=1)
        return worst
    if mode == 'mean':
        mean: NDArray[np.float64] = c.mean(axis=1)
        return mean
    if mode == 'nominal':
        if c.shape[1] != 1:
            msg = f"mode 'nominal' takes one plant, got {c.shape[1]}"
            raise TunerError(msg)
        return c[:, 0]
    msg = f'mode={mode!r} is not one of {MODES!r}'
    raise TunerError(msg)


def _plants(plants: PlantsArg, mode: Mode) -> tuple[list[str], list[PlantParams]]:
    if plants is None:
        if mode == 'nominal':
            return ['nominal'], [PlantParams.nominal()]
        items = corners()
        return [n for n, _ in items], [p for _, p in items]
    if isinstance(plants, PlantParams):
        return ['plant 0'], [plants]
    names: list[str] = []
    out: list[PlantParams] = []
    for i, item in enumerate(plants):
        if isinstance(item, tuple) and len(item) == 2 and isinstance(item[1], PlantParams):
            names.append(str(item[0]))
            out.append(item[1])
        elif isinstance(item, PlantParams):
            names.append(f'plant {i}')
            out.append(item)
        else:
            msg = f'plants[{i}]={item!r} is neither PlantParams nor (name, PlantParams)'
            raise TunerError(msg)
    if not out:
        msg = 'plants is empty'
        raise TunerError(msg)
    if mode == 'nominal' and len(out) != 1:
        msg = f"mode 'nominal' takes one plant, got {len(out)}; use 'worst' or 'mean'"
        raise TunerError(msg)
    return names, out


@dataclass(frozen=True, eq=False)
class CostEvaluation:
    """Details of one batched evaluation of ``C`` candidates on ``P`` plants.

    Attributes
    ----------
    x : ndarray (C, n)
        The candidates.
    cost : ndarray (C,)
        Aggregated costs (what the optimizer sees).
    member_cost : ndarray (C, P)
        Cost of each candidate on each plant.
    failed : ndarray (C, P) of bool
    metrics : list of list of StepMetrics or None
        ``metrics[i][j]`` (None for an invalid config).
    configs : list of ControllerConfig or None
        The candidates' configs (None where invalid).
    result : ClosedLoopResult or None
        The closed-loop run (member ``i' * P + j`` over the valid candidates ``i'``) if
        requested.
    margin_penalty : ndarray (C,) or None
        Margin penalty [m^2 s] included in ``cost`` (zeros without margin limits and for
        invalid candidates).
    """

    x: NDArray[np.float64]
    cost: NDArray[np.float64]
    member_cost: NDArray[np.float64]
    failed: NDArray[np.bool_]
    metrics: list[list[StepMetrics | None]]
    configs: list[ControllerConfig | None]
    result: ClosedLoopResult | None = None
    margin_penalty: NDArray[np.float64] | None = None


@dataclass(eq=False)
class BatchCost:
    """Batched cost ``fun_batch(X (k, n)) -> (k,)`` of :func:`make_cost` (callable).

    Attributes
    ----------
    space, base_config, plant_names, plants, profile, t_end_s, mode, weights, dt_s
        As given to :func:`make_cost`.
    margin_limits : MarginLimits or None
        Margin constraints (None: off).
    margin_plants : list of (name, PlantParams)
        Plants of the margin constraints, the nominal one first.
    noise : EpisodeNoise or None
        Noisy episodes (None: off; module docstring).
    noise_calls : int
        Noisy calls so far (the index of the next call's streams); set it to resume a noisy
        run.
    nfev : int
        Candidates evaluated so far.
    sim_wall_s, metrics_wall_s, margins_wall_s : float
        Wall time spent in the closed loop, in the metrics and in the margins [s].
    """

    space: SearchSpace
    base_config: ControllerConfig
    plant_names: list[str]
    plants: list[PlantParams]
    profile: Profile
    t_end_s: float
    mode: Mode
    weights: CostWeights
    dt_s: float = 1.0e-3
    engine: Engine = 'auto'
    margin_limits: MarginLimits | None = None
    margin_plants: list[tuple[str, PlantParams]] = field(default_factory=list)
    noise: EpisodeNoise | None = None
    noise_calls: int = 0
    nfev: int = 0
    sim_wall_s: float = 0.0
    metrics_wall_s: float = 0.0
    margins_wall_s: float = 0.0
    _map: VariableMap | None = field(default=None, repr=False)
    _base_params: dict[str, Any] = field(default_factory=dict, repr=False)
    _stack_cache: dict[int, ParamArrays] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if self.margin_limits is not None and not self.margin_plants:
            self.margin_plants = default_margin_plants()
        # the variables checked together: known names, no conflicts, fit for the type
        self._map = VariableMap(self.space.names, self.base_config.controller_type)
        self._base_params = self.base_config.to_params()

    def config_for(self, x: ArrayLike) -> ControllerConfig:
        """The controller config of one candidate ``x`` (n,) (:class:`TunerError` if
        invalid)."""
        assert self._map is not None
        changes = self._map.changes(np.asarray(x, dtype=float).tolist(), self._base_params)
        try:
            return self.base_config.replace(**changes)
        except FuzzyError as err:
            raise TunerError(*err.args) from err

    def margin_penalty(self, config: ControllerConfig) -> float:
        """Margin penalty [m^2 s] of one config (module docstring); 0 without limits.

        A loop whose margins cannot be computed counts as the largest violation (``V = 4``).
        """
        limits = self.margin_limits
        if limits is None:
            return 0.0
        try:
            at = [m for _, m in margins_at_plants(config, self.margin_plants, self.dt_s)]
        except (PlantError, TunerError, ValueError, np.linalg.LinAlgError):
            return limits.weight * 5.0
        return limits.penalty(at[0], at[1:])

    def _params(self, n_valid: int) -> ParamArrays:
        if n_valid not in self._stack_cache:
            self._stack_cache[n_valid] = stack(self.plants * n_valid)
        return self._stack_cache[n_valid]

    def evaluate(self, x: ArrayLike, *, keep_result: bool = False,
                 noise_call: int | None = None, first_row: int = 0) -> CostEvaluation:
        """Evaluate candidates ``x`` (k, n) with every detail (:class:`CostEvaluation`).

        Parameters
        ----------
        x : array_like (k, n)
            The candidates (rows).
        keep_result : bool
            Keep the closed-loop run (full record) in the result.
        noise_call : int, optional
            With noise: the call whose streams to draw from. Default: :attr:`noise_calls`,
            which the call then increments; given, the counter is left alone (a chunk of a
            population, evaluated elsewhere, draws the noise of its rows in that call).
        first_row : int
            Row of ``x[0]`` in its population (the noise of row ``i`` is that of row
            ``first_row + i``); 0 for a whole population.
        """
        X = np.atleast_2d(np.asarray(x, dtype=float))
        if X.ndim != 2 or X.shape[1] != self.space.n:
            msg = f'x must have shape (k, {self.space.n}), got {np.shape(x)!r}'
            raise TunerError(msg)
        call = None
        if self.noise is not None:
            if noise_call is None:
                call = self.noise_calls
            elif isinstance(noise_call, bool) or not isinstance(noise_call, (int, np.integer)) \
                    or noise_call < 0:
                msg = f'noise_call={noise_call!r} must be an integer >= 0'
                raise TunerError(msg)
            else:
                call = int(noise_call)
        k, p = X.shape[0], len(self.plants)
        configs: list[ControllerConfig | None] = []
        for row in X:
            try:
                configs.append(self.config_for(row) if np.all(np.isfinite(row)) else None)
            except TunerError:
                configs.append(None)
        valid = [i for i, c in enumerate(configs) if c is not None]
        member = np.full((k, p), 2.0 * self.weights.failure)
        failed = np.ones((k, p), dtype=bool)
        metrics: list[list[StepMetrics | None]] = [[None] * p for _ in range(k)]
        result = None
        if valid:
            # valid: the indices of the configs that are not None
            cfgs = cast(list[ControllerConfig], [configs[i] for i in valid for _ in range(p)])
            noisy = self._noise_kw(k, valid, call, first_row)
            t0 = time.perf_counter()
            result = simulate_closed_loop(cfgs, self._params(len(valid)), self.profile,
                                          self.t_end_s, self.dt_s, engine=self.engine,
                                          record='full' if keep_result else 'minimal',
                                          **noisy)
            t1 = time.perf_counter()
            scored = result.measured_m if noisy else result.position_m
            run_s = float(result.t_s[-1] - result.t_s[0])
            for a, i in enumerate(valid):
                for j in range(p):
                    b = a * p + j
                    y = scored[:, b]
                    u = result.command_v[:, b]
                    finite = bool(np.all(np.isfinite(y)) and np.all(np.isfinite(u)))
                    m = step_metrics(result.t_s, result.setpoint_m[:, b], y, u,
                                     saturated=result.saturated[:, b],
                                     step_time=self._step_time(result))
                    metrics[i][j] = m
                    member[i, j], failed[i, j] = trajectory_cost(
                        m, self.weights, run_s=run_s, hit_stop=bool(result.hit_stop[b]),
                        finite=finite)
            self.sim_wall_s += t1 - t0
            self.metrics_wall_s += time.perf_counter() - t1
        cost = aggregate(member, self.mode)
        penalty = np.zeros(k)
        if self.margin_limits is not None:
            t2 = time.perf_counter()
            for i in valid:
                penalty[i] = self.margin_penalty(cast(ControllerConfig, configs[i]))
            cost = cost + penalty
            self.margins_wall_s += time.perf_counter() - t2
        self.nfev += k
        if self.noise is not None and noise_call is None:
            self.noise_calls += 1
        return CostEvaluation(X, cost, member, failed, metrics, configs,
                              result if keep_result else None, margin_penalty=penalty)

    def _noise_kw(self, k: int, valid: list[int], call: int | None,
                  first_row: int) -> dict[str, Any]:
        """Keywords of the closed loop for the noise of call ``call`` (empty without noise).

        Each candidate draws from its own stream (call, ``first_row`` + its row), so its
        noise does not depend on the other candidates, valid or not, nor on the batch size.
        """
        if self.noise is None or call is None:
            return {}
        p = len(self.plants)
        x_init = np.tile([pl.x_init for pl in self.plants], (k, 1))
        draw = self.noise.draw(call, x_init, self.t_end_s, first_row=first_row)
        members = [i * p + j for i in valid for j in range(p)]
        return {'initial_position': draw.start_m[members],
                'disturbance': [draw.disturbances[m] for m in members],
                'sensor': self.noise.sensor if self.noise.sensor.noisy else None,
                'rng': [draw.rngs[i] for i in valid]}

    def without_noise(self) -> BatchCost:
        """The same cost without noisy episodes (fresh counters); ``self`` if it has none."""
        if self.noise is None:
            return self
        return BatchCost(space=self.space, base_config=self.base_config,
                         plant_names=list(self.plant_names), plants=list(self.plants),
                         profile=self.profile, t_end_s=self.t_end_s, mode=self.mode,
                         weights=self.weights, dt_s=self.dt_s, engine=self.engine,
                         margin_limits=self.margin_limits,
                         margin_plants=list(self.margin_plants))

    def _step_time(self, result: ClosedLoopResult) -> float | None:
        t0 = self.profile.time
        if t0 <= result.t_s[0] or t0 >= result.t_s[-1]:
            return None
        return float(t0)

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        """Aggregated costs (k,) of candidates ``x`` (k, n); always finite."""
        return self.evaluate(x).cost


def make_cost(
    space: SearchSpace,
    base_config: ControllerConfig | None = None,
    *,
    plants: PlantsArg = None,
    profile: Profile | None = None,
    t_end_s: float = 3.0,
    mode: Mode = 'nominal',
    weights: CostWeights | None = None,
    dt_s: float = 1.0e-3,
    engine: Engine = 'auto',
    margin_limits: MarginLimits | None = None,
    margin_plants: Sequence[tuple[str, PlantParams]] | None = None,
    noise: EpisodeNoise | None = None,
) -> BatchCost:
    """Batched cost of controller candidates over one or several plants.

    Parameters
    ----------
    space : SearchSpace
        Decision variables: :class:`ControllerConfig` fields and set-shape variables
        (case-insensitive, :mod:`ca_tuner.scoring.variables`); two that set the same value, or
        a variable the base config's type lacks (``e_fou`` for ``'t1'``), are refused.
    base_config : ControllerConfig, optional
        Values of every other field (default ``ControllerConfig()``); its
        ``controller_type`` selects it2, t1 or pid.
    plants : PlantParams, sequence of PlantParams or of (name, PlantParams), optional
        Default: the nominal plant for ``mode='nominal'``, the 32 Table 1 corners
        (:func:`pneu_plant_sim.params.corners`) otherwise.
    profile : Profile, optional
        Setpoint (default a 0.1 m step at t = 0 from each plant's initial position).
    t_end_s : float
        Run length [s] (paper: 3 s).
    mode : {'nominal', 'worst', 'mean'}
        Reduction over the plants (:func:`aggregate`).
    weights : CostWeights, optional
        Penalties (default :class:`CostWeights()`; ``CostWeights.ise_only()`` for eq 20).
    dt_s : float
        Control period [s].
    engine : str
        Closed-loop engine (:func:`ca_tuner.scoring.closed_loop.simulate_closed_loop`).
    margin_limits : MarginLimits, optional
        Margin constraints (module docstring); default None: off, no linearization.
    margin_plants : sequence of (name, PlantParams), optional
        Plants of the margin constraints, the nominal one first (default
        :func:`ca_tuner.scoring.margins.margin_plants`: nominal and the 32 corners).
    noise : EpisodeNoise, optional
        Noisy episodes (module docstring): fresh sensor noise, load step and start position
        for every member of every call, from the seeded stream; default None: off.

    Returns
    -------
    BatchCost
        ``fun_batch(X (k, n)) -> (k,)``: one closed-loop run of ``k * P`` members per call.
    """
    if not isinstance(space, SearchSpace):
        msg = f'space must be a SearchSpace, got {space!r}'
        raise TunerError(msg)
    if mode not in MODES:
        msg = f'mode={mode!r} is not one of {MODES!r}'
        raise TunerError(msg)
    base = ControllerConfig() if base_config is None else base_config
    if not isinstance(base, ControllerConfig):
        msg = f'base_config must be a ControllerConfig, got {base_config!r}'
        raise TunerError(msg)
    names, plist = _plants(plants, mode)
    prof = Profile.step(0.1) if profile is None else profile
    if not isinstance(prof, Profile):
        msg = f'profile must be a Profile, got {profile!r}'
        raise TunerError(msg)
    if isinstance(t_end_s, bool) or not isinstance(t_end_s, (int, float)) \
            or not math.isfinite(t_end_s) or t_end_s <= 0.0:
        msg = f't_end_s={t_end_s!r} [s] must be positive'
        raise TunerError(msg)
    if margin_limits is not None and not isinstance(margin_limits, MarginLimits):
        msg = f'margin_limits must be MarginLimits or None, got {margin_limits!r}'
        raise TunerError(msg)
    mplants: list[tuple[str, PlantParams]] = []
    if margin_plants is not None:
        mplants = list(margin_plants)
        if not mplants:
            msg = 'margin_plants is empty'
            raise TunerError(msg)
        for i, item in enumerate(mplants):
            if not (isinstance(item, tuple) and len(item) == 2
                    and isinstance(item[1], PlantParams)):
                msg = f'margin_plants[{i}]={item!r} is not a (name, PlantParams) pair'
                raise TunerError(msg)
    if noise is not None and not isinstance(noise, EpisodeNoise):
        msg = f'noise must be EpisodeNoise or None, got {noise!r}'
        raise TunerError(msg)
    return BatchCost(space=space, base_config=base, plant_names=names, plants=plist,
                     profile=prof, t_end_s=float(t_end_s), mode=mode,
                     weights=CostWeights() if weights is None else weights, dt_s=float(dt_s),
                     engine=engine, margin_limits=margin_limits, margin_plants=mplants,
                     noise=noise)
