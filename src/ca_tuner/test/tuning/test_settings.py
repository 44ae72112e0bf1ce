"""Tests of the online tuner's settings and its retry of invalid episodes (no ROS)."""

from __future__ import annotations

import array
import doctest
from typing import Any

import pytest

from ca_tuner.errors import TunerError
from ca_tuner.tuning import settings
from ca_tuner.tuning.episode_monitor import SafetyLimits
from ca_tuner.tuning.settings import (
    DOUBLE_ARRAY,
    PARAMS,
    POSITIVE,
    Invalid,
    candidate_values,
    check_settings,
    gains_locked_reason,
    plain_params,
    retry_invalid,
    safety_limits,
    solver_kwargs,
)


def _defaults(**changes: Any) -> dict[str, Any]:
    values = {name: [] if default is DOUBLE_ARRAY else default
              for name, (default, _) in PARAMS.items()}
    values.update(changes)
    return values


def test_doctests() -> None:
    assert doctest.testmod(settings).failed == 0


def test_defaults_are_valid() -> None:
    s = check_settings(_defaults())
    assert s['namespaces'] == ['']
    assert s['space'].names == ('kp', 'kd', 'ka')
    assert safety_limits(s) == SafetyLimits()


def test_method_and_solver_kwargs() -> None:
    """method: ca by default, every method accepted, an unknown one named; the solver
    keywords carry the CA's options only for the CA."""
    s = check_settings(_defaults())
    assert s['method'] == 'ca'
    assert solver_kwargs(s, [[5.0, 0.1, 12.0]]) == {
        'population': 20, 'iterations': 50, 'rng': 0, 'x0': [[5.0, 0.1, 12.0]],
        'alpha': 0.3, 'beta': 0.5, 'acceptance': 0.35}
    for method in ('de', 'random', 'cmaes', 'bo'):
        kw = solver_kwargs(check_settings(_defaults(method=method, seed=4)))
        assert kw == {'population': 20, 'iterations': 50, 'rng': 4, 'x0': None}
    with pytest.raises(TunerError, match="method 'pso' is not one of"):
        check_settings(_defaults(method='pso'))


def test_reevaluate_setting() -> None:
    """reevaluate: off (absent from the solver keywords) by default, passed on when > 0,
    refused when negative."""
    assert check_settings(_defaults())['reevaluate'] == 0
    kw = solver_kwargs(check_settings(_defaults(method='cmaes', reevaluate=2)))
    assert kw['reevaluate'] == 2
    with pytest.raises(TunerError, match='reevaluate -1 must be >= 0'):
        check_settings(_defaults(reevaluate=-1))


def test_namespaces_normalized_and_distinct() -> None:
    assert check_settings(_defaults(namespaces=['a/', '/b', '/']))['namespaces'] == \
        ['/a', '/b', '']
    for bad in ([], ['/a', 'a']):
        with pytest.raises(TunerError, match='namespaces must be distinct and not empty'):
            check_settings(_defaults(namespaces=bad))


@pytest.mark.parametrize('change', [{'storage': 'rosbag'}, {'cost': 'itae'}])
def test_unknown_storage_or_cost(change: dict[str, str]) -> None:
    with pytest.raises(TunerError, match='unknown'):
        check_settings(_defaults(**change))


@pytest.mark.parametrize('name', POSITIVE)
@pytest.mark.parametrize('value', [0.0, -1.0, float('nan'), float('inf')])
def test_positive(name: str, value: float) -> None:
    with pytest.raises(TunerError, match=f'{name} = .* must be positive'):
        check_settings(_defaults(**{name: value}))


@pytest.mark.parametrize('change', [{'max_retries': -1}, {'population': 1},
                                    {'iterations': -1}])
def test_counts(change: dict[str, int]) -> None:
    with pytest.raises(TunerError, match='must be >= 0, population'):
        check_settings(_defaults(**change))


def test_bounds() -> None:
    s = check_settings(_defaults(variables=['kp', 'kd'], lower_bounds=[1.0, 0.01],
                                 upper_bounds=[10.0, 0.5]))
    assert s['space'].bounds.tolist() == [[1.0, 10.0], [0.01, 0.5]]
    for lo, hi in (([1.0], [10.0, 0.5]), ([1.0], [10.0])):
        with pytest.raises(TunerError, match='need one value per variable'):
            check_settings(_defaults(variables=['kp', 'kd'], lower_bounds=lo, upper_bounds=hi))


def test_plain_params_and_candidate_values() -> None:
    params = plain_params({'kp': 5.0, 'e_sigma_upper': array.array('d', [0.1, 0.2]),
                           'pair': (1, 2)})
    assert params == {'kp': 5.0, 'e_sigma_upper': [0.1, 0.2], 'pair': [1, 2]}
    assert candidate_values(('kp', 'e_sigma_upper[1]'), params) == [5.0, 0.2]


