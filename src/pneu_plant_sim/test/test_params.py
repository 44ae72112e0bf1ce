"""Tests of pneu_plant_sim.params (Table 1 values, omitted values, ranges, corners)."""

import dataclasses
import doctest
import math

import numpy as np
import pytest

import pneu_plant_sim.disturbance
import pneu_plant_sim.driver.latency
import pneu_plant_sim.driver.lockstep
import pneu_plant_sim.driver.watchdog
import pneu_plant_sim.flow
import pneu_plant_sim.integrate
import pneu_plant_sim.linear
import pneu_plant_sim.params
import pneu_plant_sim.sensor
from pneu_plant_sim.errors import PlantError
from pneu_plant_sim.flow import c1_constant, flow_ratio_factor, kf_for_flow_gain, null_pressure
from pneu_plant_sim.params import (
    CF_NOMINAL,
    FIELD_NAMES,
    PARAM_RANGES,
    UNCERTAIN,
    ParamArrays,
    PlantParams,
    corners,
    sample,
    stack,
)


def test_nominal_table1_values():
    """Nominal fields carry Table 1 values converted to SI."""
    p = PlantParams.nominal()
    assert (p.M, p.b, p.A, p.R, p.T) == (1.91, 70.0, 10.6e-4, 287.0, 300.0)
    assert (p.kv, p.tau_v, p.gamma, p.alpha) == (0.25e-3, 4.2e-3, 1.4, 0.89)
    assert p.V10 == p.V20 == 2.64e-4
    assert p.x_stop == 0.25 and p.u_max == 10.0 and p.Pcr == 0.2
    assert PlantParams() == p


def test_nominal_null_pressure_balances_supply_and_exhaust():
    """P0 is where supply inflow equals exhaust outflow, and is Table 1's 3.7 bar."""
    p = PlantParams.nominal()
    inflow = p.Ps * flow_ratio_factor(p.P0 / p.Ps, p.Pcr, p.lin_width)
    outflow = p.P0 * flow_ratio_factor(p.Patm / p.P0, p.Pcr, p.lin_width)
    assert inflow == pytest.approx(outflow, rel=1e-12)
    assert p.P0 == pytest.approx(3.7e5, rel=1e-3)


def test_nominal_kf_gives_table1_flow_gain():
    """Kf reproduces Cf = C1 Kf Ps phi(P0/Ps)/sqrt(T) = 13.6 kg/(s m) by the analytic formula."""
    p = PlantParams.nominal()
    phi = float(flow_ratio_factor(p.P0 / p.Ps, p.Pcr, p.lin_width))
    cf = c1_constant(p.gamma, p.R) * p.Kf * p.Ps * phi / math.sqrt(p.T)
    assert cf == pytest.approx(CF_NOMINAL, rel=1e-12)
    assert p.Kf == pytest.approx(0.015809, rel=1e-4)
    assert kf_for_flow_gain(8.0, p.Ps, p.P0) == pytest.approx(p.Kf * 8.0 / 13.6, rel=1e-12)


def test_null_pressure_rejects_bad_pressures():
    """null_pressure refuses Patm >= Ps."""
    with pytest.raises(PlantError, match=r'Patm=600000\.0'):
        null_pressure(5e5, 6e5)


def test_param_ranges_cover_every_field():
    """PARAM_RANGES names every field and contains the nominal value."""
    p = PlantParams.nominal()
    assert set(PARAM_RANGES) == set(FIELD_NAMES)
    for name, (lo, hi) in PARAM_RANGES.items():
        assert lo <= getattr(p, name) <= hi, name
    for name, (lo, hi) in UNCERTAIN.items():
        assert PARAM_RANGES[name][0] <= lo < hi <= PARAM_RANGES[name][1], name


@pytest.mark.parametrize('name, value', [
    ('M', -1.0), ('b', 1e9), ('tau_v', 0.0), ('Ps', math.inf), ('Kf', math.nan),
    ('V_dead', 0.0), ('lin_width', 0.5)])
def test_validate_rejects_out_of_range(name, value):
    """Validate names the offending field and value."""
    bad = dataclasses.replace(PlantParams.nominal(), **{name: value})
    with pytest.raises(PlantError, match=rf'^{name} = {value!r} '):
        bad.validate()


@pytest.mark.parametrize('changes, pattern', [
    ({'P0': 6.0e5}, r'P0 = 600000\.0 must lie in'),
    ({'x_init': 0.3}, r'x_init = 0\.3 lies beyond'),
    ({'V_dead': 3.0e-4}, r'V_dead = 0\.0003 must be below'),
])
def test_validate_rejects_inconsistent_fields(changes, pattern):
    """Validate checks the relations between fields."""
    with pytest.raises(PlantError, match=pattern):
        dataclasses.replace(PlantParams.nominal(), **changes).validate()


