"""Tests of the cultural algorithm ca_tuner.optim.ca and its baselines."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ca_tuner.errors import TunerError
from ca_tuner.optim.baselines import de_search, random_search
from ca_tuner.optim.ca import PENALTY_COST, CulturalAlgorithm, optimize
from ca_tuner.optim.space import SearchSpace, Variable, default_it2flc_space
from ca_tuner.records import TuneResult


def sphere(x: np.ndarray) -> np.ndarray:
    """Sphere, minimum 0 at the origin."""
    return np.sum(x**2, axis=1)


def rosenbrock(x: np.ndarray) -> np.ndarray:
    """2-D Rosenbrock, minimum 0 at (1, 1)."""
    return 100.0 * (x[:, 1] - x[:, 0] ** 2) ** 2 + (1.0 - x[:, 0]) ** 2


def rastrigin(x: np.ndarray) -> np.ndarray:
    """Rastrigin, minimum 0 at the origin, local minima at integer points."""
    return 10.0 * x.shape[1] + np.sum(x**2 - 10.0 * np.cos(2.0 * np.pi * x), axis=1)


def box(n: int, half: float) -> SearchSpace:
    """Symmetric box [-half, half]^n."""
    return SearchSpace(Variable(f'x{i}', -half, half) for i in range(n))


# ------------------------------------------------------------------------ optimum reached
def test_ca_sphere_table3_defaults() -> None:
    """Sphere 3-D, Table 3 defaults (1020 evaluations): >= 7 of 10 seeds below 1e-6."""
    funs = [optimize(sphere, box(3, 5.0), rng=seed).fun for seed in range(10)]
    assert sum(f < 1e-6 for f in funs) >= 7
    assert max(funs) < 1e-2


def test_ca_rosenbrock_2d() -> None:
    """Rosenbrock 2-D, p=40, 100 iterations, alpha=0.6 (4040 evaluations): all 10 seeds < 1e-4."""
    for seed in range(10):
        res = optimize(rosenbrock, box(2, 2.0), rng=seed, population=40, iterations=100,
                       alpha=0.6)
        assert res.nfev == 4040
        assert res.fun < 1e-4
        np.testing.assert_allclose(res.x, [1.0, 1.0], atol=2e-2)


def test_ca_rastrigin_2d_and_3d() -> None:
    """Rastrigin: 2-D at 1020 and 3-D at 3020 evaluations reach the global basin in most seeds."""
    funs2 = [optimize(rastrigin, box(2, 5.12), rng=seed).fun for seed in range(10)]
    assert sum(f < 1e-3 for f in funs2) >= 7
    funs3 = [optimize(rastrigin, box(3, 5.12), rng=seed, iterations=150).fun
             for seed in range(10)]
    assert sum(f < 1e-3 for f in funs3) >= 6
    assert max(funs3) < 2.5


def test_ca_beats_random_search_at_equal_budget() -> None:
    """At 1020 evaluations the CA median is far below random search's on sphere 3-D."""
    ca = np.median([optimize(sphere, box(3, 5.0), rng=s).fun for s in range(5)])
    rs = np.median([random_search(sphere, box(3, 5.0), 1020, rng=s).fun for s in range(5)])
    assert ca < 1e-3 * rs


# ----------------------------------------------------------------------- determinism
def test_ca_same_seed_same_result() -> None:
    """Same seed gives the same x, cost, history and nfev; another seed differs."""
    a = optimize(rastrigin, box(2, 5.12), rng=7, iterations=20)
    b = optimize(rastrigin, box(2, 5.12), rng=7, iterations=20)
    c = optimize(rastrigin, box(2, 5.12), rng=8, iterations=20)
    np.testing.assert_array_equal(a.x, b.x)
    assert (a.fun, a.nfev, a.history) == (b.fun, b.nfev, b.history)
    assert a.nfev == 20 * 21
    assert not np.array_equal(a.x, c.x)


def test_ca_accepts_generator() -> None:
    """A Generator is used as is (no reseeding): equal to the int seed's default_rng."""
    a = optimize(sphere, box(2, 1.0), rng=np.random.default_rng(3), iterations=5)
    b = optimize(sphere, box(2, 1.0), rng=3, iterations=5)
    np.testing.assert_array_equal(a.x, b.x)


@pytest.mark.parametrize('stop_after', [0, 1, 7, 19])
def test_ca_resume_from_checkpoint_is_exact(stop_after: int) -> None:
    """Stop after iteration k, JSON round trip, resume: identical to the uninterrupted run."""
    space = box(3, 5.12)
    full = optimize(rastrigin, space, rng=11, iterations=20)
    solver = CulturalAlgorithm(space, rng=11, iterations=20)
    while solver.nit < stop_after or solver.nfev == 0:
        x = solver.ask()
        solver.tell(x, rastrigin(x))
    text = json.dumps(solver.state_dict(), allow_nan=False)
    del solver
    resumed = optimize(rastrigin, space, state=json.loads(text))
    np.testing.assert_array_equal(resumed.x, full.x)
    assert (resumed.fun, resumed.nfev, resumed.nit) == (full.fun, full.nfev, full.nit)
    assert resumed.history == full.history


