"""Throughput and accuracy of the plant integrator (pneu_plant_sim).

Run: ``PYTHONPATH=src/pneu_plant_sim python bench/bench_plant.py [--quick]``

Prints trajectory-seconds simulated per wall-clock second for

* one trajectory through :class:`PlantStepper` (the sim node's path, one call per 1 ms period),
* a batch of 256 parameter sets over 3 s: :func:`simulate` (whole open-loop run in numba) and a
  closed loop through :func:`step_batch` once per period with a P controller in numpy between
  calls (the tuner's path),

beside ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-6) on the same model and the plain numpy
batch loop (:func:`step_batch_numpy`), measured in the same run, with ratios; then the accuracy
of the chosen step against a 10x finer step and against a tight DOP853 reference.
Targets: >= 50 for the single trajectory, >= 1000 for the batch of 256.
"""

from __future__ import annotations

import argparse
import time
import timeit

import numpy as np
from scipy.integrate import solve_ivp

from pneu_plant_sim.integrate import PlantStepper, choose_substeps, simulate, step_batch
from pneu_plant_sim.model import X, initial_state, project, rhs
from pneu_plant_sim.params import PlantParams, sample, stack

DT = 1e-3


def square_wave(n_periods: int, amplitude: float = 1.0, half: int = 100) -> np.ndarray:
    """Voltage per period [V]: +-amplitude, switching every ``half`` periods."""
    k = np.arange(n_periods)
    return np.where((k // half) % 2 == 0, amplitude, -amplitude)


def best_of(fn, repeat: int = 3) -> float:
    """Smallest wall time [s] of ``repeat`` calls (``timeit.repeat``, one call each)."""
    return min(timeit.repeat(fn, number=1, repeat=repeat))


def run_stepper(p: PlantParams, u: np.ndarray) -> None:
    st = PlantStepper(p)
    for uk in u:
        st.step(uk)


def run_closed_loop(batch, n_periods: int, n_sub: int) -> np.ndarray:
    x = initial_state(batch)
    fd = np.zeros(len(batch))
    target = batch.x_init + 0.1
    for _ in range(n_periods):
        u = np.clip(200.0 * (target - x[:, X]), -10.0, 10.0)
        x = step_batch(x, u, fd, batch, DT, n_sub, out=x)
    return x


def closed_loop_trajectory(batch, n_periods: int, n_sub: int) -> np.ndarray:
    """P control to +0.1 m then -0.1 m (saturating, fast); states per period (N+1, B, 5)."""
    x = initial_state(batch)
    fd = np.zeros(len(batch))
    out = [x.copy()]
    for k in range(n_periods):
        r = 0.1 if k < n_periods // 2 else -0.1
        u = np.clip(200.0 * (r - x[:, X]), -10.0, 10.0)
        x = step_batch(x, u, fd, batch, DT, n_sub)
        out.append(x)
    return np.array(out)


def solve_ivp_run(p: PlantParams, u: np.ndarray, method: str = 'RK45', rtol: float = 1e-6,
                  atol_scale: float = 1e-6) -> np.ndarray:
    """Same open-loop run with solve_ivp, restarted at every voltage change (ZOH)."""
    x = initial_state(p)
    atol = atol_scale * np.array([1e-3, 1e-2, 1e3, 1e3, 1e-6])
    out = [x]
    k = 0
    while k < u.size:
        j = k
        while j < u.size and u[j] == u[k]:
            j += 1
        t_eval = np.arange(k + 1, j + 1) * DT
        sol = solve_ivp(lambda t, y, uk=u[k]: rhs(t, y, uk, p), (k * DT, j * DT), x,
                        method=method, rtol=rtol, atol=atol, t_eval=t_eval)
        states = project(sol.y.T, p)
        out.extend(states)
        x = states[-1]
        k = j
    return np.array(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='shorter baselines')
    args = parser.parse_args()
    nom = PlantParams.nominal()
    n_sub = choose_substeps(nom, DT)
    batch = stack(sample(256, 0))
    n_sub_b = choose_substeps(batch, DT)
    t_end = 3.0
    n_per = int(round(t_end / DT))
    u = square_wave(n_per)

    # warm up (numba compile or cache load)
    t0 = time.perf_counter()
    PlantStepper(nom).step(0.0)
    simulate(batch, u[:2])
    run_closed_loop(batch, 2, n_sub_b)
    compile_s = time.perf_counter() - t0

    rows: list[tuple[str, float, float]] = []   # (name, trajectory-seconds, wall seconds)
    w = best_of(lambda: run_stepper(nom, u))
    rows.append(('PlantStepper, 1 trajectory, 3 s', t_end, w))
    t_short = 0.3 if args.quick else 1.0
    u_short = u[:int(round(t_short / DT))]
    w = best_of(lambda: solve_ivp_run(nom, u_short), repeat=1)
    rows.append((f'solve_ivp RK45 rtol 1e-6, 1 trajectory, {t_short:g} s', t_short, w))
    w = best_of(lambda: simulate(batch, u))
    rows.append(('simulate (numba), 256 sets, 3 s', 256 * t_end, w))
    w = best_of(lambda: run_closed_loop(batch, n_per, n_sub_b))
    rows.append(('step_batch loop + P control, 256 sets, 3 s', 256 * t_end, w))
    t_np = 0.1 if args.quick else 0.3
    u_np = u[:int(round(t_np / DT))]
    w = best_of(lambda: simulate(batch, u_np, fast=False), repeat=1)
    rows.append((f'numpy batch loop, 256 sets, {t_np:g} s', 256 * t_np, w))

    print(f'substeps per 1 ms period: {n_sub} (nominal), {n_sub_b} (batch); '
          f'numba warm-up {compile_s:.2f} s')
    print()
    ref_rate = {'single': rows[1][1] / rows[1][2], 'batch': rows[4][1] / rows[4][2]}
    print(f'{"path":50s} {"traj-s":>8s} {"wall s":>8s} {"traj-s/s":>10s} {"ratio":>10s}')
    for name, ts, wall in rows:
        rate = ts / wall
        base = ref_rate['batch'] if '256' in name else ref_rate['single']
        print(f'{name:50s} {ts:8.1f} {wall:8.3f} {rate:10.1f} {rate / base:9.1f}x')
    print('(ratio: against solve_ivp for one trajectory, against the numpy loop for 256 sets)')

    # per-call overhead of step_batch
    print()
    for nb in (1, 256):
        b = stack(sample(nb, 1))
        x = initial_state(b)
        uu = np.ones(nb)
        fd = np.zeros(nb)
        step_batch(x, uu, fd, b, DT, n_sub_b, out=x)
        reps = 2000 if nb == 1 else 300
        wall = best_of(lambda: [step_batch(x, uu, fd, b, DT, n_sub_b, out=x)  # noqa: B023
                                for _ in range(reps)])  # noqa: B023 - timed in this pass
        print(f'step_batch B={nb:3d}: {wall / reps * 1e6:8.1f} us per call (1 ms period)')
    st = PlantStepper(nom)
    wall = best_of(lambda: [st.step(1.0) for _ in range(3000)])
    print(f'PlantStepper.step:  {wall / 3000 * 1e6:8.2f} us per call (budget 20 us)')

    # accuracy
    print()
    _, coarse = simulate(stack(sample(32, 2)), u, substeps=n_sub_b)
    _, fine = simulate(stack(sample(32, 2)), u, substeps=10 * n_sub_b)
    err = np.abs(coarse - fine).max(axis=(0, 1))
    print(f'open loop +-1 V square wave, 32 sets, 3 s: {n_sub_b} vs {10 * n_sub_b} substeps: '
          f'max |dx| {err[0]:.2e} m, |dv| {err[1]:.2e} m/s, |dP| {max(err[2], err[3]):.2e} Pa')
    x14 = closed_loop_trajectory(stack(sample(32, 2)), 1500, n_sub_b)
    x140 = closed_loop_trajectory(stack(sample(32, 2)), 1500, 10 * n_sub_b)
    err = np.abs(x14 - x140).max(axis=(0, 1))
    print(f'closed loop (saturating P, 0.1/-0.1 m), 32 sets, 1.5 s: {n_sub_b} vs '
          f'{10 * n_sub_b}: max |dx| {err[0]:.2e} m, |dv| {err[1]:.2e} m/s, '
          f'|dP| {max(err[2], err[3]):.2e} Pa')
    t_ref = 0.5
    u_ref = u[:int(round(t_ref / DT))]
    ref = solve_ivp_run(nom, u_ref, method='DOP853', rtol=1e-11, atol_scale=1e-9)
    _, ours = simulate(nom, u_ref)
    err = np.abs(ours - ref).max(axis=0)
    print(f'vs solve_ivp DOP853 rtol 1e-11, nominal, {t_ref} s: |dx| {err[0]:.2e} m, '
          f'|dv| {err[1]:.2e} m/s, |dP| {max(err[2], err[3]):.2e} Pa')


if __name__ == '__main__':
    main()
