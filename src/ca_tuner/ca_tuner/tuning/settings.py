"""Settings of the online ``tuner`` and its retry of invalid episodes (no ``rclpy``).

:data:`PARAMS` names the tuner node's parameters with default and description (units in the
text); :func:`check_settings` validates their values (a :class:`~ca_tuner.errors.TunerError`
naming the bad one) and builds the search space; :func:`gains_locked_reason` tells which axes
refuse every gain change (a controller started with ``gains_locked``: nothing to tune);
:func:`rest_criterion` says when an axis without a reset service is at rest;
:func:`retry_invalid` runs an episode again while it reports itself invalid (:class:`Invalid`),
at most ``max_retries`` times.
"""

from __future__ import annotations

import array
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple, TypeVar

from ca_tuner.bags.io import STORAGES
from ca_tuner.errors import TunerError
from ca_tuner.optim.methods import check_method
from ca_tuner.optim.trust import DEFAULT_RADIUS, DEFAULT_WIDEN
from ca_tuner.scoring.margins import MarginLimits
from ca_tuner.scoring.variables import expand_variables
from ca_tuner.tuning.episode_monitor import SafetyLimits
from ca_tuner.tuning.offline import load_params_yaml, offline_space
from ca_tuner.tuning.online import COSTS
from ca_tuner.tuning.rest import RestCriterion
from ca_tuner.tuning.warm_start import candidate_values, margin_check_on, warm_start_point

T = TypeVar('T')


class _DoubleArray:
    """Marker of a parameter that is an array of doubles, empty by default."""

    def __repr__(self) -> str:
        return 'DOUBLE_ARRAY'


#: default of a double-array parameter (empty; the node declares it by type)
DOUBLE_ARRAY = _DoubleArray()

