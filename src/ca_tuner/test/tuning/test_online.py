"""Tests of the online tuning core (no ROS): resume after an interruption, costs, summary."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ca_tuner.errors import TunerError
from ca_tuner.optim.space import SearchSpace, Variable
from ca_tuner.tuning.online import EpisodeRecord, OnlineTuning, candidate_params, episode_name

SPACE = SearchSpace([Variable('kp', 0.5, 50.0, log=True), Variable('kd', 0.001, 2.0)])
CA = {'population': 4, 'iterations': 3, 'rng': 7}


class _Fake:
    """Episodes that cost a quadratic of x; optionally fail at call ``fail_at``."""

    def __init__(self, fail_at: int | None = None) -> None:
        self.calls: list[tuple[int, int]] = []
        self.fail_at = fail_at

    def __call__(self, worker: int, g: int, i: int, x: dict[str, float], bag: Path
                 ) -> EpisodeRecord:
        if self.fail_at is not None and len(self.calls) == self.fail_at:
            raise KeyboardInterrupt
        self.calls.append((g, i))
        bag.mkdir()
        cost = (np.log10(x['kp']) - 1.0) ** 2 + (x['kd'] - 0.3) ** 2
        return EpisodeRecord(g, i, x, float(cost), True, False, 'completed', str(bag))


def test_online_resume_equals_uninterrupted(tmp_path: Path) -> None:
    """A run killed mid-generation resumes to the same result, re-running only that episode."""
    ref = OnlineTuning(SPACE, tmp_path / 'ref', _Fake(), ca_kwargs=CA)
    expected = ref.run()
    fake = _Fake(fail_at=6)  # generation 1, candidate 2
    with pytest.raises(KeyboardInterrupt):
        OnlineTuning(SPACE, tmp_path / 'run', fake, ca_kwargs=CA).run()
    (tmp_path / 'run' / 'episodes' / episode_name(1, 2)).mkdir()  # a partial bag
    again = _Fake()
    resumed = OnlineTuning(SPACE, tmp_path / 'run', again, ca_kwargs=CA)
    result = resumed.run()
    assert resumed.resumed
    assert again.calls[0] == (1, 2)
    assert len(fake.calls) + len(again.calls) == 16
    assert result.fun == expected.fun and result.x_dict == expected.x_dict
    assert result.history == expected.history
    summary = resumed.summary(result)
    assert [(e['generation'], e['candidate']) for e in summary['episodes']] == [
        (g, i) for g in range(4) for i in range(4)]
    assert summary['best_cost'] == min(e['cost'] for e in summary['episodes'])


@pytest.mark.parametrize('method', ['de', 'random', 'cmaes', 'bo'])
def test_online_resume_equals_uninterrupted_every_method(tmp_path: Path, method: str) -> None:
    """Each method, killed mid-generation and resumed, ends where the uninterrupted run does
    (the same episodes, the same result) and re-runs only the interrupted episode."""
    ref = OnlineTuning(SPACE, tmp_path / 'ref', _Fake(), ca_kwargs=CA, method=method)
    expected = ref.run()
    fake = _Fake(fail_at=6)  # generation 1, candidate 2 (DE: 1, 1 of its 5)
    with pytest.raises(KeyboardInterrupt):
        OnlineTuning(SPACE, tmp_path / 'run', fake, ca_kwargs=CA, method=method).run()
    again = _Fake()
    resumed = OnlineTuning(SPACE, tmp_path / 'run', again, ca_kwargs=CA, method=method)
    result = resumed.run()
    assert resumed.resumed and again.calls[0] == divmod(6, 5 if method == 'de' else 4)
    assert len(fake.calls) + len(again.calls) == expected.nfev == result.nfev
    assert result.nfev == (15 if method == 'de' else 16)  # DE: 3 x 5, scipy's smallest
    np.testing.assert_array_equal(result.x, expected.x)
    assert result.fun == expected.fun and result.history == expected.history
    assert [r.x for r in resumed.records if r.generation == 3] == \
        [r.x for r in ref.records if r.generation == 3]
    assert resumed.summary(result)['method'] == method


def test_online_checkpoint_of_another_method_refused(tmp_path: Path) -> None:
    """A run folder holding a CA checkpoint does not resume as CMA-ES (and vice versa)."""
    OnlineTuning(SPACE, tmp_path, _Fake(), ca_kwargs=CA).run()
    with pytest.raises(TunerError, match="written by method 'ca', not 'cmaes'"):
        OnlineTuning(SPACE, tmp_path, _Fake(), ca_kwargs=CA, method='cmaes').run()
    with pytest.raises(TunerError, match="method 'pso' is not one of"):
        OnlineTuning(SPACE, tmp_path / 'x', _Fake(), ca_kwargs=CA, method='pso')


def test_online_parallel_workers_use_every_axis(tmp_path: Path) -> None:
    """With two workers, one generation's episodes are spread over both."""
    workers: set[int] = set()
    fake = _Fake()

    def evaluate(worker: int, g: int, i: int, x: dict[str, float], bag: Path) -> EpisodeRecord:
        import time

        workers.add(worker)
        time.sleep(0.01)
        return fake(worker, g, i, x, bag)

    OnlineTuning(SPACE, tmp_path, evaluate, 2, ca_kwargs=CA).run()
    assert workers == {0, 1}


