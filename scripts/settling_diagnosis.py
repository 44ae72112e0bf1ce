"""Where the 2 % settling time of the 100 mm steps goes, for the shipped realistic files.

For each file ``src/it2flc_controller/config/realistic_32mm_{it2,t1,pid}.yaml`` the six 100 mm
step moves of ``standard_moves`` on the 19 plants of ``move_plants`` of
``src/pneu_plant_sim/config/realistic_32mm.yaml`` run as ``run_moves`` runs them (the preset's
sensor model, noise seed 0, each move with its noise stream of the whole benchmark: the figures
of ``bench/bench_moves.py``). For the worst move and plant of each file it prints the phases of
the run:

* the approach: peak speed and its time, the time the command is saturated, the first time the
  command reverses (braking), the first entry into the 2 % band (2 mm);
* what follows the first entry: overshoot, the band exits, the time spent outside the band
  stalled (``|v| < 5 mm/s``: stopped short, waiting for a breakaway) and moving;
* the compensation zone that is active (normal law / fine zone ``|e| < e_fine`` / rest zone,
  reconstructed from the measured error as the controller sees it) and the time in each;

and, beside it, the full-valve reach of the same plant and move
(:func:`ca_tuner.scoring.floor.settling_floor` without the bang-bang search: its band entry and
its peak speed). ``--trace`` prints the worst run every ``--every`` ms.

    python scripts/settling_diagnosis.py [--type it2] [--trace] [--every 10]

(run in the built workspace: ``source scripts/env.sh`` first; about 1 min of CPU, one process).
doc/controller.md, section 'Friction and overlap compensation', 'Limits', shows its output.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ca_tuner.records import Trace
from ca_tuner.scoring.floor import settling_floor
from ca_tuner.scoring.metrics import step_metrics
from ca_tuner.scoring.moves import Move, move_loops, move_plants, standard_moves
from ca_tuner.tuning.offline import load_params_yaml
from it2flc_controller import CONTROLLER_TYPES, ControllerConfig
from pneu_plant_sim.driver.preset import load_preset
from pneu_plant_sim.params import PlantParams
from pneu_plant_sim.sensor import SensorModel

ROOT = Path(__file__).resolve().parents[1]
PRESET = ROOT / 'src' / 'pneu_plant_sim' / 'config' / 'realistic_32mm.yaml'
CONFIG_DIR = ROOT / 'src' / 'it2flc_controller' / 'config'
STEP_M = 0.1
#: settling band of the 100 mm steps [-] (the benchmark's 2 %)
BAND = 0.02
#: speed [m/s] below which a piston outside the band counts as stalled
STALL_M_S = 5.0e-3
ZONES = ('normal', 'fine', 'rest')


@dataclass(frozen=True)
class Breakdown:
    """The phases of one 100 mm step run (SI units; module docstring)."""

    settle_s: float
    first_entry_s: float
    peak_speed_m_s: float
    peak_time_s: float
    saturated_s: float
    first_reversal_s: float
    overshoot_pct: float
    exits: int
    stalled_out_s: float
    moving_out_s: float
    zone_s: dict[str, float]
    zone_at_settle: str


def zones(config: ControllerConfig, e_meas: np.ndarray) -> np.ndarray:
    """Index into :data:`ZONES` per sample: the compensation zone of the measured error."""
    out = np.zeros(e_meas.size, dtype=int)
    rest = False
    for k, e in enumerate(np.abs(e_meas)):
        if config.e_rest > 0.0:
            rest = bool(e <= config.e_rest + config.e_rest_hyst) if rest \
                else bool(e < config.e_rest)
        if rest:
            out[k] = 2
        elif e < config.e_fine:
            out[k] = 1
    return out


def breakdown(config: ControllerConfig, move: Move, tr: Trace, y_true: np.ndarray
              ) -> Breakdown:
    """The phases of one run (the settling from the measured position, as the benchmark)."""
    t, r, y, u, v = tr.t_s, tr.setpoint_m, tr.position_m, tr.command_v, tr.velocity_m_s
    m = step_metrics(t, r, y, u, saturated=tr.saturated, settle_band=BAND, ss_window_s=1.0)
    band = BAND * abs(move.size_m)
    s = math.copysign(1.0, move.size_m)
    e = r - y
    inside = np.abs(e) <= band
    k_in = int(np.argmax(inside)) if inside.any() else len(t) - 1
    k_settle = min(int(np.searchsorted(t, m.settling_time_s)), len(t) - 1)
    k_peak = int(np.argmax(np.abs(v)))
    rev = np.nonzero(s * u < 0.0)[0]
    dt = float(t[1] - t[0])
    exits = int(np.sum(inside[k_in:-1] & ~inside[k_in + 1:]))
    out_after = ~inside[k_in:k_settle]
    slow = np.abs(v[k_in:k_settle]) < STALL_M_S
    z = zones(config, e)
    return Breakdown(
        settle_s=m.settling_time_s, first_entry_s=float(t[k_in]),
        peak_speed_m_s=float(abs(v[k_peak])), peak_time_s=float(t[k_peak]),
        saturated_s=float(np.sum(tr.saturated[:k_in]) * dt),
        first_reversal_s=float(t[rev[0]]) if rev.size else math.inf,
        overshoot_pct=100.0 * max(0.0, float(np.max(s * (y_true - y_true[0]))) / abs(move.size_m)
                                  - 1.0),
        exits=exits, stalled_out_s=float(np.sum(out_after & slow) * dt),
        moving_out_s=float(np.sum(out_after & ~slow) * dt),
        zone_s={name: float(np.sum(z[:k_settle] == i) * dt) for i, name in enumerate(ZONES)},
        zone_at_settle=ZONES[int(z[k_settle])])


def is_big(move: Move) -> bool:
    """A 100 mm step of the benchmark."""
    return move.kind == 'step' and math.isclose(abs(move.size_m), STEP_M)


def first_below(t: np.ndarray, e: np.ndarray, level: float) -> float:
    """First time [s] of ``|e| <= level`` (inf: never)."""
    hit = np.abs(e) <= level
    return float(t[int(np.argmax(hit))]) if hit.any() else math.inf


def worst_run(config: ControllerConfig, plants: list[tuple[str, PlantParams]],
              moves: list[Move], sensor: SensorModel | None
              ) -> tuple[tuple[Move, str, PlantParams, Trace, np.ndarray, float], np.ndarray]:
    """The 100 mm step and plant of the largest settling time (the benchmark's noise), and per
    run of every 100 mm step ``(first |e| <= 10 mm, first band entry, settling)`` [s]."""
    best: tuple[Move, str, PlantParams, Trace, np.ndarray, float] | None = None
    phases: list[tuple[float, float, float]] = []
    for move, res in move_loops(config, plants, moves, sensor=sensor, seed=0, select=is_big):
        for j, tr in enumerate(res.traces()):
            settle = step_metrics(tr.t_s, tr.setpoint_m, tr.position_m, tr.command_v,
                                  settle_band=BAND).settling_time_s
            e = tr.setpoint_m - tr.position_m
            phases.append((first_below(tr.t_s, e, 0.1 * STEP_M),
                           first_below(tr.t_s, e, BAND * STEP_M), settle))
            if best is None or settle > best[5]:
                best = (move, plants[j][0], plants[j][1], tr, res.position_m[:, j].copy(),
                        settle)
    assert best is not None
    return best, np.array(phases)


def main() -> int:
    """Print the breakdown per type."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--type', choices=CONTROLLER_TYPES, action='append')
    ap.add_argument('--config', type=Path, help='a parameter file instead of the shipped one')
    ap.add_argument('--trace', action='store_true', help='print the worst run')
    ap.add_argument('--every', type=int, default=10, help='trace period [ms]')
    args = ap.parse_args()
    sim = load_preset(PRESET)
    plants = move_plants(sim.params)
    moves = standard_moves(sim.params)
    for kind in args.type or CONTROLLER_TYPES:
        path = args.config or CONFIG_DIR / f'realistic_32mm_{kind}.yaml'
        config = ControllerConfig.from_params(load_params_yaml(path))
        (move, plant, params, tr, y_true, _), ph = worst_run(config, plants, moves,
                                                            sim.sensor)
        after = ph[:, 2] - ph[:, 1]
        print(f'{config.controller_type}: {len(ph)} runs of the 100 mm steps, worst / mean: '
              f'|e| <= 10 mm at {ph[:, 0].max():.3f} / {ph[:, 0].mean():.3f} s, band entry '
              f'{ph[:, 1].max():.3f} / {ph[:, 1].mean():.3f} s (10 mm to the band '
              f'{(ph[:, 1] - ph[:, 0]).max():.3f} / {(ph[:, 1] - ph[:, 0]).mean():.3f} s), '
              f'settling {ph[:, 2].max():.3f} / {ph[:, 2].mean():.3f} s; settling after the '
              f'entry {after.max():.3f} / {after.mean():.3f} s, more than 20 ms in '
              f'{int(np.sum(after > 0.02))} runs; entry after 0.25 s in '
              f'{int(np.sum(ph[:, 1] > 0.25))} runs, settling after 0.25 s in '
              f'{int(np.sum(ph[:, 2] > 0.25))}')
        b = breakdown(config, move, tr, y_true)
        floor = settling_floor(params, move.start_m, move.size_m, search_rounds=0)
        print(f'{config.controller_type} ({path.name}): worst {move.name} on {plant}')
        print(f'  settling {b.settle_s:.3f} s; first band entry {b.first_entry_s:.3f} s '
              f'(full-valve reach {floor.reach_time_s:.3f} s), after it '
              f'{b.settle_s - b.first_entry_s:.3f} s: {b.stalled_out_s:.3f} s outside the band '
              f'stalled (|v| < {STALL_M_S * 1e3:.0f} mm/s), {b.moving_out_s:.3f} s outside '
              f'moving, {b.exits} exits, overshoot {b.overshoot_pct:.2f} %')
        print(f'  approach: peak speed {b.peak_speed_m_s:.3f} m/s at {b.peak_time_s:.3f} s '
              f'(full valve {floor.peak_velocity_m_s:.3f} m/s), saturated '
              f'{b.saturated_s:.3f} s before the entry, first reversed command '
              f'{b.first_reversal_s:.3f} s')
        print('  zones up to the settling: ' + ', '.join(
            f'{n} {v:.3f} s' for n, v in b.zone_s.items()) + f'; at the settling: '
            f'{b.zone_at_settle}')
        if args.trace:
            e = tr.setpoint_m - tr.position_m
            z = zones(config, e)
            force = params.A * (tr.pressure_1_pa - tr.pressure_2_pa)
            print('     t [s]   e [mm]  v [mm/s]   u [V]   F [N]  zone')
            step = max(1, args.every)
            k_end = min(len(tr.t_s), int(np.searchsorted(tr.t_s, b.settle_s)) + 50)
            for k in range(0, k_end, step):
                print(f'  {tr.t_s[k]:8.3f} {e[k] * 1e3:8.3f} {tr.velocity_m_s[k] * 1e3:9.1f} '
                      f'{tr.command_v[k]:7.3f} {force[k]:7.1f}  {ZONES[z[k]]}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