#: name -> (default, description with unit)
PARAMS: dict[str, tuple[Any, str]] = {
    'namespaces': ([''], "axes used in parallel, each with plant_sim + controller ('' = root)"),
    'output_dir': ('out/tuner', 'run folder: bags, checkpoint, controller.yaml, summary.json'),
    'method': ('ca', "optimizer: 'ca' (cultural algorithm), 'de', 'random', 'cmaes' or 'bo' "
                     '(Bayesian optimization, TPE); the same budget for each'),
    'population': (20, 'candidates per generation (CA population size p) [-] (Table 3: 20)'),
    'iterations': (50, 'generations after the first [-] (Table 3: 50)'),
    'alpha': (0.3, 'CA step scale relative to the normative interval [-] (Table 3: 0.3)'),
    'beta': (0.5, 'CA probability of situational influence per variable [-] (Table 3: 0.5)'),
    'acceptance': (0.35, 'CA accepted fraction of the population [-] (Table 3: 0.35)'),
    'seed': (0, 'random seed of the optimizer [-]'),
    'reevaluate': (0, 'noisy episodes: re-evaluations of the incumbent per generation after the '
                      'first [-]; the best gains are then the candidate of lowest mean cost '
                      'over >= 2 episodes (0: off, the lowest single episode)'),
    'variables': (['kp', 'kd', 'ka'], 'controller parameters to tune (e.g. e_sigma_upper[1]), '
                                      'set-shape variables (e_spread, e_sigma, e_fou, de_...) '
                                      'or variable sets (gains, it2_shapes, t1_shapes, pid)'),
    'lower_bounds': (DOUBLE_ARRAY, 'lower bounds per variable, unit of each parameter '
                                   '(empty: defaults)'),
    'upper_bounds': (DOUBLE_ARRAY, 'upper bounds per variable, unit of each parameter '
                                   '(empty: defaults)'),
    'include_current': (True, "the controllers' current values are candidate 0 of generation 0"),
    'start_m': (0.0, 'position held before the step (the plant reset position) [m]'),
    'step_m': (0.1, 'step size [m]'),
    'hold_s': (0.2, 'hold before the step, not scored [s, state time]'),
    'episode_s': (1.0, 'recorded and scored time after the step [s, state time]'),
    'storage': ('mcap', "bag storage: 'mcap' or 'sqlite3'"),
    'cost': ('ise', "'ise' (paper eq 20) or 'penalized' (tune_offline's default weights)"),
    'failure_cost': (1.0e3, 'cost of a failed episode, x1..x2 graded [m^2 s]'),
    'end_stop_m': (0.25, 'end stops at +-end_stop_m; reaching one fails the episode [m]'),
    'max_error_m': (0.05, 'safety: abort if |r - y| exceeds |step_m| + this [m]'),
    'min_pressure_pa': (0.9e5, 'safety: abort below this chamber pressure [Pa abs]'),
    'max_pressure_pa': (8.0e5, 'safety: abort above this chamber pressure [Pa abs]'),
    'max_saturated_s': (0.5, 'safety: abort after this long saturated without a break [s]'),
    'episode_timeout_s': (60.0, 'abort an episode after this wall time [s]'),
    'setpoint_timeout_s': (0.5, 'rerun an episode if the controller takes a setpoint change '
                                'later than this [s, state time]'),
    'settle_timeout_s': (2.0, 'before the reset, wait this long at most for the axis to rest '
                              'at start_m [s, wall]'),
    'rest_band_m': (RestCriterion.band_m, 'axis without a reset service: before the step the '
                                          'axis rests within this of start_m [m]'),
    'rest_speed_m_s': (RestCriterion.speed_m_s, '... slower than this [m/s]'),
    'rest_time_s': (RestCriterion.time_s, '... for this long without a break [s, state time]; '
                                          'not at rest within settle_timeout_s: the episode is '
                                          'run again'),
    'max_gap_s': (0.02, 'rerun an episode whose recorded states have a longer gap [s]'),
    'max_retries': (3, 'reruns of an invalid episode before the tuner gives up [-]'),
    'axis_timeout_s': (30.0, 'wait this long for each axis to come up [s, wall]'),
    'warm_start': ('', "parameter file (e.g. tune_offline's controller.yaml) whose values of the "
                       'variables are the incumbent: evaluated first, seeding the method, inside '
                       'a trust region; empty: a cold start'),
    'trust_region': (DEFAULT_RADIUS, 'warm start: relative half width of the trust region around '
                                     'the incumbent [-] (0.3: +-30 %; a linear variable near 0: '
                                     'that share of a tenth of its range)'),
    'trust_widen': (DEFAULT_WIDEN, 'warm start: factor on the trust region radius each time the '
                                   'incumbent improves, up to the whole box [-]'),
    'margin_check': ('auto', "refuse without an episode a candidate whose linear margins miss "
                             "the limits: 'on', 'off' or 'auto' (on with a warm start)"),
    'min_phase_margin_deg': (MarginLimits.min_phase_margin_deg,
                             'margin check: phase margin at every plant [deg]'),
    'min_gain_margin_db': (MarginLimits.min_gain_margin_db,
                           'margin check: gain margin at every plant [dB]'),
    'min_delay_margin_s': (MarginLimits.min_delay_margin_s,
                           'margin check: delay margin at every plant [s]'),
    'min_nominal_phase_margin_deg': (MarginLimits.min_nominal_phase_margin_deg,
                                     'margin check: phase margin at the nominal plant [deg]'),
}

#: the margin limits among :data:`PARAMS` (fields of MarginLimits)
MARGIN_PARAMS = ('min_phase_margin_deg', 'min_gain_margin_db', 'min_delay_margin_s',
                 'min_nominal_phase_margin_deg')

#: parameters that must be finite and positive
POSITIVE = ('hold_s', 'episode_s', 'episode_timeout_s', 'axis_timeout_s', 'failure_cost',
            'end_stop_m', 'max_error_m', 'max_saturated_s', 'setpoint_timeout_s',
            'settle_timeout_s', 'max_gap_s', 'trust_region', 'rest_band_m', 'rest_speed_m_s',
            'rest_time_s')


