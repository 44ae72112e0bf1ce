"""Tests of the methods beside the CA (ca_tuner.optim.methods): random, de, cmaes, bo.

For each: convergence on a shifted sphere (cmaes, bo; de and random equal their baseline
functions), same seed -> same result, resume from a JSON checkpoint equal to the uninterrupted
run bit for bit (also with a pending batch), every asked candidate inside the bounds, misuse.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from ca_tuner.errors import TunerError
from ca_tuner.optim.baselines import de_search, random_search
from ca_tuner.optim.common import Solver
from ca_tuner.optim.methods import METHODS, check_method, make_solver, optimize, solver_from_state
from ca_tuner.optim.space import SearchSpace, Variable
from ca_tuner.records import TuneResult

NEW = ('random', 'de', 'cmaes', 'bo')
CENTRE = np.array([1.234, -2.5, 0.7])


def box(n: int, half: float) -> SearchSpace:
    """Symmetric box [-half, half]^n."""
    return SearchSpace(Variable(f'x{i}', -half, half) for i in range(n))


def shifted_sphere(x: np.ndarray) -> np.ndarray:
    """Sphere with its minimum 0 at CENTRE (inside the box [-5, 5]^3)."""
    return np.sum((x - CENTRE) ** 2, axis=1)


def mixed_space() -> SearchSpace:
    """A log and a linear variable, as the tuner's gains."""
    return SearchSpace([Variable('kp', 0.5, 50.0, log=True), Variable('ka', 1.0, 100.0),
                        Variable('k_pf', 0.0, 0.1)])


def edge_cost(x: np.ndarray) -> np.ndarray:
    """Minimum outside the box of mixed_space (below kp's and above ka's bound)."""
    return (np.log10(x[:, 0]) + 1.0) ** 2 + ((x[:, 1] - 300.0) / 100.0) ** 2 + x[:, 2]


def same(a: TuneResult, b: TuneResult) -> None:
    """Bit-for-bit equal results."""
    np.testing.assert_array_equal(a.x, b.x)
    assert (a.fun, a.nfev, a.nit, a.message, a.success) == (b.fun, b.nfev, b.nit, b.message,
                                                            b.success)
    assert a.history == b.history and a.x_dict == b.x_dict


def drive(solver: Solver, fun: Callable[[np.ndarray], np.ndarray], batches: int | None = None,
          asked: list[np.ndarray] | None = None) -> None:
    """ask/tell ``batches`` times (None: to the end), recording the asked batches."""
    n = 0
    while not solver.done and (batches is None or n < batches):
        x = solver.ask()
        if asked is not None:
            asked.append(x)
        solver.tell(x, fun(x))
        n += 1


# ---------------------------------------------------------------------------- convergence
def test_cmaes_converges_on_shifted_sphere() -> None:
    """CMA-ES, 20 x 31 = 620 evaluations: within 1e-5 of the minimum for 5 seeds."""
    for seed in range(5):
        res = optimize(shifted_sphere, box(3, 5.0), method='cmaes', rng=seed, population=20,
                       iterations=30)
        assert res.nfev == 620 and res.nit == 30
        assert res.fun < 1e-5, (seed, res.fun)
        np.testing.assert_allclose(res.x, CENTRE, atol=5e-3)


def test_bo_converges_on_shifted_sphere() -> None:
    """TPE, 10 x 20 = 200 evaluations: cost below 0.05 (|x - c| < 0.23 in a box of width 10)
    for 3 seeds, and below the best of 200 random points of the same seed."""
    for seed in range(3):
        res = optimize(shifted_sphere, box(3, 5.0), method='bo', rng=seed, population=10,
                       iterations=19)
        rnd = random_search(shifted_sphere, box(3, 5.0), 200, rng=seed, batch_size=10)
        assert res.nfev == 200
        assert res.fun < 0.05, (seed, res.fun)
        assert res.fun < rnd.fun


def test_de_and_random_equal_their_baseline_functions() -> None:
    """The ask/tell DE and random search give de_search / random_search bit for bit."""
    space = box(3, 5.0)
    same(optimize(shifted_sphere, space, method='de', rng=4, population=20, iterations=15),
         de_search(shifted_sphere, space, 20 * 16, rng=4, population=20))
    same(optimize(shifted_sphere, space, method='random', rng=4, population=7, iterations=9),
         random_search(shifted_sphere, space, 70, rng=4, batch_size=7))


# --------------------------------------------------------------------------- reproducible
KW: dict[str, dict[str, Any]] = {
    'random': {'population': 6, 'iterations': 5},
    'de': {'population': 6, 'iterations': 7},
    'cmaes': {'population': 6, 'iterations': 8},
    'bo': {'population': 4, 'iterations': 6},
    'ca': {'population': 6, 'iterations': 5},
}


