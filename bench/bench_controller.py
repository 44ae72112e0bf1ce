"""Benchmark of the it2flc_controller core: scalar step and batched FLS evaluations.

Run from the repository root::

    PYTHONPATH=src/it2flc_controller python bench/bench_controller.py [--quick]

Prints, in one table, microseconds per single controller step (the ROS node's path) and
batched FLS evaluations per second, each beside a straightforward numpy Karnik-Mendel
implementation (plain loops over numpy arrays: fuzzify, fire nine rules, sort, iterate KM)
measured in the same run, with the ratio; and the microseconds per ``BatchController.step``
call of the compiled engine (``engine='fast'``) for tuner-sized batches (20 and 640 members)
beside the numpy reference engine. Timings are the best of several repeats on one core.
"""

from __future__ import annotations

import argparse
import platform
import timeit
from collections.abc import Callable

import numpy as np

from it2flc_controller import (
    BatchController,
    Controller,
    ControllerConfig,
    ekm_reduce,
    fls_from_config,
    km_reduce,
    switch_reduce,
)
from it2flc_controller.fuzzy.compiled import compiled_eval_batch, stack_compiled

P0 = 3.7e5


# --- the straightforward baseline ----------------------------------------------------------
def naive_km(fl: np.ndarray, fu: np.ndarray, zl: np.ndarray, zu: np.ndarray
             ) -> tuple[float, float]:
    """Textbook KM on numpy arrays of one evaluation (sort, iterate until the switch holds)."""
    out = []
    for z, left in ((zl, True), (zu, False)):
        i = np.argsort(z)
        y, a, b = z[i], fl[i], fu[i]
        f = (a + b) / 2.0
        c = np.dot(f, y) / np.sum(f)
        while True:
            k = int(np.searchsorted(y, c, side='right'))
            if left:
                f = np.concatenate([b[:k], a[k:]])
            else:
                f = np.concatenate([a[:k], b[k:]])
            s = np.sum(f)
            c_new = np.dot(f, y) / s if s > 0 else 0.0
            if abs(c_new - c) < 1e-15:
                break
            c = c_new
        out.append(c_new)
    return out[0], out[1]


class NaiveController:
    """Same controller as ``Controller`` ('it2', k_pf = 0), written with numpy + naive KM."""

    def __init__(self, cfg: ControllerConfig) -> None:
        self.cfg = cfg
        fls = fls_from_config(cfg)
        self.zl, self.zu = fls.consequents()
        self.c1 = np.array(cfg.e_centers)
        self.s1l, self.s1u = np.array(cfg.e_sigma_lower), np.array(cfg.e_sigma_upper)
        self.c2 = np.array(cfg.de_centers)
        self.s2l, self.s2u = np.array(cfg.de_sigma_lower), np.array(cfg.de_sigma_upper)
        self.t = None
        self.y = 0.0
        self.d = 0.0

    def step(self, t: float, r: float, y: float, p1: float, p2: float) -> float:
        c = self.cfg
        d = 0.0 if self.t is None else (c.tau_d * self.d + (self.y - y)) / (c.tau_d + t - self.t)
        x1 = np.clip(c.kp * (r - y), c.universe_min, c.universe_max)
        x2 = np.clip(c.kd * d, c.universe_min, c.universe_max)
        m1l = np.exp(-0.5 * ((x1 - self.c1) / self.s1l) ** 2)
        m1u = np.exp(-0.5 * ((x1 - self.c1) / self.s1u) ** 2)
        m2l = np.exp(-0.5 * ((x2 - self.c2) / self.s2l) ** 2)
        m2u = np.exp(-0.5 * ((x2 - self.c2) / self.s2u) ** 2)
        fl = np.outer(m1l, m2l).ravel()
        fu = np.outer(m1u, m2u).ravel()
        zl, zr = naive_km(fl, fu, self.zl, self.zu)
        self.t, self.y, self.d = t, y, d
        return float(np.clip(c.ka * (zl + zr) / 2, c.u_min, c.u_max))


# --- timing helpers ------------------------------------------------------------------------
def best_time(fn: Callable[[], object], repeat: int) -> float:
    """Best wall time of ``repeat`` calls [s] (``timeit.repeat``, one call each)."""
    return min(timeit.repeat(fn, number=1, repeat=repeat))


def scalar_us(make: Callable[[], object], n: int, repeat: int) -> float:
    """Microseconds per step of a scalar controller on a tracking trajectory."""
    rng = np.random.default_rng(0)
    y = 0.1 * (1 - np.exp(-np.arange(n) / 50.0)) + rng.normal(0, 1e-4, n)
    t = np.arange(n) * 1e-3
    args = list(zip(t.tolist(), [0.1] * n, y.tolist(), strict=True))

    def run() -> None:
        c = make()
        for tk, rk, yk in args:
            c.step(tk, rk, yk, P0, P0)  # type: ignore[attr-defined]

    return best_time(run, repeat) / n * 1e6


