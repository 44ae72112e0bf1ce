"""Tests of tune_offline --dask: the populations on a Dask LocalCluster, the same run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ca_tuner.cli.tune_offline import main

TINY = ['--population', '6', '--iterations', '3', '--t-end', '0.4', '--no-progress',
        '--no-plots']


def _json(out: Path) -> dict:  # type: ignore[type-arg]
    return json.loads((out / 'tuning.json').read_text())


def test_dask_local_run_equals_the_in_process_run(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """--dask local --dask-workers 1 (noisy episodes, baselines): the best gains and costs,
    every generation's best and evaluation count, the baselines' results and the checkpoint's
    noise call count are those of the run without it, bit for bit."""
    a, b = tmp_path / 'a', tmp_path / 'b'
    args = [*TINY, '--noisy-episodes', '--baselines', '--seed', '3']
    assert main(['--out', str(a), *args]) == 0
    capsys.readouterr()
    assert main(['--out', str(b), *args, '--dask', 'local', '--dask-workers', '1']) == 0
    assert 'evaluating on the Dask cluster at tcp://127.0.0.1:' in capsys.readouterr().err
    da, db = _json(a), _json(b)
    assert da['best'] == db['best']
    assert [(g['best_cost'], g['nfev']) for g in da['generations']] == \
        [(g['best_cost'], g['nfev']) for g in db['generations']]
    for name in ('random', 'de'):
        for key in ('x', 'fun', 'nfev', 'history'):
            assert da['baselines'][name][key] == db['baselines'][name][key], (name, key)
    ca, cb = (json.loads((p / 'checkpoint.json').read_text()) for p in (a, b))
    assert ca['noise_calls'] == cb['noise_calls'] == 4 and ca['ca'] == cb['ca']
    assert 'dask' not in db['settings']


@pytest.mark.parametrize(('extra', 'message'), [
    (['--dask-workers', '2'], '--dask-workers 2 needs --dask local'),
    (['--dask', 'tcp://h:1', '--dask-workers', '2'], '--dask-workers 2 needs --dask local'),
    (['--dask', 'local', '--dask-workers', '0'], '--dask-workers must be at least 1, got 0'),
    (['--dask', 'localhost'], "--dask localhost: cannot use the Dask scheduler at 'localhost'"),
])
def test_bad_dask_options_exit_2_with_one_line(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str],
                                               extra: list[str], message: str) -> None:
    """Bad --dask / --dask-workers: exit 2, one error line naming the value, no run."""
    out = tmp_path / 'x'
    assert main(['--out', str(out), *TINY, *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('tune_offline: error: ') and message in err[0]
    assert not (out / 'checkpoint.json').exists()