def test_validate_rejects_non_number():
    """A string or a bool is not a parameter value."""
    with pytest.raises(PlantError, match=r"M = '1' is not a real number"):
        dataclasses.replace(PlantParams.nominal(), M='1').validate()
    with pytest.raises(PlantError, match=r'b = True is not a real number'):
        dataclasses.replace(PlantParams.nominal(), b=True).validate()


def test_replace_validates_and_rejects_unknown():
    """Replace applies valid changes and refuses unknown names."""
    assert PlantParams.nominal().replace(M=2.0).M == 2.0
    with pytest.raises(PlantError, match=r"unknown plant parameter\(s\) \['mass'\]"):
        PlantParams.nominal().replace(mass=2.0)
    with pytest.raises(PlantError, match=r'M = 0\.0 '):
        PlantParams.nominal().replace(M=0.0)


def test_corners_are_32_named_extremes():
    """Corners gives all 2^5 min/max combinations with unique names."""
    cs = corners()
    assert len(cs) == 32 and len({n for n, _ in cs}) == 32
    name, p = cs[0]
    assert name == 'M- b- tau_v- Kf- x_init-'
    assert (p.M, p.b, p.tau_v) == (1.81, 60.0, 3.6e-3)
    name, p = cs[-1]
    assert name == 'M+ b+ tau_v+ Kf+ x_init+'
    assert (p.M, p.b, p.tau_v, p.Kf) == (2.01, 80.0, 5.0e-3, PlantParams.nominal().Kf)
    for name, p in cs:
        for field in UNCERTAIN:
            sign = name.split(field)[1][0]
            assert getattr(p, field) == UNCERTAIN[field]['-+'.index(sign)]


def test_corners_span_table1_volumes_and_flow_gain():
    """x_init spans V1 = 1.32..3.96e-4 m^3 and Kf spans Cf = 8..13.6 kg/(s m)."""
    p = PlantParams.nominal()
    lo, hi = UNCERTAIN['x_init']
    assert p.V10 + p.A * lo == pytest.approx(1.32e-4, rel=1e-12)
    assert p.V10 + p.A * hi == pytest.approx(3.96e-4, rel=1e-12)
    assert UNCERTAIN['Kf'][0] / UNCERTAIN['Kf'][1] == pytest.approx(8.0 / 13.6, rel=1e-12)


def test_sample_is_seeded_and_inside_ranges():
    """The same seed gives the same sets, all inside UNCERTAIN."""
    a = sample(50, 7)
    b = sample(50, np.random.default_rng(7))
    assert a == b and a != sample(50, 8)
    for p in a:
        for name, (lo, hi) in UNCERTAIN.items():
            assert lo <= getattr(p, name) <= hi
    assert sample(0, 1) == []


def test_sample_rejects_bad_n():
    """N must be a non-negative integer."""
    with pytest.raises(PlantError, match=r'got -1'):
        sample(-1, 0)
    with pytest.raises(PlantError, match=r'got 2\.5'):
        sample(2.5, 0)


def test_stack_shapes_and_rows():
    """Stack builds (B,) arrays and row(i) gives back the i-th set."""
    ps = sample(5, 3)
    arr = stack(ps)
    assert isinstance(arr, ParamArrays) and len(arr) == arr.size == 5
    for name in FIELD_NAMES:
        assert getattr(arr, name).shape == (5,)
    assert arr.derived.shape[0] == 5 and arr.derived_t.shape[1] == 5
    assert [arr.row(i) for i in range(5)] == ps
    assert len(stack(PlantParams.nominal())) == 1


def test_stack_rejects_empty_and_foreign_items():
    """Stack refuses an empty list and non-PlantParams items."""
    with pytest.raises(PlantError, match=r'at least one PlantParams, got \[\]'):
        stack([])
    with pytest.raises(PlantError, match=r"item 1 is not PlantParams: 'x'"):
        stack([PlantParams.nominal(), 'x'])


@pytest.mark.parametrize('module', [
    pneu_plant_sim.params, pneu_plant_sim.flow, pneu_plant_sim.integrate, pneu_plant_sim.linear,
    pneu_plant_sim.disturbance, pneu_plant_sim.sensor, pneu_plant_sim.driver.watchdog,
    pneu_plant_sim.driver.lockstep, pneu_plant_sim.driver.latency])
def test_module_docstring_examples(module):
    """The doctest examples of the core modules hold."""
    result = doctest.testmod(module)
    assert result.failed == 0 and result.attempted > 0
