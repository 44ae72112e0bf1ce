"""Tests of ca_tuner.scoring.variables: set-shape variables, round trips, conflicts, type
checks, variable sets, default bounds, and the batched cost on shapes."""

from __future__ import annotations

import doctest
import itertools

import numpy as np
import pytest

from ca_tuner.errors import TunerError
from ca_tuner.optim.space import SearchSpace, Variable
from ca_tuner.scoring import variables
from ca_tuner.scoring.cost import CostWeights, make_cost, resolve_variable
from ca_tuner.scoring.variables import (
    SHAPE_VARIABLES,
    VARIABLE_SETS,
    VariableMap,
    expand_variables,
    resolve,
)
from ca_tuner.tuning.offline import DEFAULT_BOUNDS, offline_space
from it2flc_controller import PARAM_RANGES, ControllerConfig

BASE = ControllerConfig().to_params()
IT2_SHAPES = ['e_spread', 'e_sigma', 'e_fou', 'de_spread', 'de_sigma', 'de_fou']


def test_doctests() -> None:
    """The module's examples hold."""
    assert doctest.testmod(variables, raise_on_error=True).failed == 0


def test_shape_round_trip_named_config_named() -> None:
    """Round trip named -> config -> named: the values back, for the symmetric family."""
    vm = VariableMap(['KP', *IT2_SHAPES], 'it2')
    x = [7.0, 0.6, 0.35, 0.45, 1.3, 0.8, 0.0]
    cfg = ControllerConfig.from_params({**BASE, **vm.changes(x, BASE)})
    assert cfg.e_centers == pytest.approx((-0.6, 0.0, 0.6))
    assert cfg.e_sigma_lower == pytest.approx((0.35 * 0.55,) * 3)
    assert cfg.e_sigma_upper == pytest.approx((0.35 * 1.45,) * 3)
    assert cfg.de_sigma_lower == cfg.de_sigma_upper == pytest.approx((0.8,) * 3)
    assert vm.values(cfg.to_params()) == pytest.approx(x, rel=1e-12, abs=1e-15)
    assert vm.values(BASE) == pytest.approx([5.5, 1.0, 0.5, 0.2, 1.0, 0.5, 0.2])


def test_mid_and_outer_sigmas_and_kept_footprints() -> None:
    """sigma_mid / sigma_outer shape Medium and Low/High apart; each set keeps its footprint;
    an untouched array is not written."""
    base = {**BASE, 'e_sigma_lower': [0.3, 0.4, 0.5], 'e_sigma_upper': [0.5, 0.6, 0.7]}
    vm = VariableMap(['e_sigma_mid', 'e_sigma_outer'], 'it2')
    ch = vm.changes([1.0, 0.2], base)
    assert set(ch) == {'e_sigma_lower', 'e_sigma_upper'}
    lo, up = ch['e_sigma_lower'], ch['e_sigma_upper']
    mid = [0.5 * (a + b) for a, b in zip(lo, up)]
    fou = [(b - a) / (b + a) for a, b in zip(lo, up)]
    assert mid == pytest.approx([0.2, 1.0, 0.2])
    assert fou == pytest.approx([0.25, 0.2, 1 / 6])
    assert vm.values({**base, **ch}) == pytest.approx([1.0, 0.2])
    # only the fou: the mid sigmas of the base stay
    ch = VariableMap(['e_fou']).changes([0.0], base)
    assert ch['e_sigma_lower'] == ch['e_sigma_upper'] == pytest.approx([0.4, 0.5, 0.6])


def test_fields_and_shapes_combine_on_different_values() -> None:
    """An indexed field beside a set shape of another set or input: both applied."""
    vm = VariableMap(['e_sigma_upper[0]', 'e_sigma_mid', 'de_centers[1]', 'e_spread'])
    ch = vm.changes([0.9, 0.3, 0.05, 0.5], BASE)
    assert ch['e_sigma_upper'] == pytest.approx([0.9, 0.36, 0.6])
    assert ch['e_sigma_lower'] == pytest.approx([0.4, 0.24, 0.4])
    assert ch['de_centers'] == [-1.0, 0.05, 1.0] and ch['e_centers'] == [-0.5, 0.0, 0.5]
    assert vm.fields == ('e_sigma_upper', 'e_sigma_lower', 'de_centers', 'e_centers')