def test_ca_resume_with_pending_batch() -> None:
    """A checkpoint taken between ask and tell keeps the pending batch."""
    space = box(2, 1.0)
    solver = CulturalAlgorithm(space, rng=5, iterations=3)
    x = solver.ask()
    solver.tell(x, sphere(x))
    pending = solver.ask()
    clone = CulturalAlgorithm.from_state(json.loads(json.dumps(solver.state_dict())))
    np.testing.assert_array_equal(clone.ask(), pending)


def test_optimize_checkpoint_callback_gets_json_states() -> None:
    """optimize(checkpoint=...) receives a JSON-serializable state after every tell."""
    states: list[str] = []
    optimize(sphere, box(2, 1.0), rng=0, iterations=4,
             checkpoint=lambda s: states.append(json.dumps(s, allow_nan=False)))
    assert len(states) == 5
    assert json.loads(states[-1])['nit'] == 4


# ---------------------------------------------------------------------------- bounds
@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    lows=st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=4),
    width=st.floats(1e-6, 1e3),
    alpha=st.floats(0.01, 5.0),
    beta=st.floats(0.0, 1.0),
    handling=st.sampled_from(['reflect', 'clip']),
)
def test_ca_never_leaves_bounds(seed: int, lows: list[float], width: float, alpha: float,
                                beta: float, handling: str) -> None:
    """Every asked candidate lies inside the box, whatever the settings."""
    space = SearchSpace(Variable(f'x{i}', lo, lo + width) for i, lo in enumerate(lows))
    solver = CulturalAlgorithm(space, population=6, iterations=8, alpha=alpha, beta=beta,
                               rng=seed, bounds_handling=handling)  # type: ignore[arg-type]
    target = space.bounds[:, 1] + 10.0 * width  # optimum outside the box pushes on a bound
    while not solver.done:
        x = solver.ask()
        assert np.all(x >= space.bounds[:, 0]) and np.all(x <= space.bounds[:, 1])
        solver.tell(x, np.sum((x - target) ** 2, axis=1))
    assert space.contains(solver.result().x)


def test_ca_log_variable_searches_in_log_space() -> None:
    """A log variable finds an optimum spanning decades and stays in bounds."""
    space = SearchSpace([Variable('k', 1e-3, 1e3, log=True)])
    res = optimize(lambda x: (np.log10(x[:, 0]) - np.log10(2e-2)) ** 2, space, rng=0)
    assert res.x[0] == pytest.approx(2e-2, rel=1e-3)


# ------------------------------------------------------------------ interface semantics
def test_ca_result_record() -> None:
    """TuneResult fields: nit, nfev, history length and x_dict."""
    res = optimize(sphere, default_it2flc_space(), rng=0, iterations=3)
    assert isinstance(res, TuneResult)
    assert (res.nit, res.nfev, len(res.history)) == (3, 80, 4)
    assert res.success and 'maximum number of iterations (3)' in res.message
    assert list(res.x_dict) == ['Kp', 'Kd', 'Ka']
    assert list(res.history) == sorted(res.history, reverse=True)
    with pytest.raises(ValueError, match='read-only'):
        res.x[0] = 0.0
    json.dumps(res.to_dict(), allow_nan=False)


def test_ca_belief_space_intervals() -> None:
    """Normative intervals stay ordered inside the box; the situational best is the best."""
    space = box(3, 5.0)
    solver = CulturalAlgorithm(space, rng=2, iterations=10)
    while not solver.done:
        x = solver.ask()
        solver.tell(x, sphere(x))
        b = solver.belief
        assert np.all(b['lower'] <= b['upper'])
        assert np.all(b['lower'] >= -5.0) and np.all(b['upper'] <= 5.0)
    assert solver.belief['situational_cost'] == solver.result().fun


def test_ca_x0_is_evaluated_first() -> None:
    """x0 rows are the first individuals of the initial population."""
    space = box(2, 1.0)
    solver = CulturalAlgorithm(space, rng=0, x0=[[0.25, -0.5]])
    np.testing.assert_array_equal(solver.ask()[0], [0.25, -0.5])


def test_ca_nonfinite_costs_are_penalized() -> None:
    """NaN and inf costs never crash the run and never win."""
    def fun(x: np.ndarray) -> np.ndarray:
        c = sphere(x)
        c[x[:, 0] > 0.0] = np.nan
        c[x[:, 1] > 0.5] = np.inf
        return c
    res = optimize(fun, box(2, 1.0), rng=0, iterations=10)
    assert math.isfinite(res.fun) and res.x[0] <= 0.0
    assert 'non-finite' in res.message

    def all_bad(x: np.ndarray) -> np.ndarray:
        return np.full(x.shape[0], np.nan)
    bad = optimize(all_bad, box(2, 1.0), rng=0, iterations=2)
    assert bad.fun == math.inf and not bad.success
    assert PENALTY_COST < math.inf