def test_online_other_space_refused(tmp_path: Path) -> None:
    """A checkpoint of another search space is not resumed."""
    OnlineTuning(SPACE, tmp_path, _Fake(), ca_kwargs=CA).run()
    other = SearchSpace([Variable('ka', 1.0, 100.0)])
    with pytest.raises(TunerError, match='use another output_dir'):
        OnlineTuning(other, tmp_path, _Fake(), ca_kwargs=CA).run()


def test_online_candidate_params_sets_array_elements() -> None:
    """Indexed variables set one element of an array parameter, the rest from the base."""
    base = {'kp': 5.0, 'e_sigma_upper': [0.5, 0.6, 0.7]}
    assert candidate_params({'Kp': 2.0, 'e_sigma_upper[1]': 0.9}, base) == {
        'kp': 2.0, 'e_sigma_upper': [0.5, 0.9, 0.7]}


def test_online_candidate_params_set_shapes() -> None:
    """Set-shape variables give the controller the arrays the batched cost builds (the same
    VariableMap), the other elements from the base; conflicts are refused."""
    from ca_tuner.scoring.cost import make_cost
    from ca_tuner.tuning.offline import offline_space
    from it2flc_controller import ControllerConfig

    base = ControllerConfig().to_params()
    x = {'kp': 6.0, 'e_spread': 0.5, 'e_sigma': 0.25, 'e_fou': 0.6, 'de_sigma_mid': 0.8}
    params = candidate_params(x, base)
    assert params == {
        'kp': 6.0, 'e_centers': [-0.5, 0.0, 0.5],
        'e_sigma_lower': pytest.approx([0.1, 0.1, 0.1]),
        'e_sigma_upper': pytest.approx([0.4, 0.4, 0.4]),
        'de_sigma_lower': pytest.approx([0.4, 0.64, 0.4]),
        'de_sigma_upper': pytest.approx([0.6, 0.96, 0.6])}
    cfg = make_cost(offline_space(list(x))).config_for(list(x.values()))
    assert ControllerConfig.from_params({**base, **params}) == cfg
    with pytest.raises(TunerError, match="'e_spread' and 'e_centers\\[1\\]' set"):
        candidate_params({'e_spread': 0.5, 'e_centers[1]': 0.1}, base)


WARM = {**CA, 'incumbent': [10.0, 0.3], 'trust_radius': 0.3}


@pytest.mark.parametrize('method', ['ca', 'de', 'random', 'cmaes', 'bo'])
def test_online_warm_start_resumes_to_the_uninterrupted_result(tmp_path: Path, method: str
                                                               ) -> None:
    """Warm-started: the incumbent is the first episode; killed mid-generation and resumed, the
    run ends where the uninterrupted one does, re-running only the interrupted episode."""
    ref = OnlineTuning(SPACE, tmp_path / 'ref', _Fake(), ca_kwargs=WARM, method=method)
    expected = ref.run()
    assert ref.records[0].x == {'kp': 10.0, 'kd': 0.3}
    assert (ref.records[0].generation, ref.records[0].candidate) == (0, 0)
    fake = _Fake(fail_at=6)
    with pytest.raises(KeyboardInterrupt):
        OnlineTuning(SPACE, tmp_path / 'run', fake, ca_kwargs=WARM, method=method).run()
    again = _Fake()
    resumed = OnlineTuning(SPACE, tmp_path / 'run', again, ca_kwargs=WARM, method=method)
    result = resumed.run()
    assert resumed.resumed and again.calls[0] == divmod(6, 5 if method == 'de' else 4)
    assert len(fake.calls) + len(again.calls) == expected.nfev == result.nfev
    np.testing.assert_array_equal(result.x, expected.x)
    assert result.fun == expected.fun and result.history == expected.history
    # the incumbent is the optimum of the fake cost: the region never widens, every
    # candidate lies within +-30 % of it
    for rec in ref.records + resumed.records:
        assert 7.0 - 1e-9 <= rec.x['kp'] <= 13.0 + 1e-9
        assert 0.21 - 1e-9 <= rec.x['kd'] <= 0.39 + 1e-9


# ------------------------------------------------------------------- the margin pre-check
def _margin_check() -> Any:
    from ca_tuner.scoring.margins import MarginLimits
    from ca_tuner.tuning.warm_start import MarginCheck
    from it2flc_controller import ControllerConfig

    return MarginCheck(MarginLimits(), ControllerConfig().to_params())


