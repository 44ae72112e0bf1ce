"""Tests of tune_offline --noisy-episodes: the noisy cost, the noise-free report, resume."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ca_tuner.cli.tune_offline import main
from ca_tuner.scoring.cost import make_cost
from ca_tuner.scoring.profile import Profile
from ca_tuner.tuning.offline import offline_space

TINY = ['--population', '6', '--iterations', '3', '--t-end', '0.4', '--no-progress',
        '--no-plots']


def _json(out: Path) -> dict:  # type: ignore[type-arg]
    return json.loads((out / 'tuning.json').read_text())


def _noise_free(x: dict[str, float]) -> float:
    """The plain cost of gains ``x`` (by name) for the TINY run's settings."""
    space = offline_space(list(x))
    cost = make_cost(space, profile=Profile.step(0.1), t_end_s=0.4)
    return float(cost(np.array([[x[n] for n in space.names]]))[0])


def test_noisy_run_reports_the_noise_free_cost_of_its_gains(tmp_path: Path) -> None:
    """--noisy-episodes: the search sees noisy costs; best.cost_noise_free (and the start's
    cost) are the plain cost of those gains; the same seed repeats the run, another differs."""
    a, b, c = tmp_path / 'a', tmp_path / 'b', tmp_path / 'c'
    assert main(['--out', str(a), *TINY, '--noisy-episodes', '--seed', '4']) == 0
    assert main(['--out', str(b), *TINY, '--noisy-episodes', '--seed', '4']) == 0
    assert main(['--out', str(c), *TINY, '--noisy-episodes', '--seed', '5']) == 0
    da, db, dc = _json(a), _json(b), _json(c)
    assert da['settings']['noisy_episodes'] is True and da['noise']['seed'] == 4
    assert da['noise']['load_force_n'] == 15.0 and da['noise']['start_jitter_m'] == 0.005
    best = da['best']
    assert best['cost_noise_free'] == _noise_free(best['x'])
    assert best['cost_noise_free'] != best['cost']
    assert da['start']['cost'] == _noise_free(da['start']['x'])
    assert da['best'] == db['best'] and da['generations'][-1]['best_cost'] == \
        db['generations'][-1]['best_cost']
    assert [g['best_cost'] for g in da['generations']] != \
        [g['best_cost'] for g in dc['generations']]


def test_noise_free_run_reports_its_cost_twice(tmp_path: Path) -> None:
    """Without the option there is no noise and cost_noise_free is the cost itself."""
    out = tmp_path / 'q'
    assert main(['--out', str(out), *TINY, '--seed', '4']) == 0
    d = _json(out)
    assert d['noise'] is None and d['settings']['noisy_episodes'] is False
    assert d['best']['cost_noise_free'] == d['best']['cost'] == _noise_free(d['best']['x'])


@pytest.mark.parametrize('method', ['ca', 'cmaes'])
def test_noisy_run_resumes_to_the_uninterrupted_result(tmp_path: Path, method: str) -> None:
    """Stopped after 2 generations and resumed, a noisy run continues its noise stream (the
    checkpoint keeps the call count) and ends at the uninterrupted result, bit for bit."""
    a, b = tmp_path / 'a', tmp_path / 'b'
    args = [*TINY, '--noisy-episodes', '--seed', '9', '--method', method]
    assert main(['--out', str(a), *args]) == 0
    assert main(['--out', str(b), *args, '--stop-after', '2']) == 0
    assert json.loads((b / 'checkpoint.json').read_text())['noise_calls'] == 2
    assert main(['--out', str(b), '--resume', '--no-plots', '--no-progress']) == 0
    da, db = _json(a), _json(b)
    assert da['best'] == db['best']
    assert [g['best_cost'] for g in da['generations']] == \
        [g['best_cost'] for g in db['generations']]


@pytest.mark.parametrize('method', ['ca', 'cmaes'])
def test_reevaluate_reports_a_mean_and_resumes(tmp_path: Path, method: str) -> None:
    """--reevaluate 1: one more evaluation per batch after the first (nfev 6 + 3 x 7), the
    best is reported as a mean over re-evaluations; stopped and resumed, the archive
    continues: the same result."""
    a, b = tmp_path / 'a', tmp_path / 'b'
    args = [*TINY, '--noisy-episodes', '--seed', '9', '--method', method, '--reevaluate', '1']
    assert main(['--out', str(a), *args]) == 0
    da = _json(a)
    assert da['settings']['reevaluate'] == 1
    assert da['best']['nfev'] == 6 + 3 * 7 and 're-evaluations' in da['best']['message']
    assert da['best']['cost_noise_free'] == _noise_free(da['best']['x'])
    assert main(['--out', str(b), *args, '--stop-after', '2']) == 0
    ckpt = json.loads((b / 'checkpoint.json').read_text())
    assert ckpt['reevaluation']['nfev'] == 6 + 7 and ckpt['reevaluation']['repeats'] == 1
    assert main(['--out', str(b), '--resume', '--no-plots', '--no-progress']) == 0
    assert _json(b)['best'] == da['best']
    assert main(['--out', str(tmp_path / 'c'), *TINY, '--reevaluate', '-1']) == 2