def check_settings(values: Mapping[str, Any]) -> dict[str, Any]:
    """The tuner's settings from the parameter ``values`` (every name of :data:`PARAMS`; an
    empty array as ``[]``), checked.

    Namespaces are normalized to ``'/name'`` (``''`` for the root); keys added: ``'space'``,
    the search space of ``variables`` (variable sets expanded,
    :func:`ca_tuner.scoring.variables.expand_variables`; the bounds one per expanded
    variable) with the bounds given, or the defaults of
    :func:`~ca_tuner.tuning.offline.offline_space` when both bound arrays are empty;
    ``'incumbent'`` (the warm start's values of the variables, or None) and
    ``'warm_start_params'`` (the file's parameters, or None); ``'margin_limits'``
    (:class:`~ca_tuner.scoring.margins.MarginLimits` when the margin pre-check is on, else
    None).

    Raises
    ------
    TunerError
        Naming the bad value: an unknown method, repeated or no namespaces, unknown storage
        or cost, a non-positive time or limit of :data:`POSITIVE`, ``max_retries < 0``,
        ``iterations < 0``, ``population < 2``, ``reevaluate < 0``, bounds not one per
        variable; an unknown variable, two that set the same value, the set ``shapes`` (it
        needs the controller type: name ``it2_shapes`` or ``t1_shapes``); a warm-start file
        that cannot be read, lacks a variable, holds a value outside the bounds or arrays a
        set-shape variable cannot represent; a trust region radius <= 0 or widening factor < 1;
        an unknown ``margin_check`` or a negative margin limit.
    """
    s = {name: values[name] for name in PARAMS}
    check_method(s['method'])
    s['namespaces'] = ['/' + n.strip('/') if n.strip('/') else '' for n in s['namespaces']]
    if not s['namespaces'] or len(set(s['namespaces'])) != len(s['namespaces']):
        raise TunerError(f"namespaces must be distinct and not empty, got {s['namespaces']!r}")
    if s['storage'] not in STORAGES or s['cost'] not in COSTS:
        raise TunerError(f"storage {s['storage']!r} (one of {sorted(STORAGES)}) or cost "
                         f"{s['cost']!r} (one of {sorted(COSTS)}) unknown")
    for name in POSITIVE:
        if not (math.isfinite(s[name]) and s[name] > 0.0):
            raise TunerError(f'{name} = {s[name]!r} must be positive')
    if s['reevaluate'] < 0:
        raise TunerError(f"reevaluate {s['reevaluate']!r} must be >= 0")
    if s['max_retries'] < 0 or s['population'] < 2 or s['iterations'] < 0:
        raise TunerError(f"max_retries {s['max_retries']!r} and iterations "
                         f"{s['iterations']!r} must be >= 0, population "
                         f"{s['population']!r} >= 2")
    # variable sets (it2_shapes, t1_shapes, gains, pid) expanded; 'shapes' needs the type,
    # which only the axes tell (the type check itself: online_checks)
    names = expand_variables(list(s['variables']))
    lo, hi = list(s['lower_bounds']), list(s['upper_bounds'])
    if len(lo) != len(hi) or (lo and len(lo) != len(names)):
        raise TunerError(f'lower_bounds {lo!r} and upper_bounds {hi!r} need one value per '
                         f'variable {names!r} (or both empty for the defaults)')
    bounds = dict(zip(names, zip(lo, hi, strict=True), strict=True)) if lo else None
    s['space'] = offline_space(names, bounds)
    s['incumbent'] = s['warm_start_params'] = None
    if s['warm_start']:
        try:
            s['warm_start_params'] = load_params_yaml(s['warm_start'])
        except TunerError as err:
            raise TunerError(f'warm_start: {err}') from err
        s['incumbent'] = warm_start_point(s['warm_start_params'], s['space'],
                                          s['warm_start']).tolist()
    if not (math.isfinite(s['trust_widen']) and s['trust_widen'] >= 1.0):
        raise TunerError(f"trust_widen = {s['trust_widen']!r} must be at least 1")
    s['margin_limits'] = None
    if margin_check_on(s['margin_check'], s['incumbent'] is not None):
        s['margin_limits'] = MarginLimits(**{k: s[k] for k in MARGIN_PARAMS})
    return s