@pytest.mark.parametrize('method', NEW)
def test_same_seed_same_result(method: str) -> None:
    """Same seed: identical result and evaluation count; a Generator works as a seed;
    another seed gives another result."""
    space = mixed_space()
    a = optimize(edge_cost, space, method=method, rng=5, **KW[method])
    b = optimize(edge_cost, space, method=method, rng=np.random.default_rng(5), **KW[method])
    same(a, b)
    c = optimize(edge_cost, space, method=method, rng=6, **KW[method])
    assert not np.array_equal(a.x, c.x)


# --------------------------------------------------------------------------------- resume
@pytest.mark.parametrize('method', NEW + ('ca',))
@pytest.mark.parametrize('stop_after', [1, 3])
def test_resume_from_checkpoint_equals_uninterrupted(method: str, stop_after: int) -> None:
    """N batches, JSON checkpoint, resume in a new solver: the same batches are asked and the
    result equals the uninterrupted run bit for bit."""
    space = mixed_space()
    full = make_solver(method, space, rng=11, **KW[method])
    asked_full: list[np.ndarray] = []
    drive(full, edge_cost, asked=asked_full)
    part = make_solver(method, space, rng=11, **KW[method])
    asked_part: list[np.ndarray] = []
    drive(part, edge_cost, stop_after, asked=asked_part)
    text = json.dumps(part.state_dict(), allow_nan=False)
    del part
    resumed = solver_from_state(json.loads(text))
    assert resumed.nfev == sum(x.shape[0] for x in asked_part)
    drive(resumed, edge_cost, asked=asked_part)
    assert len(asked_part) == len(asked_full)
    for x, y in zip(asked_part, asked_full, strict=True):
        np.testing.assert_array_equal(x, y)
    same(resumed.result(), full.result())
    same(optimize(edge_cost, space, state=json.loads(text)), full.result())


@pytest.mark.parametrize('method', NEW)
def test_resume_with_pending_batch(method: str) -> None:
    """A checkpoint taken between ask and tell asks the pending batch again."""
    solver = make_solver(method, mixed_space(), rng=2, **KW[method])
    drive(solver, edge_cost, 2)
    pending = solver.ask()
    clone = solver_from_state(json.loads(json.dumps(solver.state_dict())))
    np.testing.assert_array_equal(clone.ask(), pending)
    clone.tell(pending, edge_cost(pending))
    solver.tell(pending, edge_cost(pending))
    np.testing.assert_array_equal(clone.ask(), solver.ask())


@pytest.mark.parametrize('method', ('random', 'de', 'cmaes', 'bo'))
def test_tampered_checkpoint_does_not_replay(method: str) -> None:
    """A stored batch that the method would not propose is refused, naming the batch."""
    solver = make_solver(method, mixed_space(), rng=2, **KW[method])
    drive(solver, edge_cost, 2)
    state = json.loads(json.dumps(solver.state_dict()))
    state['told'][1]['x'][0][0] += 1e-9
    with pytest.raises(TunerError, match='does not replay: batch 1|replay diverged'):
        solver_from_state(state)


def test_checkpoint_of_another_method_is_refused() -> None:
    """optimize(method=..., state=...) must match the checkpoint's method."""
    solver = make_solver('cmaes', mixed_space(), rng=2, **KW['cmaes'])
    drive(solver, edge_cost, 1)
    state = solver.state_dict()
    with pytest.raises(TunerError, match="written by method 'cmaes', not 'bo'"):
        optimize(edge_cost, mixed_space(), method='bo', state=state)
    state['method'] = 'ca'
    with pytest.raises(TunerError):
        solver_from_state(state)
    ca_state = make_solver('ca', mixed_space(), rng=1).state_dict()
    assert ca_state['method'] == 'ca'
    del ca_state['method']  # a CA checkpoint written before methods existed
    assert solver_from_state(ca_state).nfev == 0


# --------------------------------------------------------------------------------- bounds
@pytest.mark.parametrize('method', NEW)
@pytest.mark.parametrize('seed', [0, 1])
def test_every_asked_candidate_is_inside_the_bounds(method: str, seed: int) -> None:
    """With the optimum outside the box (pressing on two bounds) and a log variable."""
    space = mixed_space()
    asked: list[np.ndarray] = []
    kw = dict(KW[method], iterations=KW[method]['iterations'] * 3)
    res = optimize(lambda x: (asked.append(x.copy()), edge_cost(x))[1], space, method=method,
                   rng=seed, **kw)
    allx = np.vstack(asked)
    assert allx.shape[0] == res.nfev
    assert space.contains(allx)
    assert np.all(allx >= space.bounds[:, 0]) and np.all(allx <= space.bounds[:, 1])


