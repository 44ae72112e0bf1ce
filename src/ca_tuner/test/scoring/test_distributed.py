"""Tests of the batched cost on Dask distributed (ca_tuner.scoring.distributed): a LocalCluster
of 2 worker processes gives the in-process result bit for bit, with and without noise."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np
import pytest

from ca_tuner.errors import TunerError
from ca_tuner.records import StepMetrics
from ca_tuner.scoring.cost import CostEvaluation, make_cost
from ca_tuner.scoring.distributed import DaskCluster, DaskEvaluator, local_cores
from ca_tuner.scoring.margins import MarginLimits
from ca_tuner.scoring.moves import move_plants, run_moves, standard_moves
from ca_tuner.scoring.noise import EpisodeNoise
from ca_tuner.tuning.offline import offline_space
from it2flc_controller import ControllerConfig
from pneu_plant_sim.params import PlantParams, corners
from pneu_plant_sim.sensor import SensorModel

SPACE = offline_space(['Kp', 'Kd', 'Ka', 'k_pf'])
#: 7 candidates around the default gains, one of them invalid (NaN): 7 is no multiple of the
#: chunk sizes tried
X = np.array([[5.5, 0.04, 8.0, 0.0], [9.0, 0.08, 14.0, 0.02], [3.0, 0.02, 5.0, 0.0],
              [np.nan, 0.04, 8.0, 0.0], [12.0, 0.15, 30.0, 0.05], [6.0, 0.05, 9.0, 0.01],
              [20.0, 0.3, 60.0, 0.08]])
CORNERS = [p for _, p in corners()[:3]]
#: a generous limit for a loaded machine [s]: starting 2 worker processes takes a few seconds
TIMEOUT_S = 120.0


@pytest.fixture(scope='module')
def cluster() -> Iterator[DaskCluster]:
    with DaskCluster(n_workers=2, timeout_s=TIMEOUT_S) as c:
        yield c


def _same_metrics(a: list[list[StepMetrics | None]], b: list[list[StepMetrics | None]]) -> bool:
    """Equal metrics, NaN equal to NaN (a pickled NaN is another object)."""
    if len(a) != len(b):
        return False
    for ra, rb in zip(a, b, strict=True):
        for ma, mb in zip(ra, rb, strict=True):
            if (ma is None) != (mb is None):
                return False
            if ma is not None and mb is not None and not np.array_equal(
                    np.array(dataclasses.astuple(ma), dtype=float),
                    np.array(dataclasses.astuple(mb), dtype=float), equal_nan=True):
                return False
    return True


def _assert_same(dist: CostEvaluation, local: CostEvaluation) -> None:
    assert np.array_equal(dist.x, local.x, equal_nan=True)
    assert np.array_equal(dist.cost, local.cost)
    assert np.array_equal(dist.member_cost, local.member_cost)
    assert np.array_equal(dist.failed, local.failed)
    assert dist.margin_penalty is not None and local.margin_penalty is not None
    assert np.array_equal(dist.margin_penalty, local.margin_penalty)
    assert dist.configs == local.configs
    assert _same_metrics(dist.metrics, local.metrics)


@pytest.mark.parametrize('kw', [
    {},
    {'noise': EpisodeNoise(seed=5)},
    {'mode': 'worst', 'plants': CORNERS, 'noise': EpisodeNoise(seed=2, load_time='start')},
    {'mode': 'mean', 'plants': CORNERS,
     'margin_limits': MarginLimits(), 'margin_plants': [('nominal', PlantParams.nominal())]},
], ids=['nominal', 'noisy', 'worst-noisy', 'mean-margins'])
def test_distributed_equals_in_process_bit_for_bit(cluster: DaskCluster,
                                                   kw: dict[str, object]) -> None:
    """Costs, member costs, failures, margin penalties and metrics of a 2-worker cluster are
    those of the in-process cost, bit for bit, for chunks of 3 rows (7 = 3 + 3 + 1) and one
    chunk per worker, over two calls (a noisy cost's second call draws the second streams);
    the counters are those of the in-process cost."""
    local = make_cost(SPACE, t_end_s=0.4, **kw)  # type: ignore[arg-type]
    calls = [X, X[::-1], X[:2]]
    want = [local.evaluate(x) for x in calls]
    for chunk in (3, None):
        remote = make_cost(SPACE, t_end_s=0.4, **kw)  # type: ignore[arg-type]
        with DaskEvaluator(remote, cluster, chunk_size=chunk) as ev:
            assert ev.chunks(7) == ([(0, 3), (3, 6), (6, 7)] if chunk else [(0, 4), (4, 7)])
            for x, w in zip(calls, want, strict=True):
                _assert_same(ev.evaluate(x), w)
        assert remote.nfev == local.nfev == 16
        assert remote.noise_calls == local.noise_calls == (3 if 'noise' in kw else 0)
        assert remote.sim_wall_s > 0.0 and remote.metrics_wall_s > 0.0


def test_kept_results_are_joined_in_member_order(cluster: DaskCluster) -> None:
    """keep_result=True: the chunks' closed-loop runs joined are the in-process run (members of
    the valid candidates in order), every recorded array bit for bit."""
    kw = {'mode': 'worst', 'plants': CORNERS, 'noise': EpisodeNoise(seed=8)}
    local = make_cost(SPACE, t_end_s=0.3, **kw).evaluate(X, keep_result=True)  # type: ignore
    with DaskEvaluator(make_cost(SPACE, t_end_s=0.3, **kw), cluster,  # type: ignore[arg-type]
                       chunk_size=2) as ev:
        got = ev.evaluate(X, keep_result=True)
    assert got.result is not None and local.result is not None
    assert got.result.n_members == local.result.n_members == 6 * 3
    for f in dataclasses.fields(local.result):
        a, b = getattr(got.result, f.name), getattr(local.result, f.name)
        if isinstance(b, np.ndarray):
            assert np.array_equal(a, b), f.name
        else:
            assert a == b, f.name


def test_an_address_reaches_the_same_cluster(cluster: DaskCluster) -> None:
    """A scheduler address (a 'real' cluster: here the local one's) evaluates the same; closing
    that client leaves the cluster running."""
    cost = make_cost(SPACE, t_end_s=0.3)
    with DaskCluster(cluster.address, timeout_s=TIMEOUT_S) as remote:
        assert not remote.local and remote.n_slots == 2
        with DaskEvaluator(cost, remote, warm_up=False) as ev:
            assert np.array_equal(ev(X), make_cost(SPACE, t_end_s=0.3)(X))
    assert cluster.n_slots == 2


def test_warm_up_runs_on_every_worker(cluster: DaskCluster) -> None:
    """The warm-up loads the kernels on each worker and reports its seconds."""
    with DaskEvaluator(make_cost(SPACE, t_end_s=0.1), cluster) as ev:
        assert set(ev.warm_up_s) == set(cluster.client.nthreads())
        assert all(s > 0.0 for s in ev.warm_up_s.values())


def test_moves_on_the_cluster_equal_the_moves_here(cluster: DaskCluster) -> None:
    """run_moves(mapper=cluster.map): one move per task, the same metrics bit for bit (the
    sensor noise is seeded per move)."""
    plants = move_plants()[:3]
    moves = [m for m in standard_moves() if '100 mm' in m.name or m.kind != 'step'][:3]
    moves = [dataclasses.replace(m, t_end_s=1.2) for m in moves]
    sensor = SensorModel(q_position=1e-6, noise_pressure=300.0)
    kw = {'sensor': sensor, 'seed': 4, 'window_s': 0.5}
    here = run_moves(ControllerConfig(), plants, moves, **kw)  # type: ignore[arg-type]
    there = run_moves(ControllerConfig(), plants, moves, mapper=cluster.map,
                      **kw)  # type: ignore[arg-type]
    assert len(here) == len(there) == 9
    for a, b in zip(here, there, strict=True):
        assert (a.move, a.plant) == (b.move, b.plant)
        assert np.array_equal(np.array(dataclasses.astuple(a)[3:], dtype=float),
                              np.array(dataclasses.astuple(b)[3:], dtype=float),
                              equal_nan=True)


def test_task_errors_reach_the_caller(cluster: DaskCluster) -> None:
    """A TunerError raised on a worker (a start jitter beyond the end stops) is raised here."""
    cost = make_cost(SPACE, t_end_s=0.1, noise=EpisodeNoise(start_jitter_m=1.0))
    with DaskEvaluator(cost, cluster, warm_up=False) as ev, \
            pytest.raises(TunerError, match='end stops'):
        ev(np.repeat(X[:1], 8, axis=0))


def test_bad_address_is_an_error_naming_it() -> None:
    """No scheduler at an address: TunerError naming it within the timeout; a malformed one
    at once."""
    with pytest.raises(TunerError, match=r"scheduler at 'tcp://127\.0\.0\.1:1'.*Timed out"):
        DaskCluster('tcp://127.0.0.1:1', timeout_s=1.0)
    with pytest.raises(TunerError, match=r"scheduler at 'localhost'.*port"):
        DaskCluster('localhost', timeout_s=1.0)
    with pytest.raises(TunerError, match=r"'nosuch://x'.*scheme"):
        DaskEvaluator(make_cost(SPACE), 'nosuch://x', timeout_s=1.0)


def test_bad_arguments_name_the_value(cluster: DaskCluster) -> None:
    """Arguments are checked before any work, each message naming the value."""
    cost = make_cost(SPACE, t_end_s=0.1)
    with pytest.raises(TunerError, match='n_workers=2 is for a local cluster'):
        DaskCluster('tcp://127.0.0.1:1', n_workers=2)
    with pytest.raises(TunerError, match='n_workers=0 must be an integer >= 1'):
        DaskCluster(n_workers=0)
    with pytest.raises(TunerError, match=r'timeout_s=-1\.0'):
        DaskCluster(timeout_s=-1.0)
    with pytest.raises(TunerError, match="address=' '"):
        DaskCluster(' ')
    with pytest.raises(TunerError, match='chunk_size=0'):
        DaskEvaluator(cost, cluster, chunk_size=0)
    with pytest.raises(TunerError, match='n_workers=3 is for a cluster made here'):
        DaskEvaluator(cost, cluster, n_workers=3)
    with pytest.raises(TunerError, match="cost must be a BatchCost, got 'cost'"):
        DaskEvaluator('cost', cluster)  # type: ignore[arg-type]
    with DaskEvaluator(cost, cluster, warm_up=False) as ev, \
            pytest.raises(TunerError, match=r'x must have shape \(k, 4\)'):
        ev(np.zeros((2, 3)))
    assert local_cores() >= 1


def test_a_closed_cluster_says_so(cluster: DaskCluster) -> None:
    """After close() (twice is fine) the client is gone and says so, naming the address."""
    c = DaskCluster(cluster.address, timeout_s=TIMEOUT_S)
    c.close()
    c.close()
    with pytest.raises(TunerError, match=f'cluster at {cluster.address!r} is closed'):
        c.n_slots  # noqa: B018
    assert cluster.n_slots == 2
