"""The batched cost on a Dask distributed cluster: chunks of a population on worker processes.

:class:`DaskCluster` connects to a cluster: a ``distributed.LocalCluster`` of worker
processes on this machine (one per local core by default, one thread each), or the scheduler
of a running cluster (``tcp://host:8786``). :class:`DaskEvaluator` wraps a
:class:`~ca_tuner.scoring.cost.BatchCost` and is called like it (``fun_batch(X (k, n)) ->
(k,)``, :meth:`DaskEvaluator.evaluate` for every detail): it splits the population's rows into
chunks (one per worker thread by default, or of ``chunk_size`` rows), submits each chunk to the
cluster, where a worker evaluates it with its copy of the cost (the same compiled closed-loop
engine, ``BatchCost.evaluate(chunk, noise_call=c, first_row=r0)``), and gathers the chunks in
order. The cost is sent to the workers once (``Client.scatter``), not with every chunk.

The result equals the in-process evaluation bit for bit, costs and metrics, with or without
noisy episodes: a candidate's cost does not depend on the batch it runs in (module docstring of
:mod:`ca_tuner.scoring.cost`), and its noise is drawn from its own stream, keyed by the call and
its row in the population (:mod:`ca_tuner.scoring.noise`). The evaluator keeps the wrapped
cost's counters as an in-process run would: ``nfev``, ``noise_calls`` (one per call) and the
wall times, the workers' closed-loop, metrics and margin times added up.

First calls: a new worker process imports the packages and loads the numba kernels from their
cache (compiles them where there is none); :meth:`DaskEvaluator.warm_up` (run by default when
the evaluator is made) does that with a closed loop of two periods on every worker, so that the
first population is timed as the others are (:attr:`DaskEvaluator.warm_up_s`).

:meth:`DaskCluster.map` runs any picklable function over a sequence of items on the cluster,
in order (:func:`ca_tuner.scoring.moves.run_moves` takes it as ``mapper``: one move on every
plant per task).

No ROS. ``dask`` and ``distributed`` are imported when a cluster is made, not with this module.
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from types import TracebackType
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError
from ca_tuner.scoring.closed_loop import ClosedLoopResult, simulate_closed_loop
from ca_tuner.scoring.cost import BatchCost, CostEvaluation

if TYPE_CHECKING:
    from distributed import Client, Future, LocalCluster

__all__ = ['DaskCluster', 'DaskEvaluator', 'local_cores']

T = TypeVar('T')
R = TypeVar('R')

#: default time to reach a scheduler, start a local cluster or wait for a worker [s]
DEFAULT_TIMEOUT_S = 60.0


def local_cores() -> int:
    """The cores this process may run on (the default number of local workers)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


async def _probe(address: str, timeout_s: float) -> None:
    """Open and close one connection to the scheduler at ``address`` (OSError if none answers
    within ``timeout_s`` [s], ValueError for a malformed address)."""
    from distributed.comm.core import connect

    comm = await connect(address, timeout=timeout_s)
    await comm.close()


