"""Tests of ca_tuner.optim.space and ca_tuner.errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ca_tuner.errors import BagError, TunerError
from ca_tuner.optim.space import (
    DEFAULT_IT2FLC_BOUNDS,
    SearchSpace,
    Variable,
    default_it2flc_space,
)


def _space() -> SearchSpace:
    return SearchSpace([Variable('a', -1.0, 2.0), Variable('b', 0.1, 10.0, 'V', log=True)])


def test_errors_hierarchy() -> None:
    """BagError is a TunerError is a ValueError."""
    assert issubclass(TunerError, ValueError)
    assert issubclass(BagError, TunerError)


def test_variable_validation_errors() -> None:
    """Bad names and bounds raise TunerError naming the value."""
    with pytest.raises(TunerError, match="non-empty string, got ''"):
        Variable('', 0.0, 1.0)
    with pytest.raises(TunerError, match='lower < upper, got lower=1.0, upper=1.0'):
        Variable('a', 1.0, 1.0)
    with pytest.raises(TunerError, match="upper bound of 'a' must be finite, got inf"):
        Variable('a', 0.0, math.inf)
    with pytest.raises(TunerError, match="must be a number, got '1'"):
        Variable('a', '1', 2.0)  # type: ignore[arg-type]
    with pytest.raises(TunerError, match="log variable 'a' needs lower > 0, got lower=0.0"):
        Variable('a', 0.0, 1.0, log=True)


def test_space_validation_errors() -> None:
    """Empty spaces, non-Variable items and duplicate names raise."""
    with pytest.raises(TunerError, match='at least one variable'):
        SearchSpace([])
    with pytest.raises(TunerError, match='must be Variable records'):
        SearchSpace([('a', 0.0, 1.0)])  # type: ignore[list-item]
    with pytest.raises(TunerError, match=r"duplicated: \['a'\]"):
        SearchSpace([Variable('a', 0.0, 1.0), Variable('a', 0.0, 2.0)])


def test_space_bounds_and_order() -> None:
    """Bounds follow the variable order and are read-only."""
    space = _space()
    assert space.names == ('a', 'b')
    assert space.n == len(space) == 2
    np.testing.assert_array_equal(space.bounds, [[-1.0, 2.0], [0.1, 10.0]])
    np.testing.assert_allclose(space.internal_bounds, [[-1.0, 2.0], [-1.0, 1.0]])
    with pytest.raises(ValueError, match='read-only'):
        space.bounds[0, 0] = 5.0


def test_space_clip_contains_and_dicts() -> None:
    """clip, contains, to_dict and from_dict round-trip."""
    space = _space()
    np.testing.assert_array_equal(space.clip([[-5.0, 50.0], [0.5, 1.0]]),
                                  [[-1.0, 10.0], [0.5, 1.0]])
    assert space.contains([0.0, 1.0])
    assert not space.contains([[0.0, 1.0], [3.0, 1.0]])
    d = space.to_dict([0.5, 2.0])
    assert d == {'a': 0.5, 'b': 2.0}
    np.testing.assert_array_equal(space.from_dict(d), [0.5, 2.0])


def test_space_conversion_errors() -> None:
    """Wrong shapes, non-finite values and wrong dict keys raise TunerError."""
    space = _space()
    with pytest.raises(TunerError, match=r'expected shape \(2,\) or \(k, 2\), got \(3,\)'):
        space.clip([1.0, 2.0, 3.0])
    with pytest.raises(TunerError, match='must be finite'):
        space.clip([math.nan, 1.0])
    with pytest.raises(TunerError, match=r"missing \['b'\], unknown \['c'\]"):
        space.from_dict({'a': 1.0, 'c': 2.0})
    with pytest.raises(TunerError, match='must be numbers'):
        space.from_dict({'a': 1.0, 'b': 'x'})
    with pytest.raises(TunerError, match='one candidate'):
        space.to_dict([[1.0, 2.0]])


def test_space_internal_round_trip() -> None:
    """Log variables search in log10; from_internal inverts to_internal."""
    space = _space()
    x = np.array([[0.5, 0.1], [2.0, 10.0], [-1.0, 1.0]])
    z = space.to_internal(x)
    np.testing.assert_allclose(z[:, 1], [-1.0, 1.0, 0.0])
    np.testing.assert_allclose(space.from_internal(z), x, rtol=1e-14)


def test_space_list_round_trip_and_equality() -> None:
    """to_list / from_list rebuild an equal space."""
    space = _space()
    again = SearchSpace.from_list(space.to_list())
    assert again == space
    assert hash(again) == hash(space)
    with pytest.raises(TunerError, match='cannot build a search space'):
        SearchSpace.from_list([{'name': 'a'}])


def test_default_it2flc_space() -> None:
    """Kp, Kd, Ka with per-variable bounds containing the paper's Table 4 gains."""
    space = default_it2flc_space()
    assert space.names == ('Kp', 'Kd', 'Ka')
    assert space.contains([3.999, 0.629, 6.899])
    np.testing.assert_array_equal(space.bounds, list(DEFAULT_IT2FLC_BOUNDS.values()))
    narrowed = default_it2flc_space({'Kd': (0.2, 3.0)})
    assert narrowed.variables[1] == Variable('Kd', 0.2, 3.0, 's/m')
    with pytest.raises(TunerError, match=r"unknown IT2-FLC gains \['Kx'\]"):
        default_it2flc_space({'Kx': (0.0, 1.0)})
