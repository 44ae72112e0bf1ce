"""What every part of the ``evaluate`` report shares: constants of the experiments (controller
types, structures, tuning modes, step sizes, the paper's Table 5), the run budgets, the one cost,
slot keys and labels, and the batched runs with their metrics.

A *slot* is one tuned controller, keyed ``<type>_<structure>_<mode>`` (``it2_pf_worst``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ca_tuner.errors import TunerError
from ca_tuner.jsonio import json_safe
from ca_tuner.records import StepMetrics
from ca_tuner.scoring.closed_loop import ClosedLoopResult, simulate_closed_loop
from ca_tuner.scoring.cost import CostWeights, Mode, trajectory_cost
from ca_tuner.scoring.metrics import step_metrics
from ca_tuner.scoring.profile import Profile
from it2flc_controller import ControllerConfig
from pneu_plant_sim.disturbance import Disturbance
from pneu_plant_sim.params import PlantParams, corners

__all__ = ['Array', 'BB_SWITCHES', 'Budget', 'COLORS', 'CONTROLLER_TYPES', 'DISTURBANCE_FRACTION',
           'LABELS', 'MARGIN_SLOTS', 'PAPER_TABLE5', 'PRIMARY', 'PRIMARY_MODE', 'REPORT_VERSION',
           'STEP_SIZES_M', 'STRUCTURES', 'STRUCT_LABELS', 'TUNING_MODES', 'cost_weights', 'fmt',
           'json_clean', 'margin_constrained', 'margin_slots', 'member_cost', 'metrics_of',
           'robust_plants', 'run_configs', 'short_label', 'slot_key', 'slot_label',
           'slot_variables', 'spread', 'to_float']

Array = NDArray[np.float64]

REPORT_VERSION = 1
CONTROLLER_TYPES = ('it2', 't1', 'pid')
#: Structure for structure, the same for every type: ``'paper'``: PD-like, no pressure
#: feedback (k_pf = 0), no integral; ``'pf'``: k_pf tuned as well; ``'pfi'``: k_pf and the
#: integral gain Ki tuned as well (the fuzzy types' integral path is the PID's: doc/controller.md,
#: 'Integral action').
STRUCTURES = ('paper', 'pf', 'pfi')
TUNING_MODES: tuple[Mode, ...] = ('nominal', 'worst')
PRIMARY_MODE = 'worst'
PRIMARY = 'it2_pf_worst'
STEP_SIZES_M = (0.05, 0.1, 0.2)
DISTURBANCE_FRACTION = 0.15
#: Switching-time counts of the bang-bang searches (section 8).
BB_SWITCHES = (2, 3, 4)
#: Which slots are tuned with the margin constraints (``MarginLimits()`` in the cost):
#: ``'except_paper_nominal'`` (the default) every robust-tuned slot and every slot with pressure
#: feedback, all but the paper structure's nominal-tuned slots, which reproduce the paper's own
#: tuning (nominal plant, no margin constraint); ``'all'`` (``evaluate --margins``);
#: ``'none'`` (``evaluate --no-margins``).
MARGIN_SLOTS = ('except_paper_nominal', 'all', 'none')

#: Paper Table 5 as published (the IT1-FLC rise time and the QFT overshoot are not given).
PAPER_TABLE5: dict[str, dict[str, Any]] = {
    'it2_flc': {'rise_time_s': 0.471, 'settling_time_s_below': 0.8, 'overshoot': 'none'},
    'it1_flc': {'rise_time_s': None, 'settling_time_s_below': 1.0, 'overshoot': 'some'},
    'qft': {'rise_time_s_range': [0.611, 1.46], 'settling_time_s_range': [1.06, 2.0],
            'overshoot': None},
}

LABELS = {'it2': 'IT2-FLC', 't1': 'T1-FLC', 'pid': 'PID'}
STRUCT_LABELS = {'paper': 'paper (k_pf = 0)', 'pf': 'pressure feedback',
                 'pfi': 'pressure feedback + integral'}
COLORS = {'it2': 'tab:blue', 't1': 'tab:orange', 'pid': 'tab:green'}



# ------------------------------------------------------------------------------- budgets
@dataclass(frozen=True)
class Budget:
    """Run sizes of one evaluation (``--quick`` or full).

    Attributes
    ----------
    population, iterations : int
        Cultural algorithm population and generations per tuning.
    tune_t_end_s : float
        Length of a tuning episode [s] (0.1 m step at t = 0).
    robust_corners : int
        Table 1 corners in the robust (worst-case) tuning cost (32 = all; fewer: every
        ``32 // n``-th corner).
    step_t_end_s, scurve_t_end_s, sine_t_end_s : float
        Lengths of the step, S-curve and sine runs [s].
    dist_time_s, dist_t_end_s : float
        Load-step time and run length of the disturbance test [s].
    n_samples : int
        Random Table 1 parameter sets (besides the 32 corners) in section 6.
    bb_maxiter, bb_horizon_s : int, float
        Differential-evolution generations and simulated horizon [s] of the bang-bang search.
    """

    population: int
    iterations: int
    tune_t_end_s: float
    robust_corners: int
    step_t_end_s: float
    scurve_t_end_s: float
    sine_t_end_s: float
    dist_time_s: float
    dist_t_end_s: float
    n_samples: int
    bb_maxiter: int
    bb_horizon_s: float

    @classmethod
    def full(cls) -> Budget:
        """Paper-sized CA (Table 3: 20 x 50), robust over all 32 corners, load step at 7 s."""
        return cls(population=20, iterations=50, tune_t_end_s=1.5, robust_corners=32,
                   step_t_end_s=3.0, scurve_t_end_s=1.5, sine_t_end_s=3.0, dist_time_s=7.0,
                   dist_t_end_s=8.0, n_samples=32, bb_maxiter=150, bb_horizon_s=0.4)

    @classmethod
    def quick(cls) -> Budget:
        """Smoke-test sizes (< 60 s): 8 x 5 CA, 4 corners, 1 s runs, load step at 0.6 s."""
        return cls(population=8, iterations=5, tune_t_end_s=1.0, robust_corners=4,
                   step_t_end_s=1.0, scurve_t_end_s=1.0, sine_t_end_s=1.0, dist_time_s=0.6,
                   dist_t_end_s=1.0, n_samples=4, bb_maxiter=30, bb_horizon_s=0.3)

    def to_dict(self) -> dict[str, Any]:
        """The budget as a dict (JSON)."""
        return dict(self.__dict__)


def cost_weights() -> CostWeights:
    """The one cost of every tuning and of the cost columns of the report.

    The tuner's :class:`~ca_tuner.scoring.cost.CostWeights` defaults (overshoot weight 0.2 s,
    saturation 0.02 s, steady-state error 1 s) with the overshoot allowance set to 0 instead of
    2 %: the paper's Table 5 claims no overshoot for its IT2-FLC, so the tuner is asked for the
    same on every controller.
    """
    return CostWeights(overshoot_allow=0.0)


# ------------------------------------------------------------------------------- helpers
def json_clean(obj: Any) -> Any:
    """JSON-safe copy: NaN -> None, +-inf -> 'inf' / '-inf', numpy -> plain."""
    return json_safe(obj)


def to_float(v: Any) -> float:
    """Read back a number written by :func:`json_clean` (None -> NaN, 'inf' -> inf)."""
    if v is None:
        return math.nan
    return float(v)


def fmt(v: Any, digits: int = 3, scale: float = 1.0) -> str:
    """A number for the Markdown tables."""
    if v is None:
        return 'n/a'
    x = float(v)
    if math.isnan(x):
        return 'n/a'
    if math.isinf(x):
        return 'inf' if x > 0 else '-inf'
    x *= scale
    if x == 0.0:
        return '0'
    if abs(x) >= 1e4 or abs(x) < 1e-3:
        return f'{x:.{digits - 1}e}'
    return f'{x:.{digits}g}'


def slot_key(ctype: str, structure: str, mode: str) -> str:
    """The key of a report slot, ``'<ctype>_<structure>_<mode>'`` (e.g. ``it2_pf_robust``)."""
    return f'{ctype}_{structure}_{mode}'


def slot_label(key: str) -> str:
    """The long label of a slot key for tables."""
    ctype, structure, mode = key.split('_')
    return f'{LABELS[ctype]}, {STRUCT_LABELS[structure]}, tuned {mode}'


def short_label(key: str) -> str:
    """The short label of a slot key for figure legends."""
    ctype, structure, _ = key.split('_')
    return f'{LABELS[ctype]} {_SHORT_STRUCT[structure]}'


_SHORT_STRUCT = {'paper': '(paper)', 'pf': '+PF', 'pfi': '+PF+I'}


def slot_variables(ctype: str, structure: str) -> list[str]:
    """The tuned variables of a slot: Kp, Kd, Ka; k_pf (structures ``'pf'``, ``'pfi'``) and Ki
    (``'pfi'``), whatever the type (``ctype`` is kept for the signature's callers)."""
    del ctype  # the same structure for every type
    names = ['Kp', 'Kd', 'Ka']
    if structure in ('pf', 'pfi'):
        names.append('k_pf')
    if structure == 'pfi':
        names.append('Ki')
    return names


def margin_slots(margins: bool | str) -> str:
    """The :data:`MARGIN_SLOTS` name of ``margins``: a name itself, or a bool (``True``: ``'all'``,
    ``False``: ``'none'``, as the boolean ``margins`` of earlier versions meant).

    Raises
    ------
    TunerError
        ``margins`` is neither a bool nor one of :data:`MARGIN_SLOTS`.
    """
    if isinstance(margins, bool):
        return 'all' if margins else 'none'
    if margins not in MARGIN_SLOTS:
        msg = f'margins={margins!r} is not a bool or one of {MARGIN_SLOTS!r}'
        raise TunerError(msg)
    return margins


def margin_constrained(structure: str, mode: str, slots: str = MARGIN_SLOTS[0]) -> bool:
    """Whether the slot of ``structure`` and ``mode`` is tuned with the margin constraints under
    the choice ``slots`` (one of :data:`MARGIN_SLOTS`; else :class:`TunerError`)."""
    slots = margin_slots(slots)
    if slots == 'all':
        return True
    if slots == 'none':
        return False
    return not (structure == 'paper' and mode == 'nominal')


def robust_plants(n: int) -> list[tuple[str, PlantParams]]:
    """``n`` of the 32 uncertainty corners, evenly strided (all of them for ``n >= 32``)."""
    allc = corners()
    if n >= len(allc):
        return allc
    stride = max(1, len(allc) // max(1, n))
    return allc[::stride][:n]


def metrics_of(res: ClosedLoopResult, b: int, step_time: float | None = None) -> StepMetrics:
    """Step metrics of batch member ``b`` (step at ``step_time`` [s], default detected)."""
    return step_metrics(res.t_s, res.setpoint_m[:, b], res.position_m[:, b], res.command_v[:, b],
                        saturated=res.saturated[:, b], step_time=step_time)


def member_cost(res: ClosedLoopResult, b: int, m: StepMetrics, weights: CostWeights) -> float:
    """Trajectory cost of batch member ``b`` with its metrics ``m`` [m^2 s]."""
    y = res.position_m[:, b]
    u = res.command_v[:, b]
    finite = bool(np.all(np.isfinite(y)) and np.all(np.isfinite(u)))
    c, _ = trajectory_cost(m, weights, run_s=float(res.t_s[-1] - res.t_s[0]),
                           hit_stop=bool(res.hit_stop[b]), finite=finite)
    return c


def run_configs(configs: dict[str, ControllerConfig], plants: Sequence[PlantParams],
                profile: Profile, t_end_s: float, disturbance: Disturbance | None = None,
                record: str = 'full') -> tuple[ClosedLoopResult, list[str], int]:
    """Every config on every plant in one batch; member ``i P + j``. Returns (result, keys, P)."""
    keys = list(configs)
    cfgs = [configs[k] for k in keys for _ in plants]
    pls = [p for _ in keys for p in plants]
    res = simulate_closed_loop(cfgs, pls, profile, t_end_s, disturbance=disturbance,
                               record='full' if record == 'full' else 'minimal')
    return res, keys, len(plants)


def spread(values: Sequence[float]) -> dict[str, float]:
    """``min``, ``median`` and ``max`` of ``values`` (an infinite value, e.g. a run that never
    settled, counts as such: ``max`` is inf if any value is). No values, or a NaN among them (a
    figure that is missing), make all three NaN: a spread over part of the runs would read as
    one over all of them."""
    a = np.asarray(values, dtype=float)
    if a.size == 0 or bool(np.isnan(a).any()):
        return {'min': math.nan, 'median': math.nan, 'max': math.nan}
    return {'min': float(np.min(a)), 'median': float(np.median(a)), 'max': float(np.max(a))}