def _positive_int(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        msg = f'{name}={value!r} must be an integer >= 1'
        raise TunerError(msg)
    return int(value)


class DaskCluster:
    """A Dask distributed cluster to evaluate on (module docstring).

    Parameters
    ----------
    address : str, optional
        Scheduler address of a running cluster (``tcp://host:8786``); default None: start a
        ``LocalCluster`` on this machine (loopback only, no dashboard).
    n_workers : int, optional
        Worker processes of the local cluster (one thread each); default :func:`local_cores`.
        Only without ``address``.
    timeout_s : float
        Time [s] to reach the scheduler (or start the local cluster) and to see a worker.

    Raises
    ------
    TunerError
        Bad arguments, or the scheduler at ``address`` not reached within ``timeout_s`` (the
        message names the address).
    """

    def __init__(self, address: str | None = None, *, n_workers: int | None = None,
                 timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        if isinstance(timeout_s, bool) or not isinstance(timeout_s, (int, float)) \
                or not math.isfinite(timeout_s) or timeout_s <= 0.0:
            msg = f'timeout_s={timeout_s!r} [s] must be a positive number'
            raise TunerError(msg)
        if address is not None and (not isinstance(address, str) or not address.strip()):
            msg = f'address={address!r} must be a scheduler address such as tcp://host:8786'
            raise TunerError(msg)
        if address is not None and n_workers is not None:
            msg = (f'n_workers={n_workers!r} is for a local cluster; the cluster at '
                   f'{address!r} has its own workers')
            raise TunerError(msg)
        import dask.config
        from distributed import Client, LocalCluster

        self.timeout_s = float(timeout_s)
        # the workers' and the client's connections get the same patience (a loaded machine
        # can take seconds to start a worker process and connect it)
        patience = {'distributed.comm.timeouts.connect': f'{timeout_s}s'}
        self._cluster: LocalCluster | None = None
        self._client: Client | None = None
        if address is None:
            n = local_cores() if n_workers is None else _positive_int('n_workers', n_workers)
            try:
                with dask.config.set(patience):
                    self._cluster = LocalCluster(
                        n_workers=n, threads_per_worker=1, processes=True, host='127.0.0.1',
                        scheduler_port=0, dashboard_address=None, silence_logs=logging.ERROR)
                    self._client = Client(self._cluster, timeout=self.timeout_s,
                                          set_as_default=False)
            except (OSError, TimeoutError, RuntimeError) as err:
                self.close()
                msg = f'could not start a Dask LocalCluster of {n} worker(s): {err}'
                raise TunerError(msg) from err
            self.address = str(self._cluster.scheduler_address)
            self.local = True
        else:
            self.address = address.strip()
            self.local = False
            try:
                with dask.config.set(patience):
                    # reach the scheduler first: a Client that fails to connect leaves a
                    # half-made client behind, whose clean-up at exit times out noisily
                    asyncio.run(_probe(self.address, self.timeout_s))
                    self._client = Client(self.address, timeout=self.timeout_s,
                                          set_as_default=False)
                    self._client.wait_for_workers(1, timeout=self.timeout_s)
            except (OSError, TimeoutError, ValueError, TypeError) as err:
                self.close()
                msg = f'cannot use the Dask scheduler at {self.address!r}: {err}'
                raise TunerError(msg) from err

    @property
    def client(self) -> Client:
        """The ``distributed.Client`` (:class:`TunerError` once closed)."""
        if self._client is None:
            msg = f'the Dask cluster at {self.address!r} is closed'
            raise TunerError(msg)
        return self._client

    @property
    def n_slots(self) -> int:
        """Worker threads of the cluster now (at least 1)."""
        threads: dict[str, int] = self.client.nthreads()
        return max(1, sum(threads.values()))

    def map(self, fn: Callable[[T], R], items: Iterable[T]) -> list[R]:
        """``[fn(item) for item in items]`` on the cluster, one task per item, in order.

        ``fn`` and the items must pickle (a module-level function, records); an exception of
        a task is raised here.
        """
        client = self.client
        futures = [client.submit(fn, item, pure=False) for item in items]
        try:
            out: list[R] = client.gather(futures)
        finally:
            for f in futures:
                f.release()
        return out

    def close(self) -> None:
        """Close the client and, for a local cluster, stop its workers (idempotent)."""
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __enter__(self) -> DaskCluster:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def __repr__(self) -> str:
        kind = 'local' if self.local else 'remote'
        return f'DaskCluster({kind}, {self.address!r})'


# ------------------------------------------------------------------ on the workers
def _evaluate_chunk(cost: BatchCost, x: NDArray[np.float64], noise_call: int | None,
                    first_row: int, keep_result: bool
                    ) -> tuple[CostEvaluation, tuple[float, float, float]]:
    """A chunk of a population on a worker: its evaluation and the wall times [s] it took in
    the closed loop, the metrics and the margins."""
    before = (cost.sim_wall_s, cost.metrics_wall_s, cost.margins_wall_s)
    ev = cost.evaluate(x, keep_result=keep_result, noise_call=noise_call, first_row=first_row)
    return ev, (cost.sim_wall_s - before[0], cost.metrics_wall_s - before[1],
                cost.margins_wall_s - before[2])


def _warm_up(cost: BatchCost) -> float:
    """Load (or compile) the kernels of ``cost``'s engine on a worker: a closed loop of two
    periods of its base config on its first plant; the wall time [s]."""
    t0 = time.perf_counter()
    simulate_closed_loop(cost.base_config, cost.plants[0], cost.profile, 2.0 * cost.dt_s,
                         cost.dt_s, engine=cost.engine, record='minimal')
    return time.perf_counter() - t0


# ------------------------------------------------------------------ on the client
def _merge_results(parts: Sequence[ClosedLoopResult | None]) -> ClosedLoopResult | None:
    """The closed-loop runs of consecutive chunks as one (members in chunk order)."""
    runs = [r for r in parts if r is not None]
    if not runs:
        return None
    if len(runs) == 1:
        return runs[0]

    def cat(name: str, axis: int) -> Any:
        values = [getattr(r, name) for r in runs]
        return None if values[0] is None else np.concatenate(values, axis=axis)

    first = runs[0]
    return ClosedLoopResult(
        t_s=first.t_s, setpoint_m=cat('setpoint_m', 1), position_m=cat('position_m', 1),
        measured_m=cat('measured_m', 1), command_v=cat('command_v', 1),
        saturated=cat('saturated', 1), hit_stop=cat('hit_stop', 0),
        initial_position_m=cat('initial_position_m', 0), dt_s=first.dt_s,
        u_limits=cat('u_limits', 0), velocity_m_s=cat('velocity_m_s', 1),
        pressure_1_pa=cat('pressure_1_pa', 1), pressure_2_pa=cat('pressure_2_pa', 1),
        spool_m=cat('spool_m', 1))


def _merge(x: NDArray[np.float64], parts: Sequence[CostEvaluation]) -> CostEvaluation:
    """The evaluations of consecutive chunks of ``x`` as one."""
    penalties = [p.margin_penalty for p in parts]
    return CostEvaluation(
        x=x, cost=np.concatenate([p.cost for p in parts]),
        member_cost=np.concatenate([p.member_cost for p in parts], axis=0),
        failed=np.concatenate([p.failed for p in parts], axis=0),
        metrics=[row for p in parts for row in p.metrics],
        configs=[c for p in parts for c in p.configs],
        result=_merge_results([p.result for p in parts]),
        margin_penalty=None if any(q is None for q in penalties)
        else np.concatenate(penalties))  # type: ignore[arg-type]


class DaskEvaluator:
    """The batched cost ``cost`` evaluated on a Dask cluster, chunk by chunk (module
    docstring); callable as ``fun_batch(X (k, n)) -> (k,)``.

    Parameters
    ----------
    cost : BatchCost
        The cost (e.g. of :func:`~ca_tuner.scoring.cost.make_cost`); its counters are kept as
        an in-process evaluation keeps them. It is sent to the workers once, here: a cost
        changed afterwards needs a new evaluator (the noise call index is passed per call).
    cluster : DaskCluster, str or None
        The cluster; a scheduler address or None (a local cluster of ``n_workers``) makes one
        that :meth:`close` closes.
    n_workers : int, optional
        Workers of a local cluster made here (default: every local core).
    chunk_size : int, optional
        Rows per chunk (the last one may be shorter); default ``ceil(k / n_slots)``: one
        chunk per worker thread.
    warm_up : bool
        Load the compiled kernels on every worker now (:meth:`warm_up`).
    timeout_s : float
        Of a cluster made here (:class:`DaskCluster`).
    """

    def __init__(self, cost: BatchCost, cluster: DaskCluster | str | None = None, *,
                 n_workers: int | None = None, chunk_size: int | None = None,
                 warm_up: bool = True, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        if not isinstance(cost, BatchCost):
            msg = f'cost must be a BatchCost, got {cost!r}'
            raise TunerError(msg)
        self.chunk_size = None if chunk_size is None else _positive_int('chunk_size',
                                                                        chunk_size)
        self.cost = cost
        self._owned = not isinstance(cluster, DaskCluster)
        if isinstance(cluster, DaskCluster):
            if n_workers is not None:
                msg = f'n_workers={n_workers!r} is for a cluster made here, not {cluster!r}'
                raise TunerError(msg)
            self.cluster = cluster
        else:
            self.cluster = DaskCluster(cluster, n_workers=n_workers, timeout_s=timeout_s)
        self.warm_up_s: dict[str, float] = {}
        try:
            self._cost_future: Future[BatchCost] = self.cluster.client.scatter(
                cost, broadcast=True, hash=False)
            if warm_up:
                self.warm_up()
        except BaseException:
            self.close()
            raise

    @property
    def space(self) -> Any:
        """The cost's search space."""
        return self.cost.space

    @property
    def nfev(self) -> int:
        """Candidates evaluated so far (the wrapped cost's counter)."""
        return self.cost.nfev

    def warm_up(self) -> dict[str, float]:
        """Load the kernels on every worker (module docstring): ``{worker: seconds}``."""
        client = self.cluster.client
        workers = list(client.nthreads())
        futures = [client.submit(_warm_up, self._cost_future, workers=[w],
                                 allow_other_workers=False, pure=False) for w in workers]
        seconds = client.gather(futures)
        self.warm_up_s = {w: float(s) for w, s in zip(workers, seconds)}
        return dict(self.warm_up_s)

    def chunks(self, k: int) -> list[tuple[int, int]]:
        """The ``(start, stop)`` rows of the chunks of a population of ``k`` rows."""
        size = self.chunk_size or max(1, math.ceil(k / self.cluster.n_slots))
        return [(a, min(a + size, k)) for a in range(0, k, size)]

    def evaluate(self, x: ArrayLike, *, keep_result: bool = False) -> CostEvaluation:
        """Evaluate candidates ``x`` (k, n) on the cluster; what ``cost.evaluate(x)`` gives."""
        X = np.atleast_2d(np.asarray(x, dtype=float))
        cost = self.cost
        if X.ndim != 2 or X.shape[1] != cost.space.n or X.shape[0] == 0:
            return cost.evaluate(X, keep_result=keep_result)  # its error, or nothing to do
        call = cost.noise_calls if cost.noise is not None else None
        client = self.cluster.client
        futures = [client.submit(_evaluate_chunk, self._cost_future, X[a:b], call, a,
                                 keep_result, pure=False) for a, b in self.chunks(X.shape[0])]
        try:
            parts = client.gather(futures)
        except (OSError, TimeoutError) as err:
            msg = f'evaluation on the Dask cluster at {self.cluster.address!r} failed: {err}'
            raise TunerError(msg) from err
        finally:
            for f in futures:
                f.release()
        cost.nfev += X.shape[0]
        if cost.noise is not None:
            cost.noise_calls += 1
        for _, (sim, met, mar) in parts:
            cost.sim_wall_s += sim
            cost.metrics_wall_s += met
            cost.margins_wall_s += mar
        return _merge(X, [ev for ev, _ in parts])

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        """Aggregated costs (k,) of candidates ``x`` (k, n); always finite."""
        return self.evaluate(x).cost

    def close(self) -> None:
        """Release the workers' copy of the cost; close the cluster if it was made here."""
        future = getattr(self, '_cost_future', None)
        if future is not None and self.cluster._client is not None:
            future.release()
        self._cost_future = None  # type: ignore[assignment]
        if self._owned:
            self.cluster.close()

    def __enter__(self) -> DaskEvaluator:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
