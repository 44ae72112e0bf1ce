"""Tests of the interval type-2 Gaussian sets."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from it2flc_controller.errors import FuzzyError
from it2flc_controller.fuzzy.sets import GaussianUncertainMean, GaussianUncertainStd, IT2Set


def test_std_set_values_match_formula():
    """Uncertain-std grades equal the two Gaussians (upper uses the larger sigma)."""
    s = GaussianUncertainStd(0.5, 0.2, 0.4)
    x = 0.9
    assert s.upper(x) == pytest.approx(math.exp(-0.5 * (0.4 / 0.4) ** 2))
    assert s.lower(x) == pytest.approx(math.exp(-0.5 * (0.4 / 0.2) ** 2))
    assert s.upper(0.5) == 1.0 and s.lower(0.5) == 1.0


def test_std_set_scalar_returns_float_and_array_returns_array():
    """Scalars give floats, arrays give arrays of the same shape."""
    s = GaussianUncertainStd(0.0, 0.3, 0.5)
    assert isinstance(s.upper(0.1), float)
    x = np.linspace(-1, 1, 12).reshape(3, 4)
    assert s.lower(x).shape == (3, 4)
    assert isinstance(s, IT2Set)


@given(st.floats(-5, 5), st.floats(0.01, 2), st.floats(0, 2), st.floats(-10, 10))
def test_std_set_lower_below_upper(m, sl, extra, x):
    """0 <= lower <= upper <= 1 everywhere."""
    s = GaussianUncertainStd(m, sl, sl + extra)
    lo, up = s.lower(x), s.upper(x)
    assert 0.0 <= lo <= up <= 1.0


def test_std_set_equal_sigmas_is_type1():
    """Equal sigmas give identical upper and lower MFs."""
    s = GaussianUncertainStd(0.1, 0.3, 0.3)
    x = np.linspace(-2, 2, 41)
    np.testing.assert_array_equal(s.lower(x), s.upper(x))


def test_std_set_rejects_lower_above_upper():
    """sigma_lower > sigma_upper would put the lower MF above the upper MF."""
    with pytest.raises(FuzzyError, match=r"sigma_lower=0\.5 above sigma_upper=0\.4"):
        GaussianUncertainStd(0.0, 0.5, 0.4)


def test_std_set_rejects_nonpositive_and_nan():
    """Zero sigma and NaN parameters are refused, naming the value."""
    with pytest.raises(FuzzyError, match=r"sigma_lower=0\.0 must be > 0"):
        GaussianUncertainStd(0.0, 0.0, 0.4)
    with pytest.raises(FuzzyError, match=r"mean=nan is not finite"):
        GaussianUncertainStd(float('nan'), 0.1, 0.4)
    with pytest.raises(FuzzyError, match=r"mean='a' is not a real number"):
        GaussianUncertainStd('a', 0.1, 0.4)  # type: ignore[arg-type]


def test_set_rejects_nan_input():
    """A NaN input raises rather than returning a NaN grade."""
    s = GaussianUncertainStd(0.0, 0.3, 0.5)
    with pytest.raises(FuzzyError, match=r"contains NaN"):
        s.upper(float('nan'))


def test_set_infinite_input_gives_zero():
    """+-inf lie outside every Gaussian: grade 0."""
    s = GaussianUncertainMean(-0.1, 0.1, 0.3)
    assert s.upper(math.inf) == 0.0 and s.lower(-math.inf) == 0.0


def test_mean_set_upper_is_one_on_interval():
    """Uncertain-mean upper MF is 1 on [m1, m2] and the outer flanks elsewhere."""
    s = GaussianUncertainMean(-0.2, 0.3, 0.5)
    np.testing.assert_array_equal(s.upper(np.array([-0.2, 0.0, 0.3])), [1.0, 1.0, 1.0])
    assert s.upper(-0.7) == pytest.approx(math.exp(-0.5))
    assert s.upper(0.8) == pytest.approx(math.exp(-0.5))


def test_mean_set_lower_is_farther_gaussian():
    """Uncertain-mean lower MF is the Gaussian whose mean is farther from x."""
    s = GaussianUncertainMean(-0.2, 0.3, 0.5)
    assert s.lower(-0.2) == pytest.approx(math.exp(-0.5 * (0.5 / 0.5) ** 2))
    assert s.lower(0.3) == pytest.approx(math.exp(-0.5))
    assert s.lower(0.05) == pytest.approx(math.exp(-0.5 * (0.25 / 0.5) ** 2))


@given(st.floats(-3, 3), st.floats(0, 2), st.floats(0.05, 2), st.floats(-10, 10))
def test_mean_set_lower_below_upper(m1, width, sigma, x):
    """0 <= lower <= upper <= 1 for uncertain-mean sets."""
    s = GaussianUncertainMean(m1, m1 + width, sigma)
    assert 0.0 <= s.lower(x) <= s.upper(x) <= 1.0


def test_mean_set_rejects_lower_above_upper():
    """mean_lower > mean_upper is refused."""
    with pytest.raises(FuzzyError, match=r"mean_lower=0\.3 above mean_upper=0\.1"):
        GaussianUncertainMean(0.3, 0.1, 0.2)
    with pytest.raises(FuzzyError, match=r"sigma=-1\.0 must be > 0"):
        GaussianUncertainMean(0.0, 0.1, -1.0)