def batch_steps(bc: BatchController, y: np.ndarray, n: int) -> None:
    """``n`` steps of ``bc`` from a reset (1 ms apart, setpoint 0.1 m, positions ``y``)."""
    bc.reset()
    p = np.full(bc.n, P0)
    r = np.full(bc.n, 0.1)
    for k in range(n):
        bc.step(k * 1e-3, r, y, p, p)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='fewer samples (smoke test)')
    args = ap.parse_args()
    n_scalar = 2000 if args.quick else 20000
    n_batch = 20000 if args.quick else 200000
    n_naive = 500 if args.quick else 4000
    repeat = 3 if args.quick else 5

    cfg = ControllerConfig()
    fls = fls_from_config(cfg)
    rng = np.random.default_rng(1)
    x1 = rng.uniform(-1, 1, n_batch)
    x2 = rng.uniform(-1, 1, n_batch)
    fl, fu = fls.firing(x1, x2)
    zl, zu = fls.consequents()
    rows: list[tuple[str, float, str, float, bool]] = []

    # scalar controller step
    us_ours = scalar_us(lambda: Controller(cfg), n_scalar, repeat)
    us_pid = scalar_us(lambda: Controller(cfg.replace(controller_type='pid')), n_scalar, repeat)
    us_naive = scalar_us(lambda: NaiveController(cfg), n_scalar // 4, repeat)
    rows.append(('Controller.step it2 [us/step]', us_ours, 'numpy KM step', us_naive, False))
    rows.append(('Controller.step pid [us/step]', us_pid, 'numpy KM step', us_naive, False))

    # baseline throughput: naive KM looped over evaluations (reduction only and full FLS)
    t_km = best_time(lambda: [naive_km(fl[i], fu[i], zl, zu) for i in range(n_naive)], repeat)
    naive_red = n_naive / t_km
    nc = NaiveController(cfg)

    def naive_full() -> None:
        for i in range(n_naive):
            nc.t = None
            nc.step(0.0, x1[i] / cfg.kp, 0.0, P0, P0)

    naive_fls = n_naive / best_time(naive_full, repeat)

    # batched reducers on precomputed firings (Q = 9 rules)
    for name, fn in (('switch_reduce', switch_reduce), ('ekm_reduce', ekm_reduce),
                     ('km_reduce', km_reduce)):
        t = best_time(lambda fn=fn: fn(fl, fu, zl, zu), repeat)
        rows.append((f'{name} (B={n_batch}, Q=9) [eval/s]', n_batch / t,
                     'numpy KM loop', naive_red, True))
    # full batched FLS evaluations
    t = best_time(lambda: fls(x1, x2), repeat)
    rows.append(('IT2FLS batch, 9 rules, switch [eval/s]', n_batch / t, 'numpy KM FLS loop',
                 naive_fls, True))
    st_same = stack_compiled([fls.compile()] * n_batch)
    t = best_time(lambda: compiled_eval_batch(st_same, x1, x2), repeat)
    rows.append(('compiled_eval_batch, 5 levels [eval/s]', n_batch / t, 'numpy KM FLS loop',
                 naive_fls, True))
    n_ctrl = n_batch // 4
    yb = rng.uniform(-0.05, 0.05, n_ctrl)
    for engine in ('fast', 'reference'):
        bc = BatchController.from_arrays(cfg, n_ctrl, kp=rng.uniform(2, 20, n_ctrl),
                                         kd=rng.uniform(0.05, 0.5, n_ctrl), engine=engine)
        t = best_time(lambda bc=bc: batch_steps(bc, yb, 10), repeat)
        rows.append((f'BatchController.step {engine} (B={n_ctrl}) [member-steps/s]',
                     10 * n_ctrl / t, 'numpy KM FLS loop', naive_fls, True))
    # per-call cost of a tuner-sized batch (20 candidates, x 32 Table 1 corners)
    n_calls = 500 if args.quick else 5000
    for b in (20, 640):
        us = {}
        for engine in ('fast', 'reference'):
            bc = BatchController.from_arrays(cfg, b, kp=rng.uniform(2, 20, b),
                                             kd=rng.uniform(0.05, 0.5, b), engine=engine)
            yb_b = rng.uniform(-0.05, 0.05, b)
            us[engine] = best_time(lambda bc=bc, y=yb_b: batch_steps(bc, y, n_calls),
                                   repeat) / n_calls * 1e6
        rows.append((f'BatchController.step fast (B={b}) [us/call]', us['fast'],
                     'reference engine', us['reference'], False))

    print(f'it2flc_controller benchmark  ({platform.python_implementation()} '
          f'{platform.python_version()}, numpy {np.__version__}, '
          f'{"quick" if args.quick else "full"} run, best of {repeat})')
    w = max(len(r[0]) for r in rows)
    print(f'{"path":<{w}}  {"ours":>12}  {"baseline":<18} {"baseline":>12}  {"speed-up":>9}')
    for name, ours, bname, base, higher_better in rows:
        ratio = ours / base if higher_better else base / ours
        print(f'{name:<{w}}  {ours:>12.4g}  {bname:<18} {base:>12.4g}  {ratio:>8.1f}x')


if __name__ == '__main__':
    main()