#: the former shipped IT2 defaults: worst-corner gain margin 4.4 dB < 6 dB
FAILS = {'kp': 5.0, 'kd': 0.1, 'ka': 12.0}
#: gains tuned with the margin constraints (tune_offline --margins): every margin passes
PASSES = {'kp': 13.07, 'kd': 0.1515, 'ka': 3.86}
GAINS = SearchSpace([Variable('kp', 0.5, 50.0, log=True), Variable('kd', 0.001, 2.0, log=True),
                     Variable('ka', 1.0, 100.0, log=True)])


def test_margin_check_names_what_fails() -> None:
    check = _margin_check()
    why = check.refusal(FAILS)
    assert why is not None and why.startswith('margins: gain margin 4.43 dB < 6 dB at ')
    assert 'phase margin' not in why and 'delay' not in why
    assert check.refusal(PASSES) is None
    assert (check.n_checked, check.n_refused) == (2, 1)
    unstable = check.refusal({'kp': 50.0, 'kd': 0.001, 'ka': 100.0})
    assert unstable is not None and 'closed loop unstable at nominal' in unstable


def test_refused_candidate_runs_no_episode(tmp_path: Path) -> None:
    """A candidate that fails the margins is scored as refused without calling evaluate: no
    bag, the refused cost, logged and resumable like an episode; the others run."""
    calls: list[dict[str, float]] = []

    def evaluate(worker: int, g: int, i: int, x: dict[str, float], bag: Path) -> EpisodeRecord:
        calls.append(dict(x))
        bag.mkdir()
        return EpisodeRecord(g, i, x, 1e-3 * (1.0 + abs(np.log10(x['kp'] / 13.0))), True,
                             False, 'completed', str(bag))

    kw = {'population': 3, 'iterations': 0, 'rng': 0,
          'x0': [list(FAILS.values()), list(PASSES.values())]}
    tuning = OnlineTuning(GAINS, tmp_path, evaluate, ca_kwargs=kw, precheck=_margin_check(),
                          refused=2000.0)
    result = tuning.run()
    first = tuning.records[0]
    assert (first.generation, first.candidate) == (0, 0)
    assert first.x == pytest.approx(FAILS, rel=1e-12)
    assert first.cost == 2000.0 and first.bag is None and not first.completed and first.failed
    assert first.message.startswith('refused: margins: gain margin')
    assert not any(x == pytest.approx(FAILS, rel=1e-12) for x in calls)
    assert any(x == pytest.approx(PASSES, rel=1e-12) for x in calls)
    assert len(calls) == 3 - sum(r.message.startswith('refused') for r in tuning.records)
    assert result.fun < 2000.0
    assert not (tmp_path / 'episodes' / episode_name(0, 0)).exists()
    logged = (tmp_path / 'episodes.jsonl').read_text().splitlines()
    assert len(logged) == 3 and '"bag": null' in logged[0]


class _NoisyFake(_Fake):
    """The quadratic plus noise drawn from (generation, candidate): the same gains give
    another cost in another episode, and a resumed run sees the costs it saw before."""

    def __call__(self, worker: int, g: int, i: int, x: dict[str, float], bag: Path
                 ) -> EpisodeRecord:
        rec = super().__call__(worker, g, i, x, bag)
        noise = 0.05 * float(np.random.default_rng([g, i]).standard_normal())
        return EpisodeRecord(g, i, x, rec.cost + noise, True, False, 'completed', str(bag))


@pytest.mark.parametrize('method', ['ca', 'cmaes'])
def test_online_reevaluation_episodes_and_resume(tmp_path: Path, method: str) -> None:
    """reevaluate=1: every generation after the first has one more episode (candidate index
    = population), the result is a candidate run at least twice with its mean cost, and a run
    killed on a re-evaluation episode resumes to the uninterrupted result."""
    kw = {**CA, 'reevaluate': 1}
    ref = OnlineTuning(SPACE, tmp_path / 'ref', _NoisyFake(), ca_kwargs=kw, method=method)
    expected = ref.run()
    assert expected.nfev == 4 + 3 * 5 and len(ref.records) == 19
    assert sorted({r.candidate for r in ref.records if r.generation > 0}) == [0, 1, 2, 3, 4]
    runs = [r for r in ref.records if r.x == expected.x_dict]
    assert len(runs) >= 2
    assert expected.fun == pytest.approx(np.mean([r.cost for r in runs]), rel=1e-12)
    assert 're-evaluations' in expected.message
    fake = _NoisyFake(fail_at=8)  # generation 1, candidate 4: the re-evaluation
    with pytest.raises(KeyboardInterrupt):
        OnlineTuning(SPACE, tmp_path / 'run', fake, ca_kwargs=kw, method=method).run()
    again = _NoisyFake()
    resumed = OnlineTuning(SPACE, tmp_path / 'run', again, ca_kwargs=kw, method=method)
    result = resumed.run()
    assert again.calls[0] == (1, 4)
    assert len(fake.calls) + len(again.calls) == 19 == result.nfev
    np.testing.assert_array_equal(result.x, expected.x)
    assert result.fun == expected.fun and result.history == expected.history