def test_retry_invalid_reruns_until_valid() -> None:
    results = iter([Invalid('late step'), Invalid('gap'), 'scored'])
    reruns: list[tuple[str, int]] = []
    out = retry_invalid(lambda: next(results), 3, where='/a',
                        on_retry=lambda why, n: reruns.append((why, n)))
    assert out == 'scored'
    assert reruns == [('late step', 1), ('gap', 2)]


def test_retry_invalid_gives_up() -> None:
    calls: list[int] = []

    def attempt() -> Invalid:
        calls.append(1)
        return Invalid(f'invalid: try {len(calls)}')
    with pytest.raises(TunerError,
                       match=r'^/: 3 invalid episodes in a row, last: invalid: try 3$'):
        retry_invalid(attempt, 2, where='/')
    assert len(calls) == 3
    with pytest.raises(TunerError, match='1 invalid episodes in a row'):
        retry_invalid(lambda: Invalid('x'), 0, where='/b')


def test_gains_locked_reason_names_each_locked_axis() -> None:
    """Only a controller that reports gains_locked = True stops the tuner; the error names
    every such axis (the root as '/') and none of the others."""
    assert gains_locked_reason({'': False, '/b': None}) is None  # None: not declared
    reason = gains_locked_reason({'': True, '/b': False, '/c': True})
    assert reason is not None
    assert reason.startswith("axis '/', '/c': gains locked: its controller was started with "
                             'gains_locked = true')
    assert "'/b'" not in reason and 'gains_locked:=false' in reason


def _warm_file(tmp_path: Any, **params: Any) -> str:
    import yaml

    from it2flc_controller import ControllerConfig

    values = {**ControllerConfig().to_params(), **params}
    path = tmp_path / 'controller.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': values}}))
    return str(path)


def test_warm_start_settings(tmp_path: Any) -> None:
    """warm_start: the file's values are the incumbent; the margin check is on with it by
    default ('auto'), off without it; the solver keywords carry the incumbent, not x0."""
    from ca_tuner.scoring.margins import MarginLimits

    path = _warm_file(tmp_path, kp=13.07, kd=0.1515, ka=3.86)
    s = check_settings(_defaults(warm_start=path, trust_region=0.2))
    assert s['incumbent'] == [13.07, 0.1515, 3.86]
    assert s['warm_start_params']['kp'] == 13.07
    assert s['margin_limits'] == MarginLimits()
    kw = solver_kwargs(s, [[5.0, 0.1, 12.0]])
    assert 'x0' not in kw
    assert (kw['incumbent'], kw['trust_radius'], kw['trust_widen']) == (
        [13.07, 0.1515, 3.86], 0.2, 1.5)
    assert check_settings(_defaults())['margin_limits'] is None  # cold: auto is off
    assert check_settings(_defaults(warm_start=path, margin_check='off'))['margin_limits'] is None
    on = check_settings(_defaults(margin_check='on', min_gain_margin_db=4.0))['margin_limits']
    assert on == MarginLimits(min_gain_margin_db=4.0)


def test_warm_start_errors_name_the_file_and_value(tmp_path: Any) -> None:
    missing = str(tmp_path / 'none.yaml')
    outside = _warm_file(tmp_path, kp=80.0)
    cases = [
        ({'warm_start': missing}, f"warm_start: cannot read parameter file '{missing}'"),
        ({'warm_start': outside}, f"warm-start file '{outside}': kp = 80.0 lies outside the "
                                  'search space bounds [0.5, 50.0] 1/m'),
        ({'trust_widen': 0.5}, 'trust_widen = 0.5 must be at least 1'),
        ({'margin_check': 'maybe'}, "margin_check 'maybe' is not one of"),
        ({'margin_check': 'on', 'min_gain_margin_db': -1.0},
         'MarginLimits.min_gain_margin_db=-1.0 must be'),
    ]
    for change, match in cases:
        with pytest.raises(TunerError) as err:
            check_settings(_defaults(**change))
        assert match in str(err.value), (change, str(err.value))
    partial = tmp_path / 'partial.yaml'
    partial.write_text('/**:\n  ros__parameters:\n    kp: 3.0\n    ka: 9.0\n')
    with pytest.raises(TunerError, match=f"warm-start file '{partial}' has no value for the "
                                         "tuned variable 'kd'"):
        check_settings(_defaults(warm_start=str(partial)))