@pytest.mark.parametrize('a, b, what', [
    ('kp', 'Kp', 'kp'),
    ('e_spread', 'e_centers[0]', 'e_centers[0]'),
    ('e_centers', 'e_spread', 'e_centers[0], e_centers[1], e_centers[2]'),
    ('e_sigma', 'e_sigma_mid', 'e_sigma_lower[1], e_sigma_upper[1]'),
    ('e_fou', 'e_sigma_upper[2]', 'e_sigma_upper[2]'),
    ('de_sigma_outer', 'de_sigma_lower', 'de_sigma_lower[0], de_sigma_lower[2]'),
])
def test_conflicts_name_both(a: str, b: str, what: str) -> None:
    """Two variables that set the same value: a TunerError naming both and the value."""
    with pytest.raises(TunerError) as err:
        VariableMap([a, b])
    assert str(err.value) == (f'decision variables {a!r} and {b!r} set {what} twice: tune one '
                              'of them')
    with pytest.raises(TunerError, match='twice'):
        make_cost(SearchSpace([Variable(a, 0.1, 0.9), Variable(b, 0.1, 0.9)]))


def test_type_checks() -> None:
    """t1 refuses the footprint, pid every set shape; it2 takes all."""
    VariableMap(IT2_SHAPES, 'it2')
    VariableMap(['e_spread', 'e_sigma', 'de_sigma_mid'], 't1')
    with pytest.raises(TunerError, match="'e_fou': controller_type 't1' has no footprint of "
                                         'uncertainty .* tune e_sigma'):
        VariableMap(['kp', 'e_fou'], 't1')
    with pytest.raises(TunerError, match="'de_spread': controller_type 'pid' has no fuzzy sets"):
        VariableMap(['de_spread'], 'pid')
    with pytest.raises(TunerError, match='no footprint'):
        make_cost(offline_space(['e_fou']), ControllerConfig(controller_type='t1'))


def test_resolve_errors() -> None:
    """Unknown names list the fields, shapes and sets; shapes take no index; resolve_variable
    stays the field resolver."""
    with pytest.raises(TunerError, match="'e_spred' is not a numeric ControllerConfig field nor "
                                         'a set-shape variable.*it2_shapes'):
        resolve('e_spred')
    with pytest.raises(TunerError, match='set-shape variable, no index'):
        resolve('e_sigma[1]')
    with pytest.raises(TunerError, match="'E_FOU' is a set-shape variable writing "
                                         r"\['e_sigma_lower', 'e_sigma_upper'\]"):
        resolve_variable('E_FOU')
    assert resolve('De_Fou').shape is SHAPE_VARIABLES['de_fou']


def test_unrepresentable_arrays_are_errors() -> None:
    """Asymmetric centres or sets of different sigmas cannot be read as symmetric shapes."""
    asym = {**BASE, 'e_centers': [-1.0, 0.1, 1.0], 'de_sigma_lower': [0.4, 0.3, 0.4],
            'levels_lower': [-1.0, -0.5, 0.0, 0.5, 0.9]}
    with pytest.raises(TunerError, match=r"'e_spread' needs symmetric centres \(-s, 0, s\) of "
                                         r'e_centers; the parameters have e_centers=\[-1.0, 0.1, '
                                         r'1.0\]: tune the indexed fields'):
        VariableMap(['e_spread']).values(asym)
    with pytest.raises(TunerError, match="'de_sigma' needs one mid sigma"):
        VariableMap(['de_sigma']).values(asym)
    with pytest.raises(TunerError, match="'de_fou' needs one footprint"):
        VariableMap(['de_fou']).values(asym)
    with pytest.raises(TunerError, match="'levels_lower' needs equal elements"):
        VariableMap(['levels_lower']).values(asym)
    # what the asymmetric arrays leave representable is read
    assert VariableMap(['de_sigma_mid', 'e_sigma', 'e_centers[1]']).values(asym) == \
        pytest.approx([0.45, 0.5, 0.1])
    with pytest.raises(KeyError):
        VariableMap(['e_spread']).values({'kp': 1.0})


