"""Tests of the warm start and trust region (ca_tuner.optim.trust) for every method.

The region's arithmetic (relative bounds, an incumbent at 0, clipping, widening up to the whole
box), then for every method: the incumbent is the first candidate evaluated, no evaluated
candidate ever lies outside the region in force, the region widens only when the incumbent
improves, and a run resumed from a JSON checkpoint ends bit for bit where the uninterrupted one
does.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from ca_tuner.errors import TunerError
from ca_tuner.optim.methods import METHODS, make_solver, optimize, solver_from_state
from ca_tuner.optim.space import SearchSpace, Variable
from ca_tuner.optim.trust import TrustRegion, TrustRegionSolver, warm_start_solver

SPACE = SearchSpace([Variable('kp', 0.5, 50.0, log=True), Variable('ka', 1.0, 100.0, log=True),
                     Variable('k_pf', 0.0, 0.1)])
INCUMBENT = np.array([5.0, 12.0, 0.0])
KW: dict[str, dict[str, Any]] = {
    'ca': {'population': 6, 'iterations': 6},
    'random': {'population': 6, 'iterations': 5},
    'de': {'population': 6, 'iterations': 7},
    'cmaes': {'population': 6, 'iterations': 8},
    'bo': {'population': 4, 'iterations': 6},
}


def far_cost(x: np.ndarray) -> np.ndarray:
    """Minimum at the box corner kp = 50, ka = 1, k_pf = 0.1: far outside the region."""
    return ((np.log10(x[:, 0]) - np.log10(50.0)) ** 2 + np.log10(x[:, 1]) ** 2
            + (x[:, 2] - 0.1) ** 2 * 100.0)


def incumbent_best(x: np.ndarray) -> np.ndarray:
    """Minimum at the incumbent itself: nothing ever improves on it."""
    return np.sum((SPACE.to_internal(x) - SPACE.to_internal(INCUMBENT)) ** 2, axis=1)


class Recorder:
    """Drives a warm-started solver, recording each batch with the region in force."""

    def __init__(self, solver: TrustRegionSolver, fun: Callable[[np.ndarray], np.ndarray]
                 ) -> None:
        self.solver, self.fun = solver, fun
        self.batches: list[np.ndarray] = []
        self.regions: list[np.ndarray] = []
        self.radii: list[float] = []

    def run(self, batches: int | None = None) -> None:
        n = 0
        while not self.solver.done and (batches is None or n < batches):
            self.regions.append(self.solver.region.bounds())
            self.radii.append(self.solver.region.radius)
            x = self.solver.ask()
            self.batches.append(x)
            self.solver.tell(x, self.fun(x))
            n += 1


# ------------------------------------------------------------------------------- the region
def test_region_bounds_relative_clipped_and_at_zero() -> None:
    """+-30 % of each value; clipped to the box; a linear variable at 0 gets 30 % of 10 % of
    its range."""
    region = TrustRegion(SPACE, INCUMBENT, radius=0.3)
    np.testing.assert_allclose(region.bounds(), [[3.5, 6.5], [8.4, 15.6], [0.0, 0.003]])
    near_edge = TrustRegion(SPACE, [45.0, 1.2, 0.05], radius=0.3)
    np.testing.assert_allclose(near_edge.bounds(), [[31.5, 50.0], [1.0, 1.56],
                                                    [0.035, 0.065]])
    assert region.contains(INCUMBENT) and not region.contains([6.6, 12.0, 0.0])
    np.testing.assert_allclose(region.project([[100.0, 1.0, 0.05]]), [[6.5, 8.4, 0.003]])
    wide = TrustRegion(SPACE, INCUMBENT, radius=0.3, zero_fraction=1.0)
    assert wide.bounds()[2].tolist() == pytest.approx([0.0, 0.03])


def test_region_widens_only_on_improvement_up_to_the_box() -> None:
    """The incumbent's cost comes from the first batch; a better candidate moves the region to
    it and widens it x1.5; a worse batch changes nothing; the radius stops at the whole box."""
    region = TrustRegion(SPACE, INCUMBENT, radius=0.3, widen=1.5)
    with pytest.raises(TunerError, match='must hold its incumbent'):
        region.observe([[6.0, 12.0, 0.0]], [1.0])
    assert not region.observe([INCUMBENT, [6.0, 12.0, 0.0]], [1.0, 2.0])
    assert region.incumbent_cost == 1.0 and region.radius == 0.3
    assert not region.observe([[4.0, 10.0, 0.001]], [1.0])  # equal is no improvement
    better = np.array([6.0, 13.0, 0.002])
    assert region.observe([[4.0, 10.0, 0.001], better], [3.0, 0.5])
    np.testing.assert_array_equal(region.incumbent, better)
    assert region.radius == pytest.approx(0.45) and region.n_improved == 1
    np.testing.assert_allclose(region.bounds()[0], [6.0 * 0.55, 6.0 * 1.45])
    cost = 0.5
    while not region.covers_space:
        cost /= 2.0
        assert region.observe([better], [cost])
    assert region.n_improved < 20
    np.testing.assert_array_equal(region.bounds(), SPACE.bounds)
    radius = region.radius
    region.observe([better], [cost / 2.0])
    assert region.radius == radius  # capped at the whole box


def test_region_state_round_trip_and_bad_settings() -> None:
    region = TrustRegion(SPACE, INCUMBENT, radius=0.2, widen=2.0)
    region.observe([INCUMBENT, [5.5, 12.0, 0.001]], [2.0, 1.0])
    clone = TrustRegion.from_state(SPACE, json.loads(json.dumps(region.state_dict())))
    np.testing.assert_array_equal(clone.bounds(), region.bounds())
    assert clone.incumbent_cost == 1.0 and clone.n_improved == 1
    with pytest.raises(TunerError, match=r'incumbent kp = 80.0 lies outside the bounds'):
        TrustRegion(SPACE, [80.0, 12.0, 0.0])
    with pytest.raises(TunerError, match='trust region radius must be in'):
        TrustRegion(SPACE, INCUMBENT, radius=0.0)
    with pytest.raises(TunerError, match='widening factor must be in'):
        TrustRegion(SPACE, INCUMBENT, widen=0.5)


# ----------------------------------------------------------------------- every method
@pytest.mark.parametrize('method', METHODS)
def test_warm_start_stays_in_the_region(method: str) -> None:
    """With the optimum far outside: the incumbent is the first candidate evaluated, the first
    batch lies in the initial region, every batch in the region in force when it was asked,
    and the region moved only after improvements; the result is an evaluated candidate."""
    solver = warm_start_solver(method, SPACE, INCUMBENT, radius=0.3, rng=3, **KW[method])
    rec = Recorder(solver, far_cost)
    rec.run()
    np.testing.assert_array_equal(rec.batches[0][0], INCUMBENT)
    for x, b in zip(rec.batches, rec.regions, strict=True):
        assert np.all(x >= b[:, 0]) and np.all(x <= b[:, 1]), (method, x, b)
    np.testing.assert_allclose(rec.regions[0], [[3.5, 6.5], [8.4, 15.6], [0.0, 0.003]])
    res = solver.result()
    evaluated = np.vstack(rec.batches)
    assert res.nfev == evaluated.shape[0]
    assert any(np.array_equal(res.x, row) for row in evaluated)
    assert res.fun == pytest.approx(float(np.min(far_cost(evaluated))), rel=0, abs=0)
    assert res.fun < far_cost(INCUMBENT[None, :])[0]
    assert solver.region.n_improved >= 1 and solver.region.radius > 0.3
    # it went further than the initial region allows, but never beyond what it earned
    assert not TrustRegion(SPACE, INCUMBENT, radius=0.3).contains(evaluated)


@pytest.mark.parametrize('method', METHODS)
def test_region_does_not_grow_without_improvement(method: str) -> None:
    """When nothing beats the incumbent the region never moves: every candidate of the whole
    run lies within +-30 % of it."""
    solver = warm_start_solver(method, SPACE, INCUMBENT, radius=0.3, rng=1, **KW[method])
    rec = Recorder(solver, incumbent_best)
    rec.run()
    assert set(rec.radii) == {0.3}
    region = TrustRegion(SPACE, INCUMBENT, radius=0.3)
    assert region.contains(np.vstack(rec.batches))
    np.testing.assert_array_equal(solver.result().x, INCUMBENT)
    assert solver.result().fun == 0.0


def test_methods_are_seeded_with_the_incumbent() -> None:
    """CA and BO: the first batch is the incumbent and points of the region; DE: its initial
    population; CMA-ES: the mean, evaluated first; random: uniform in the region (not piled
    on its faces)."""
    region = TrustRegion(SPACE, INCUMBENT)
    for method in ('ca', 'bo', 'de'):
        solver = warm_start_solver(method, SPACE, INCUMBENT, rng=0, **KW[method])
        first = solver.inner.ask()
        np.testing.assert_allclose(first[0], INCUMBENT, rtol=1e-12)
        assert region.contains(first), method
    cma = warm_start_solver('cmaes', SPACE, INCUMBENT, rng=0, population=50)
    first = cma.inner.ask()
    np.testing.assert_allclose(first[0], INCUMBENT, rtol=1e-12)
    assert cma.inner.state_dict()['config']['evaluate_x0'] is True
    rnd = warm_start_solver('random', SPACE, INCUMBENT, rng=0, population=200, iterations=2)
    rnd.tell(rnd.ask(), np.ones(200))
    x = rnd.ask()
    b = region.bounds()
    inside = np.all((x > b[:, 0] + 1e-9) & (x < b[:, 1] - 1e-9), axis=1)
    assert inside.mean() > 0.95


@pytest.mark.parametrize('method', METHODS)
@pytest.mark.parametrize('stop_after', [1, 3])
def test_warm_start_resumes_to_the_uninterrupted_result(method: str, stop_after: int) -> None:
    """N batches, JSON checkpoint, resume: the same batches (incl. the region's moves) and the
    uninterrupted result bit for bit, also through optimize(state=...)."""
    full = warm_start_solver(method, SPACE, INCUMBENT, rng=11, **KW[method])
    ref = Recorder(full, far_cost)
    ref.run()
    part = warm_start_solver(method, SPACE, INCUMBENT, rng=11, **KW[method])
    cut = Recorder(part, far_cost)
    cut.run(stop_after)
    text = json.dumps(part.state_dict(), allow_nan=False)
    del part
    resumed = solver_from_state(json.loads(text))
    assert isinstance(resumed, TrustRegionSolver)
    cut.solver = resumed
    cut.run()
    assert len(cut.batches) == len(ref.batches)
    for x, y in zip(cut.batches, ref.batches, strict=True):
        np.testing.assert_array_equal(x, y)
    a, b = resumed.result(), full.result()
    np.testing.assert_array_equal(a.x, b.x)
    assert (a.fun, a.nfev, a.nit, a.message, a.history) == (b.fun, b.nfev, b.nit, b.message,
                                                            b.history)
    again = optimize(far_cost, SPACE, state=json.loads(text))
    np.testing.assert_array_equal(again.x, b.x)
    assert again.history == b.history


def test_resume_with_a_pending_batch() -> None:
    """A checkpoint between ask and tell asks the same (projected) batch again."""
    solver = warm_start_solver('cmaes', SPACE, INCUMBENT, rng=2, **KW['cmaes'])
    Recorder(solver, far_cost).run(2)
    pending = solver.ask()
    clone = solver_from_state(json.loads(json.dumps(solver.state_dict())))
    np.testing.assert_array_equal(clone.ask(), pending)


def test_optimize_with_incumbent_and_misuse() -> None:
    """optimize(incumbent=...) is the warm start; its errors name the problem."""
    res = optimize(far_cost, SPACE, method='ca', incumbent=INCUMBENT, trust_radius=0.1,
                   rng=0, population=4, iterations=2)
    assert res.nfev == 12
    with pytest.raises(TunerError, match='not from x0'):
        warm_start_solver('ca', SPACE, INCUMBENT, x0=INCUMBENT)
    with pytest.raises(TunerError, match='need an incumbent'):
        optimize(far_cost, SPACE, trust_radius=0.3)
    solver = warm_start_solver('random', SPACE, INCUMBENT, rng=0, population=3, iterations=1)
    with pytest.raises(TunerError, match='without a pending ask'):
        solver.tell(np.zeros((3, 3)), np.zeros(3))
    x = solver.ask()
    with pytest.raises(TunerError, match='not the one asked'):
        solver.tell(x * 1.01, np.zeros(3))
    with pytest.raises(TunerError, match="'de' takes 1 .* or 6"):
        make_solver('de', SPACE, x0=[INCUMBENT, INCUMBENT], population=6, iterations=2)


def test_wrapper_clips_a_method_that_ignores_the_region() -> None:
    """A method asking over the whole box (random search, clipped): every evaluated candidate
    is still inside the region, and the method is told exactly its own batch."""
    inner = make_solver('random', SPACE, rng=4, population=50, iterations=3)
    solver = TrustRegionSolver(inner, TrustRegion(SPACE, INCUMBENT))
    rec = Recorder(solver, incumbent_best)
    rec.run()
    evaluated = np.vstack(rec.batches)
    assert TrustRegion(SPACE, INCUMBENT).contains(evaluated)
    assert inner.nfev == 200 == evaluated.shape[0]
    assert not TrustRegion(SPACE, INCUMBENT).contains(inner.result().x)  # its own point
