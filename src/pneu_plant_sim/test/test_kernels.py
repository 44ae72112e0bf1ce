"""Tests of pneu_plant_sim.kernels: the one compiled right-hand side against model.rhs."""

import numpy as np
import pytest

from pneu_plant_sim.kernels import rhs_compiled
from pneu_plant_sim.model import FD_MAX, rhs
from pneu_plant_sim.params import PlantParams, corners, sample, stack

#: typical magnitude of each derivative [m/s, m/s^2, Pa/s, Pa/s, m/s], the floor of the
#: relative comparison where a derivative is (nearly) zero
SCALE = np.array([1.0, 1e2, 1e7, 1e7, 1.0])


def _states(rng, n, params):
    """Random states, a quarter of them on the bounds (stops, Patm, Ps, spool stroke)."""
    x_stop = params.x_stop
    x = np.column_stack([rng.uniform(-1.05, 1.05, n) * x_stop, rng.uniform(-3, 3, n),
                         rng.uniform(0.9, 1.05, n) * params.Ps, rng.uniform(1.0e5, 5.2e5, n),
                         rng.uniform(-1.1, 1.1, n) * params.kv * params.u_max])
    edge = rng.random(n) < 0.25
    x[edge, 0] = np.where(rng.random(edge.sum()) < 0.5, x_stop[edge], -x_stop[edge])
    x[edge, 1] = 0.0
    low = rng.random(n) < 0.2
    x[low, 3] = params.Patm[low]
    top = rng.random(n) < 0.2
    x[top, 2] = params.Ps[top]
    return x


@pytest.mark.parametrize('sets', ['corners', 'random', 'leaky', 'supply'])
def test_compiled_rhs_equals_reference_rhs(sets):
    """Kernels' compiled RHS equals model.rhs to 1e-12 relative on random states and inputs
    ('supply': a supply reservoir, its pressure the sixth state, from Patm to Ps)."""
    rng = np.random.default_rng({'corners': 1, 'random': 2, 'leaky': 3, 'supply': 4}[sets])
    if sets == 'corners':
        plist = [p for _, p in corners()] * 40
    elif sets == 'random':
        plist = sample(1000, rng)
    elif sets == 'leaky':
        plist = [p.replace(x_leak=float(rng.uniform(0, 5e-5))) for p in sample(500, rng)]
    else:
        plist = [p.replace(supply_volume=float(10 ** rng.uniform(-5, -1)),
                           supply_conductance=float(10 ** rng.uniform(-8, -4)))
                 for p in sample(500, rng)]
    batch = stack(plist)
    x = _states(rng, len(batch), batch)
    scale = SCALE
    if sets == 'supply':
        pr = rng.uniform(0.2, 1.0, len(batch)) * batch.Ps
        pr[::5] = batch.Ps[::5]
        x = np.column_stack([x, pr])
        scale = np.append(SCALE, 1e7)
    u = rng.uniform(-15.0, 15.0, len(batch))
    fd = rng.uniform(-2e3, 2e3, len(batch))
    fd[::50] = 3.0 * FD_MAX
    ref = rhs(0.0, x, u, batch, fd)
    fast = rhs_compiled(x, u, fd, batch.derived_t)
    assert fast.shape == x.shape
    tol = 1e-12 * np.maximum(np.abs(ref), scale)
    bad = np.abs(fast - ref) > tol
    assert not bad.any(), (np.argwhere(bad)[:5], fast[bad][:5], ref[bad][:5])


def test_compiled_rhs_single_set_matches():
    """One nominal set at rest gives the reference derivatives too (valve closed: at rest)."""
    p = PlantParams.nominal()
    x = np.array([[0.0, 0.0, p.P0, p.P0, 0.0]])
    out = rhs_compiled(x, np.zeros(1), np.zeros(1), stack(p).derived_t)
    np.testing.assert_allclose(out, rhs(0.0, x, 0.0, p, 0.0), rtol=0, atol=1e-9)