def test_online_checks_refuse_a_failing_incumbent_and_warn_on_other_params(tmp_path: Any
                                                                          ) -> None:
    """Before any episode: an incumbent that fails the margins is an error (exit 2), unless the
    check is off; a file whose other parameters differ from the controller's is a warning."""
    from ca_tuner.tuning.warm_start import online_checks
    from it2flc_controller import ControllerConfig

    base = ControllerConfig().to_params()
    # kp 5, kd 0.1, ka 12 (the former IT2 defaults): worst-corner gain margin 4.43 dB
    failing = check_settings(_defaults(warm_start=_warm_file(tmp_path, tau_d=0.004, kp=5.0,
                                                             kd=0.1, ka=12.0)))
    checks = online_checks(failing, base)
    assert checks.precheck is not None and checks.error is not None
    assert 'fails the margin check (margins: gain margin 4.43 dB < 6 dB' in checks.error
    assert checks.warnings == [f"warm start {failing['warm_start']!r}: the controller runs other "
                               "values than the file for ['tau_d'] (the file is read only for "
                               "['kp', 'kd', 'ka'])"]
    off = online_checks(check_settings(_defaults(warm_start=failing['warm_start'],
                                                 margin_check='off')), base)
    assert off.precheck is None and off.error is None
    passing = check_settings(_defaults(warm_start=_warm_file(tmp_path, kp=13.07, kd=0.1515,
                                                             ka=3.86)))
    ok = online_checks(passing, base)
    assert ok.error is None and ok.warnings == [] and ok.precheck is not None
    cold = online_checks(check_settings(_defaults()), base)
    assert cold == (None, None, [])


def test_variable_sets_and_shape_variables() -> None:
    """The variables parameter takes variable sets (expanded, the bounds one per expanded
    variable) and set-shape variables; 'shapes' needs the controller type; conflicts fail."""
    s = check_settings(_defaults(variables=['it2_shapes']))
    assert s['space'].names == ('kp', 'kd', 'ka', 'e_spread', 'e_sigma', 'e_fou', 'de_spread',
                                'de_sigma', 'de_fou')
    assert s['space'].bounds[3].tolist() == [0.25, 2.0]
    s = check_settings(_defaults(variables=['kp', 'e_fou'], lower_bounds=[1.0, 0.1],
                                 upper_bounds=[10.0, 0.5]))
    assert s['space'].bounds.tolist() == [[1.0, 10.0], [0.1, 0.5]]
    with pytest.raises(TunerError, match="'shapes' depends on the controller type"):
        check_settings(_defaults(variables=['kp', 'shapes']))
    with pytest.raises(TunerError, match="'e_sigma' and 'e_sigma_upper\\[0\\]' set "
                                         'e_sigma_upper\\[0\\] twice'):
        check_settings(_defaults(variables=['e_sigma', 'e_sigma_upper[0]']))


def test_warm_start_recovers_shape_variables(tmp_path: Any) -> None:
    """A warm-start file with symmetric arrays gives the set-shape variables' values (at a
    bound too); asymmetric arrays are an error naming the file, variable and arrays."""
    path = _warm_file(tmp_path, kp=7.0, e_centers=[-0.6, 0.0, 0.6],
                      e_sigma_lower=[0.1, 0.1, 0.1], e_sigma_upper=[0.3, 0.3, 0.3],
                      de_centers=[-2.0, 0.0, 2.0])
    s = check_settings(_defaults(variables=['kp', 'e_spread', 'e_sigma', 'e_fou', 'de_spread'],
                                 margin_check='off'))
    assert s['incumbent'] is None
    s = check_settings(_defaults(variables=['kp', 'e_spread', 'e_sigma', 'e_fou', 'de_spread'],
                                 warm_start=path, margin_check='off'))
    assert s['incumbent'] == pytest.approx([7.0, 0.6, 0.2, 0.5, 2.0], rel=1e-12)
    assert s['incumbent'][4] == 2.0  # de_spread at its upper bound
    bad = _warm_file(tmp_path, e_centers=[-1.0, 0.0, 0.8])
    with pytest.raises(TunerError, match=f"warm-start file '{bad}': 'e_spread' needs symmetric "
                                         'centres'):
        check_settings(_defaults(variables=['e_spread'], warm_start=bad))


def test_online_checks_refuse_variables_the_type_lacks(tmp_path: Any) -> None:
    """Before any episode: e_fou on a 't1' controller, a set shape on a 'pid', or (cold start)
    current arrays a set shape cannot represent are errors naming them."""
    from ca_tuner.tuning.warm_start import online_checks
    from it2flc_controller import ControllerConfig

    s = check_settings(_defaults(variables=['it2_shapes']))
    t1 = ControllerConfig(controller_type='t1').to_params()
    checks = online_checks(s, t1)
    assert checks.error is not None and "'e_fou': controller_type 't1' has no footprint" in \
        checks.error
    pid = ControllerConfig(controller_type='pid').to_params()
    error = online_checks(check_settings(_defaults(variables=['de_sigma'])), pid).error
    assert error is not None and "controller_type 'pid' has no fuzzy sets" in error
    asym = {**ControllerConfig().to_params(), 'de_centers': [-1.0, 0.2, 1.0]}
    error = online_checks(s, asym).error
    assert error is not None and error.startswith("the controller's current parameters: "
                                                  "'de_spread' needs symmetric centres")
    assert online_checks(s, ControllerConfig().to_params()).error is None
    assert online_checks(check_settings(_defaults(variables=['t1_shapes'])), t1).error is None