def solver_kwargs(settings: Mapping[str, Any],
                  x0: Sequence[Sequence[float]] | None = None) -> dict[str, Any]:
    """Keywords of :func:`ca_tuner.optim.methods.optimize` for checked ``settings``:
    population, iterations, the seed as rng, ``x0`` (the first candidates; the CMA-ES mean),
    and for ``method='ca'`` alpha, beta and acceptance (the other methods do not take them).
    With a warm start: ``incumbent``, ``trust_radius`` and ``trust_widen`` instead of ``x0``
    (the warm start seeds the method itself, so ``x0``, e.g. the current gains, is left out).
    ``reevaluate`` when it is > 0.
    """
    kw: dict[str, Any] = {'population': settings['population'],
                          'iterations': settings['iterations'], 'rng': settings['seed'],
                          'x0': None if x0 is None else [list(row) for row in x0]}
    if settings.get('incumbent') is not None:
        del kw['x0']
        kw.update(incumbent=list(settings['incumbent']), trust_radius=settings['trust_region'],
                  trust_widen=settings['trust_widen'])
    if settings['method'] == 'ca':
        kw.update(alpha=settings['alpha'], beta=settings['beta'],
                  acceptance=settings['acceptance'])
    if settings.get('reevaluate', 0) > 0:
        kw['reevaluate'] = settings['reevaluate']
    return kw


def safety_limits(settings: Mapping[str, Any]) -> SafetyLimits:
    """The episode safety limits of checked ``settings``."""
    return SafetyLimits(settings['max_error_m'], settings['min_pressure_pa'],
                        settings['max_pressure_pa'], settings['max_saturated_s'])


def rest_criterion(settings: Mapping[str, Any]) -> RestCriterion:
    """When an axis without a reset service is at rest before a step, from checked
    ``settings``."""
    return RestCriterion(settings['rest_band_m'], settings['rest_speed_m_s'],
                         settings['rest_time_s'])


def plain_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """Parameter values with arrays (rclpy gives ``array.array``) as lists."""
    return {k: list(v) if isinstance(v, (array.array, tuple)) else v for k, v in params.items()}


def gains_locked_reason(locked: Mapping[str, Any]) -> str | None:
    """The error naming the axes whose controller has its gains locked, or None if none has.

    ``locked`` maps each axis namespace (``''`` for the root) to the value of its controller's
    parameter ``gains_locked``: ``True`` refuses every gain change, so no episode could tune
    that axis; ``False`` or ``None`` (not declared: an older controller or another driver's)
    does not.

    >>> gains_locked_reason({'/a': False, '/b': None}) is None
    True
    >>> gains_locked_reason({'/a': True, '': False})  # doctest: +ELLIPSIS
    "axis '/a': gains locked: its controller was started with gains_locked = true ..."
    """
    axes = [ns or '/' for ns, value in locked.items() if value is True]
    if not axes:
        return None
    which = ', '.join(repr(ns) for ns in axes)
    return (f'axis {which}: gains locked: its controller was started with gains_locked = true '
            'and refuses every gain change, so there is nothing to tune; restart it with '
            '-p gains_locked:=false or leave the axis out of namespaces')


class Invalid(NamedTuple):
    """An episode that says nothing about the gains, and why (to be run again)."""

    reason: str


def retry_invalid(attempt: Callable[[], T | Invalid], max_retries: int, *, where: str,
                  on_retry: Callable[[str, int], None] | None = None) -> T:
    """Call ``attempt()`` until it returns something other than :class:`Invalid`, at most
    ``1 + max_retries`` times; before each rerun ``on_retry(reason, rerun)`` (rerun counts
    from 1), e.g. to log and delete the partial bag.

    Raises
    ------
    TunerError
        Every attempt was invalid: ``'<where>: <n> invalid episodes in a row, last: <reason>'``.

    >>> results = iter([Invalid('late step'), 'scored'])
    >>> retry_invalid(lambda: next(results), 3, where='/a')
    'scored'
    """
    why = ''
    for n in range(1 + max_retries):
        if n and on_retry is not None:
            on_retry(why, n)
        out = attempt()
        if not isinstance(out, Invalid):
            return out
        why = out.reason
    raise TunerError(f'{where}: {1 + max_retries} invalid episodes in a row, last: {why}')


__all__ = ['DOUBLE_ARRAY', 'MARGIN_PARAMS', 'PARAMS', 'POSITIVE', 'Invalid', 'candidate_values',
           'check_settings', 'gains_locked_reason', 'plain_params', 'retry_invalid',
           'safety_limits', 'solver_kwargs']