def test_variable_sets() -> None:
    """Sets expand in place; shapes follows the type; pid is for the PID only."""
    assert expand_variables(['it2_shapes']) == ['kp', 'kd', 'ka', *IT2_SHAPES]
    assert expand_variables(['T1_SHAPES', 'k_pf']) == [
        'kp', 'kd', 'ka', 'e_spread', 'e_sigma', 'de_spread', 'de_sigma', 'k_pf']
    assert expand_variables(['Kp', 'Kd', 'Ka', 'shapes'], 'it2') == ['Kp', 'Kd', 'Ka',
                                                                      *IT2_SHAPES]
    assert expand_variables(['pid'], 'pid') == ['kp', 'kd', 'ki', 'tau_d']
    assert expand_variables(['gains']) == list(VARIABLE_SETS['gains'])
    with pytest.raises(TunerError, match="'shapes' depends on the controller type"):
        expand_variables(['shapes'])
    with pytest.raises(TunerError, match="controller_type 'pid' has no fuzzy sets"):
        expand_variables(['shapes'], 'pid')
    with pytest.raises(TunerError, match="is for controller_type 'pid', not 'it2'"):
        expand_variables(['pid'], 'it2')
    for name, members in VARIABLE_SETS.items():  # every set is a valid space of defaults
        ctype = 'pid' if name == 'pid' else name.split('_')[0] if '_' in name else 'it2'
        space = offline_space(list(members))
        VariableMap(members, ctype)
        base = ControllerConfig(controller_type=ctype).to_params()
        assert space.contains(VariableMap(members).values(base)), name


def test_default_bounds_valid_under_param_ranges() -> None:
    """Every corner of the default shape boxes (and the centre) gives a valid config, for both
    inputs at once; the controller defaults lie inside."""
    names = ['e_spread', 'e_sigma_mid', 'e_sigma_outer', 'e_fou', 'de_spread', 'de_sigma',
             'de_fou']
    space = offline_space(names)
    assert [v.log for v in space.variables] == [True, True, True, False, True, True, False]
    vm = VariableMap(names, 'it2')
    lo, hi = space.bounds[:, 0], space.bounds[:, 1]
    for corner in itertools.product(*zip(lo, hi)):
        ControllerConfig.from_params({**BASE, **vm.changes(corner, BASE)})
    assert space.contains(vm.values(BASE))
    for name, v in SHAPE_VARIABLES.items():
        assert DEFAULT_BOUNDS[name] == (v.lower, v.upper, v.log)
        assert v.valid.min <= v.lower < v.upper <= v.valid.max
    # the valid ranges keep every written sigma inside PARAM_RANGES for any fou <= 0.9
    rng = PARAM_RANGES['e_sigma_lower']
    m = SHAPE_VARIABLES['e_sigma'].valid
    assert m.min * (1 - 0.9) >= rng.min and m.max * (1 + 0.9) <= rng.max
    assert DEFAULT_BOUNDS['tau_d'][0] >= PARAM_RANGES['tau_d'].min
    with pytest.raises(TunerError, match="bounds \\[0.0, 0.5\\] of 'e_spread' leave the valid"):
        offline_space(['e_spread'], {'e_spread': (0.0, 0.5)})


def test_batch_cost_on_shapes_and_infeasible_candidates() -> None:
    """The batched cost applies shapes; a candidate that inverts the footprint or the centres
    costs 2 failure without a simulation, the others are scored."""
    space = SearchSpace([Variable('e_spread', 0.1, 2.0), Variable('e_fou', -0.5, 0.9),
                         Variable('de_centers[0]', -2.0, 0.5)])
    cost = make_cost(space, t_end_s=0.3)
    cfg = cost.config_for([0.7, 0.5, -1.0])
    assert cfg.e_centers == (-0.7, 0.0, 0.7) and cfg.e_sigma_lower == pytest.approx((0.25,) * 3)
    ev = cost.evaluate(np.array([[0.7, 0.5, -1.0], [0.7, -0.5, -1.0], [0.7, 0.2, 0.3]]))
    fail = CostWeights().failure
    assert ev.cost[0] < fail and ev.configs[0] == cfg
    assert ev.configs[1] is None and ev.configs[2] is None
    assert ev.cost[1] == ev.cost[2] == 2.0 * fail
    with pytest.raises(TunerError, match='sigma_lower.*above'):
        cost.config_for([0.7, -0.5, -1.0])
    with pytest.raises(TunerError, match='strictly increasing'):
        cost.config_for([0.7, 0.2, 0.3])