def test_ca_target_and_callback_stop() -> None:
    """Target ends the run early; a callback returning True stops it."""
    res = optimize(sphere, box(2, 5.0), rng=0, target=1e-2)
    assert res.fun <= 1e-2 and res.nit < 50 and 'target' in res.message
    seen: list[int] = []

    def cb(r: TuneResult) -> bool:
        seen.append(r.nit)
        return r.nit >= 3
    res = optimize(sphere, box(2, 5.0), rng=0, callback=cb)
    assert res.nit == 3 and res.message == 'stopped by callback'
    assert seen == [0, 1, 2, 3]


def test_ca_ask_tell_misuse() -> None:
    """Tell without ask, a foreign batch, wrong cost shape and ask after the end raise."""
    space = box(2, 1.0)
    solver = CulturalAlgorithm(space, rng=0, iterations=1)
    with pytest.raises(TunerError, match='without a pending ask'):
        solver.tell(np.zeros((20, 2)), np.zeros(20))
    with pytest.raises(TunerError, match='before the first batch was evaluated'):
        solver.result()
    x = solver.ask()
    np.testing.assert_array_equal(solver.ask(), x)  # ask is idempotent until tell
    with pytest.raises(TunerError, match='not the one asked'):
        solver.tell(x + 1e-3, sphere(x))
    with pytest.raises(TunerError, match=r'expected 20 costs of shape \(20,\), got shape \(3,\)'):
        solver.tell(x, np.zeros(3))
    solver.tell(x, sphere(x))
    x = solver.ask()
    solver.tell(x, sphere(x))
    assert solver.done
    with pytest.raises(TunerError, match='ask\\(\\) after the run ended'):
        solver.ask()


@pytest.mark.parametrize(('kw', 'match'), [
    ({'population': 1}, 'population must be an integer >= 2, got 1'),
    ({'iterations': -1}, 'iterations must be an integer >= 0'),
    ({'alpha': 0.0}, r'alpha must be in \(0.0'),
    ({'beta': 1.5}, r'beta must be in \[0.0, 1.0\], got 1.5'),
    ({'acceptance': 0.0}, 'acceptance must be in'),
    ({'competitions': 40}, 'competitions must be <= 2 \\* population - 1 = 39, got 40'),
    ({'bounds_handling': 'wrap'}, "bounds_handling must be 'reflect' or 'clip', got 'wrap'"),
    ({'rng': 'seed'}, "rng must be a numpy Generator, an int seed or None, got 'seed'"),
    ({'x0': [2.0, 0.0]}, 'x0 must lie inside the bounds'),
])
def test_ca_bad_arguments(kw: dict, match: str) -> None:
    """Every bad constructor argument raises TunerError naming it."""
    with pytest.raises(TunerError, match=match):
        CulturalAlgorithm(box(2, 1.0), **kw)


def test_checkpoint_and_fun_errors() -> None:
    """Bad checkpoints, mismatched spaces and bad fun_batch output raise TunerError."""
    with pytest.raises(TunerError, match='unsupported checkpoint version 99'):
        CulturalAlgorithm.from_state({'version': 99})
    solver = CulturalAlgorithm(box(2, 1.0), rng=0)
    state = solver.state_dict()
    with pytest.raises(TunerError, match='differs from'):
        optimize(sphere, box(2, 2.0), state=state)
    with pytest.raises(TunerError, match='takes no solver keywords'):
        optimize(sphere, box(2, 1.0), state=state, rng=1)
    broken = dict(state, population=[[0.0]])
    with pytest.raises(TunerError, match='malformed checkpoint'):
        CulturalAlgorithm.from_state(broken)
    with pytest.raises(TunerError, match=r'must return 20 costs of shape \(20,\)'):
        optimize(lambda x: np.zeros((x.shape[0], 1)), box(2, 1.0), rng=0)


# ------------------------------------------------------------------------- baselines
def test_random_search_budget_and_determinism() -> None:
    """random_search uses exactly n_evals evaluations and is seeded."""
    a = random_search(sphere, box(2, 1.0), 95, rng=1)
    b = random_search(sphere, box(2, 1.0), 95, rng=1)
    assert a.nfev == 95 and len(a.history) == 5
    np.testing.assert_array_equal(a.x, b.x)
    with pytest.raises(TunerError, match='n_evals must be an integer >= 1, got 0'):
        random_search(sphere, box(2, 1.0), 0)


def test_de_search_budget_and_determinism() -> None:
    """de_search respects the budget, is seeded and solves the sphere."""
    a = de_search(sphere, box(3, 5.0), 1020, rng=0)
    b = de_search(sphere, box(3, 5.0), 1020, rng=0)
    assert a.nfev <= 1020 and a.nfev == b.nfev
    np.testing.assert_array_equal(a.x, b.x)
    assert a.fun < 1e-6
    with pytest.raises(TunerError, match='too small for a DE population'):
        de_search(sphere, box(3, 5.0), 30)
