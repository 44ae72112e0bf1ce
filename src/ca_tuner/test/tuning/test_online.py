"""Tests of the online tuning core (no ROS): resume after an interruption, costs, summary."""

from __future__ import annotations

from pathlib import Path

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
