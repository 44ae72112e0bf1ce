"""Tests of ca_tuner.optim.reevaluation: the incumbent re-evaluation wrapper of a noisy cost."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from ca_tuner.errors import TunerError
from ca_tuner.optim.common import run_solver
from ca_tuner.optim.methods import make_solver
from ca_tuner.optim.reevaluation import IncumbentReevaluation
from ca_tuner.optim.space import SearchSpace, Variable

SPACE = SearchSpace([Variable('a', -2.0, 2.0), Variable('b', -2.0, 2.0)])


class Recorder:
    """A cost returning queued values (or row sums) and recording every call's rows."""

    def __init__(self, values: list[float] | None = None) -> None:
        self.calls: list[NDArray[np.float64]] = []
        self.values = list(values or [])

    def __call__(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        self.calls.append(np.array(x))
        if self.values:
            out, self.values = self.values[:len(x)], self.values[len(x):]
            return np.array(out)
        return np.asarray(x, dtype=float).sum(axis=1)


def test_every_batch_after_the_first_carries_the_lowest_mean_candidate() -> None:
    """The first call evaluates the asked rows only; later calls append the candidate of
    lowest mean; the method gets exactly its rows' costs; counts and trace follow."""
    rec = Recorder()
    w = IncumbentReevaluation(rec)
    x1 = np.array([[0.5, 0.5], [-1.0, 0.0], [1.0, 1.0]])
    np.testing.assert_array_equal(w(x1), [1.0, -1.0, 2.0])
    assert len(rec.calls[0]) == 3 and w.nfev == 3 and w.n_reevaluations == 0
    x2 = np.array([[0.0, 0.2], [0.3, 0.3]])
    np.testing.assert_array_equal(w(x2), [0.2, 0.6])
    np.testing.assert_array_equal(rec.calls[1], np.vstack([x2, [[-1.0, 0.0]]]))
    assert w.nfev == 6 and w.n_reevaluations == 1 and len(w.trace) == 6
    assert w.trace[:5] == [-1] * 5 and w.trace[5] == 1  # (-1, 0) has 2 observations now
    x, mean, n = w.incumbent()
    assert x.tolist() == [-1.0, 0.0] and mean == -1.0 and n == 2
    assert len(w.candidates) == 5 and w.count(1) == 2


def test_a_lucky_single_draw_is_confirmed_before_it_is_reported() -> None:
    """A challenger with one lucky cost is re-evaluated in the next batch; it replaces the
    incumbent only if its mean stays the lowest."""
    # call 1: A = 1.0, B = 2.0; call 2: C (lucky 0.1), D 3.0, re-evaluation of A 1.2;
    # call 3: E 5.0, re-evaluation of C 2.9 (mean 1.5 > A's 1.1): A stays the incumbent
    rec = Recorder([1.0, 2.0, 0.1, 3.0, 1.2, 5.0, 2.9])
    w = IncumbentReevaluation(rec)
    a, b, c, d, e = ([v, 0.0] for v in (0.1, 0.2, 0.3, 0.4, 0.5))
    w(np.array([a, b]))
    w(np.array([c, d]))
    assert w.incumbent()[0].tolist() == a and w.incumbent()[1] == pytest.approx(1.1)
    w(np.array([e]))
    np.testing.assert_array_equal(rec.calls[2][-1], c)  # the lucky one was re-evaluated
    x, mean, n = w.incumbent()
    assert x.tolist() == a and mean == pytest.approx(1.1) and n == 2
    assert w.mean(2) == pytest.approx(1.5)


def test_non_finite_costs_never_make_an_incumbent() -> None:
    rec = Recorder([math.nan, 2.0, math.inf, 2.5])
    w = IncumbentReevaluation(rec, min_evals=1)
    w(np.array([[0.0, 0.0], [1.0, 1.0]]))
    assert w.incumbent()[1] == 2.0
    w(np.array([[0.5, 0.5]]))  # + the re-evaluation of (1, 1)
    assert w.mean(0) == math.inf and w.mean(2) == math.inf
    assert w.incumbent()[0].tolist() == [1.0, 1.0] and w.incumbent()[1] == 2.25


def _noisy_sphere(seed: int, repeats: int = 2) -> IncumbentReevaluation:
    gen = np.random.default_rng([seed, 7])

    def fun(x: NDArray[np.float64]) -> NDArray[np.float64]:
        # true cost: the squared distance to (0.3, -0.2); Gaussian noise of std 0.1, more
        # than the true costs of the good candidates differ by
        return np.sum((x - [0.3, -0.2]) ** 2, axis=1) + 0.1 * gen.standard_normal(len(x))

    return IncumbentReevaluation(fun, repeats=repeats)


def _true(x: NDArray[np.float64]) -> float:
    return float(np.sum((np.asarray(x) - [0.3, -0.2]) ** 2))


def test_the_reevaluated_incumbent_beats_the_luckiest_draw() -> None:
    """Random search (independent candidates, the plain winner's curse) on a noisy sphere:
    its own best, the lowest single cost, is a lucky draw; the wrapper's incumbent (2 of 22
    evaluations per batch re-evaluations) is truly no worse in at least 7 of 8 seeds, and its
    median true cost is below 0.6 of the method's."""
    own, ours = [], []
    for seed in range(8):
        w = _noisy_sphere(seed)
        solver = make_solver('random', SPACE, population=20, iterations=30, rng=seed)
        res = run_solver(solver, SPACE, w)
        own.append(_true(res.x))
        ours.append(_true(w.incumbent()[0]))
    assert sum(o <= m for o, m in zip(ours, own)) >= 7, (own, ours)
    assert np.median(ours) < 0.6 * np.median(own), (own, ours)


@pytest.mark.parametrize('method', ['ca', 'de', 'random', 'cmaes', 'bo'])
def test_every_method_runs_through_the_wrapper(method: str) -> None:
    """Every method runs on the wrapped cost: it is told only its own rows (its nfev), the
    wrapper counts those plus one re-evaluation per batch after the first, one trace entry
    per evaluation, and its incumbent is a candidate it evaluated at least twice."""
    w = _noisy_sphere(0, repeats=1)
    solver = make_solver(method, SPACE, population=6, iterations=3, rng=1)
    res = run_solver(solver, SPACE, w)
    assert w.nfev == res.nfev + w.n_reevaluations and w.n_reevaluations == res.nit
    assert len(w.trace) == w.nfev and w.incumbent()[2] >= 2
    assert any(np.array_equal(w.incumbent()[0], c) for c in w.candidates)


def test_bad_arguments() -> None:
    with pytest.raises(TunerError, match='repeats must be an integer >= 0, got -1'):
        IncumbentReevaluation(Recorder(), repeats=-1)
    with pytest.raises(TunerError, match='min_evals must be an integer >= 1, got 0'):
        IncumbentReevaluation(Recorder(), min_evals=0)
    with pytest.raises(TunerError, match='fun_batch must be callable'):
        IncumbentReevaluation(3.0)  # type: ignore[arg-type]
    with pytest.raises(TunerError, match='before the first evaluation'):
        IncumbentReevaluation(Recorder()).incumbent()
    w = IncumbentReevaluation(lambda x: np.zeros(1))
    w(np.zeros((1, 2)))
    with pytest.raises(TunerError, match=r'shape \(1,\) for 3 rows \(2 asked \+ 1 re-eval'):
        w(np.ones((2, 2)))


def test_state_round_trip_continues_bit_for_bit() -> None:
    """A wrapper loaded from another's state_dict (through JSON) continues as that one."""
    import json

    seq = [float(v) for v in np.random.default_rng(3).standard_normal(60)]
    a, b = IncumbentReevaluation(Recorder(list(seq))), IncumbentReevaluation(Recorder())
    rows = np.random.default_rng(4).uniform(-1.0, 1.0, (12, 3, 2))
    for r in rows[:6]:
        a(r)
    b.load_state(json.loads(json.dumps(a.state_dict())))
    b._fun = Recorder(list(a._fun.values))  # the same remaining draws
    for r in rows[6:]:
        np.testing.assert_array_equal(a(r), b(r))
    assert a.state_dict() == b.state_dict()
    with pytest.raises(TunerError, match='not a re-evaluation state'):
        b.load_state({'candidates': []})
    bad = a.state_dict()
    bad['count'] = bad['count'][:-1]
    with pytest.raises(TunerError, match='inconsistent re-evaluation state'):
        b.load_state(bad)


@pytest.mark.parametrize('method', ['ca', 'cmaes'])
def test_optimize_reevaluate_reports_the_incumbent_and_resumes(method: str) -> None:
    """optimize(reevaluate=1): the result is the wrapper's incumbent (a candidate seen at
    least twice, its mean cost), nfev counts the re-evaluations; a run resumed from any
    checkpoint ends with the uninterrupted result."""
    from ca_tuner.optim.methods import optimize

    def noisy() -> object:
        gen = np.random.default_rng(11)
        return lambda x: np.sum((x - 0.3) ** 2, axis=1) + 0.05 * gen.standard_normal(len(x))

    states: list[dict] = []
    full = optimize(noisy(), SPACE, method=method, population=6, iterations=4, rng=2,
                    reevaluate=1, checkpoint=states.append)
    assert full.nfev == 6 * 5 + 4 and 're-evaluations' in full.message
    assert 'reevaluation' in states[-1]
    assert optimize(noisy(), SPACE, method=method, population=6, iterations=4,
                    rng=2).nfev == 30  # without: no re-evaluation

    def cont() -> object:  # the noise stream after the first three batches (6, 7, 7 rows)
        g = np.random.default_rng(11)
        g.standard_normal(6 + 7 + 7)
        return lambda x: np.sum((x - 0.3) ** 2, axis=1) + 0.05 * g.standard_normal(len(x))

    resumed = optimize(cont(), SPACE, method=method, state=states[2])
    np.testing.assert_array_equal(resumed.x, full.x)
    assert resumed.fun == full.fun and resumed.nfev == full.nfev