def test_cmaes_presses_on_the_bounds() -> None:
    """CMA-ES with the optimum outside the box ends at the box corner it points to."""
    res = optimize(edge_cost, mixed_space(), method='cmaes', rng=0, population=10,
                   iterations=60)
    assert res.x_dict['kp'] == pytest.approx(0.5, rel=1e-3)
    assert res.x_dict['ka'] == pytest.approx(100.0, rel=1e-3)
    assert res.x_dict['k_pf'] == pytest.approx(0.0, abs=2e-3)  # 2 % of its range


# ----------------------------------------------------------------------- x0, target, misuse
def test_x0_is_used() -> None:
    """Random and bo evaluate x0 first; de makes it its first individual; cmaes starts its
    mean there (the first batch is centred near it)."""
    space = mixed_space()
    x0 = np.array([5.0, 12.0, 0.01])
    for method in ('random', 'bo', 'de'):
        solver = make_solver(method, space, rng=1, x0=x0, **KW[method])
        np.testing.assert_allclose(solver.ask()[0], x0, rtol=1e-12)
    solver = make_solver('cmaes', space, rng=1, x0=x0, population=50, sigma0=0.01)
    lo, hi = space.internal_bounds.T
    u = (space.to_internal(solver.ask()) - lo) / (hi - lo)  # normalised box
    np.testing.assert_allclose(np.median(u, axis=0), (space.to_internal(x0) - lo) / (hi - lo),
                               atol=0.01)
    with pytest.raises(TunerError, match="x0 has 2 rows, more than the 1 that method 'cmaes'"):
        make_solver('cmaes', space, x0=[x0, x0])


@pytest.mark.parametrize('method', NEW)
def test_target_stop_and_nonfinite_costs(method: str) -> None:
    """A target ends the run; NaN costs count as PENALTY_COST and are reported."""
    res = optimize(shifted_sphere, box(3, 5.0), method=method, rng=0, target=50.0,
                   **KW[method])
    assert res.message == 'target cost 50.0 reached' and res.fun <= 50.0
    calls = [0]

    def some_nan(x: np.ndarray) -> np.ndarray:
        calls[0] += 1
        out = shifted_sphere(x)
        if calls[0] == 1:
            out[0] = math.nan
        return out

    res = optimize(some_nan, box(3, 5.0), method=method, rng=0, **KW[method])
    assert math.isfinite(res.fun) and 'non-finite cost(s) replaced by PENALTY_COST' in res.message


@pytest.mark.parametrize('method', NEW)
def test_ask_tell_misuse(method: str) -> None:
    """Tell without ask, another batch, wrong cost shape, ask after the end, early result."""
    solver = make_solver(method, box(3, 5.0), rng=0, **KW[method])
    with pytest.raises(TunerError, match='before the first batch'):
        solver.result()
    with pytest.raises(TunerError, match='without a pending ask'):
        solver.tell(np.zeros((1, 3)), [0.0])
    x = solver.ask()
    np.testing.assert_array_equal(solver.ask(), x)
    with pytest.raises(TunerError, match='not the one asked'):
        solver.tell(x + 1e-3, shifted_sphere(x))
    with pytest.raises(TunerError, match='expected'):
        solver.tell(x, shifted_sphere(x)[:-1])
    solver.tell(x, shifted_sphere(x))
    assert solver.result().message == 'running'
    solver.stop('enough')
    assert solver.done and solver.result().message == 'enough'
    with pytest.raises(TunerError, match="ask\\(\\) after the run ended: 'enough'"):
        solver.ask()


def test_bad_method_and_keywords() -> None:
    """Errors name the offending value."""
    assert check_method('bo') == 'bo' and METHODS[0] == 'ca'
    with pytest.raises(TunerError, match="method 'nelder' is not one of"):
        make_solver('nelder', box(2, 1.0))
    with pytest.raises(TunerError, match="does not take the CA keyword\\(s\\) \\['alpha'\\]"):
        make_solver('cmaes', box(2, 1.0), alpha=0.3)
    with pytest.raises(TunerError, match='sigma0 must be in'):
        make_solver('cmaes', box(2, 1.0), sigma0=0.0)
    with pytest.raises(TunerError, match='population must be an integer >= 2'):
        make_solver('cmaes', box(2, 1.0), population=1)
    with pytest.raises(TunerError, match='n_startup must be an integer >= 1'):
        make_solver('bo', box(2, 1.0), n_startup=0)
    with pytest.raises(TunerError, match="method 'bo'.*unexpected keyword"):
        make_solver('bo', box(2, 1.0), sigma0=0.3)
    with pytest.raises(TunerError, match='too small for a DE population'):
        make_solver('de', box(2, 1.0), population=4, iterations=0)
