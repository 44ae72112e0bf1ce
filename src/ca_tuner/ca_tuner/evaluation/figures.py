"""The PNG figures of the ``evaluate`` report, drawn only from the recorded runs and the report
record (cf. the paper's Figs 6-13).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ca_tuner.evaluation.common import (
    COLORS,
    PRIMARY,
    PRIMARY_MODE,
    TUNING_MODES,
    Array,
    short_label,
)
from ca_tuner.scoring.closed_loop import ClosedLoopResult
from ca_tuner.scoring.margins import loop_tf
from it2flc_controller import ControllerConfig, control_surface
from pneu_plant_sim.params import PlantParams

__all__ = ['write_figures']

# -------------------------------------------------------------------------- figures
def write_figures(out: Path, rep: dict[str, Any], order: list[str],
             step_data: dict[str, tuple[ClosedLoopResult, list[str]]],
             tr_data: dict[str, tuple[ClosedLoopResult, list[str]]],
             dist_res: tuple[ClosedLoopResult, list[str], int],
             var_res: tuple[ClosedLoopResult, list[str], int], ol: dict[str, Array],
             bb: dict[int, dict[str, Array]], configs: dict[str, ControllerConfig],
             nominal: PlantParams) -> dict[str, str]:
    """Every PNG of the report, drawn from the recorded runs; returns ``{name: file}``."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figs: dict[str, str] = {}
    primary = [k for k in order if k.endswith(PRIMARY_MODE)]

    def style(key: str) -> dict[str, Any]:
        ctype, structure, _ = key.split('_')
        return {'color': COLORS[ctype], 'ls': {'pf': '-', 'pfi': ':'}.get(structure, '--'),
                'lw': 1.2,
                'label': short_label(key)}

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        figs[name.removesuffix('.png')] = name

    # 1 open loop
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.4, 5.2))
    a1.plot(ol['step_t_s'], ol['step_position_m'] * 1e3, label='position')
    a1.set_ylabel('position - x0 [mm]')
    a1b = a1.twinx()
    a1b.plot(ol['step_t_s'], ol['step_velocity_m_s'], color='tab:red', lw=0.8)
    a1b.set_ylabel('velocity [m/s]', color='tab:red')
    a1.set_title(f'open loop, {rep["open_loop"]["step_voltage_v"]} V step (to the end stop)')
    a2.plot(ol['pulse_t_s'], ol['pulse_position_m'] * 1e3)
    a2.set_ylabel('position - x0 [mm]')
    a2b = a2.twinx()
    a2b.plot(ol['pulse_t_s'], ol['pulse_velocity_m_s'], color='tab:red', lw=0.8)
    a2b.set_ylabel('velocity [m/s]', color='tab:red')
    a2.set_xlabel('time [s]')
    a2.set_title('open loop, 1 V for 20 ms, then 0 V (closed valve: the spring rings)')
    save(fig, 'open_loop.png')

    # 2 convergence
    fig, axes = plt.subplots(1, 2, figsize=(9.6, 4.0), sharey=False)
    for ax, mode in zip(axes, TUNING_MODES, strict=True):
        for key in order:
            if not key.endswith(mode):
                continue
            h = rep['tuning'][key]['history_m2s']
            if h:
                ax.plot(range(len(h)), h, marker='.', ms=3, **style(key))
        ax.set_yscale('log')
        ax.set_xlabel('iteration')
        ax.set_ylabel('best cost J [m$^2$ s]')
        ax.set_title(f'CA convergence, {mode} cost (cf. Fig 7)')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize=7)
    save(fig, 'convergence.png')

    # 3 steps
    for name, (res, keys) in step_data.items():
        fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6))
        a1.plot(res.t_s, res.setpoint_m[:, 0] * 1e3, 'k:', lw=1, label='setpoint')
        for i, key in enumerate(keys):
            if key in primary:
                a1.plot(res.t_s, res.position_m[:, i] * 1e3, **style(key))
                a2.plot(res.t_s, res.command_v[:, i], **style(key))
        a1.set_ylabel('position [mm]')
        a1.legend(fontsize=7)
        a1.grid(True, alpha=0.3)
        a1.set_title(f'{name.replace("_", " ")} from mid-stroke, robust-tuned (cf. Figs 8, 9)')
        a2.set_ylabel('valve command [V]')
        a2.set_xlabel('time [s]')
        a2.grid(True, alpha=0.3)
        a2.set_xlim(0, min(0.6, float(res.t_s[-1])))
        save(fig, f'{name}.png')

    # 4 tracking
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex='col')
    for col, (name, (res, keys)) in enumerate(tr_data.items()):
        axes[0, col].plot(res.t_s, res.setpoint_m[:, 0] * 1e3, 'k:', lw=1, label='setpoint')
        for i, key in enumerate(keys):
            if key in primary:
                axes[0, col].plot(res.t_s, res.position_m[:, i] * 1e3, **style(key))
                axes[1, col].plot(res.t_s, (res.setpoint_m[:, i] - res.position_m[:, i]) * 1e3,
                                  **style(key))
        axes[0, col].set_title(f'tracking: {name.removeprefix("tracking_")} (cf. Fig 10)')
        axes[0, col].set_ylabel('position [mm]')
        axes[1, col].set_ylabel('error r - y [mm]')
        axes[1, col].set_xlabel('time [s]')
        for a in axes[:, col]:
            a.grid(True, alpha=0.3)
        axes[0, col].legend(fontsize=7)
    save(fig, 'tracking.png')

    # 5 disturbance
    res, keys, n_pl = dist_res
    td = rep['disturbance']['step_time_s']
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6))
    win = (res.t_s >= td - 0.1)
    for i, key in enumerate(keys):
        if key in primary:
            b = i * n_pl
            a1.plot(res.t_s[win], (res.position_m[win, b] - res.setpoint_m[win, b]) * 1e3,
                    **style(key))
            a2.plot(res.t_s[win], res.command_v[win, b], **style(key))
    band = rep['disturbance']['band_m'] * 1e3
    a1.axhspan(-band, band, color='0.9', label='2 % band')
    a1.set_ylabel('y - r [mm]')
    a1.set_title(f'load step {rep["disturbance"]["force_n"]:.1f} N at t = {td:g} s '
                 '(cf. Figs 11, 12)')
    a1.legend(fontsize=7)
    a1.grid(True, alpha=0.3)
    a2.set_ylabel('valve command [V]')
    a2.set_xlabel('time [s]')
    a2.grid(True, alpha=0.3)
    save(fig, 'disturbance.png')

    # 6 variation
    res, keys, n_pl = var_res
    n_c = rep['variation']['n_corners']
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    i = keys.index(PRIMARY)
    for j in range(n_pl):
        b = i * n_pl + j
        a1.plot(res.t_s, (res.position_m[:, b] - res.initial_position_m[b]) * 1e3,
                color='0.5' if j < n_c else 'tab:cyan', lw=0.6)
    a1.set_xlim(0, min(0.6, float(res.t_s[-1])))
    a1.set_xlabel('time [s]')
    a1.set_ylabel('position - x_init [mm]')
    a1.set_title(f'{short_label(PRIMARY)}: 32 corners (grey), samples (cyan) (cf. Fig 13)')
    a1.grid(True, alpha=0.3)
    data = [rep['variation']['controllers'][k]['per_plant']['settling_time_s'] for k in order]
    data = [[x if math.isfinite(x) else float(res.t_s[-1]) for x in d] for d in data]
    a2.boxplot(data)
    # one rotated line per box: 18 boxes leave no room for horizontal labels
    a2.set_xticks(range(1, len(order) + 1),
                  [f'{short_label(k)}, {k.split("_")[2]}' for k in order], fontsize=6,
                  rotation=90)
    a2.set_yscale('log')
    a2.set_ylabel('2 % settling time [s]')
    a2.set_title('settling time over all plants')
    a2.grid(True, alpha=0.3)
    save(fig, 'variation.png')

    # 8 physical limit
    res, keys = step_data['step_100mm']
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6))
    for n_sw, d in bb.items():
        ls = {2: ':', 3: '-.'}.get(n_sw, '-')
        a1.plot(d['t_s'], d['position_m'] * 1e3, color='k', lw=1.0, ls=ls,
                label=f'bang-bang, {n_sw} switches')
        a2.plot(d['t_s'], d['command_v'], color='k', lw=0.8, ls=ls)
    for i, key in enumerate(keys):
        if key in (PRIMARY, 'pid_pf_worst'):
            a1.plot(res.t_s, res.position_m[:, i] * 1e3, **style(key))
            a2.plot(res.t_s, res.command_v[:, i], **style(key))
    a1.axhspan(98, 102, color='0.9')
    a1.set_ylabel('position [mm]')
    a1.legend(fontsize=7)
    a1.grid(True, alpha=0.3)
    a1.set_title('minimum-time zero-overshoot move vs closed loop, 0.1 m')
    a2.set_xlim(0, 0.3)
    a2.set_xlabel('time [s]')
    a2.set_ylabel('valve command [V]')
    a2.grid(True, alpha=0.3)
    save(fig, 'physical_limit.png')

    # 9 Bode of the loops and the control surfaces
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6))
    w = np.logspace(0, 4, 600)
    for key in primary:
        num, den, _ = loop_tf(configs[key], nominal)
        resp = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
        a1.loglog(w, np.abs(resp), **style(key))
        a2.semilogx(w, np.degrees(np.unwrap(np.angle(resp))), **style(key))
    a1.axhline(1.0, color='k', lw=0.6)
    a2.axhline(-180.0, color='k', lw=0.6)
    a1.set_ylabel('|L(jw)|')
    a1.legend(fontsize=7)
    a1.set_title('linearized open loops, nominal plant')
    a2.set_ylabel('phase [deg]')
    a2.set_xlabel('w [rad/s]')
    for a in (a1, a2):
        a.grid(True, which='both', alpha=0.3)
    save(fig, 'bode.png')

    # 9 the price of robustness: worst-corner phase margin against worst-corner settling
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    markers = {'paper': 's', 'pf': 'o', 'pfi': '^'}
    for key in order:
        ctype, structure, slot_mode = key.split('_')
        pm = rep['linear']['controllers'][key]['corners_min_phase_margin_deg']
        ts = rep['variation']['controllers'][key]['max_settling_time_corners_s']
        filled = slot_mode == PRIMARY_MODE
        ax.plot([pm], [min(float(ts), 3.0)], ls='none', marker=markers.get(structure, 'x'),
                ms=7, color=COLORS[ctype], mfc=COLORS[ctype] if filled else 'none',
                label=short_label(key) if filled else None)
    ml = rep['linear'].get('margin_limits')
    if ml:
        ax.axvline(ml['min_phase_margin_deg'], color='k', lw=0.8, ls='--',
                   label=f'limit {ml["min_phase_margin_deg"]:g} deg')
    ax.set_xlabel('smallest phase margin over the 32 corners [deg]')
    ax.set_ylabel('worst 2 % settling, 0.1 m step [s] (3 = never)')
    ax.set_title('the price of robustness (filled: robust-tuned, open: nominal-tuned)')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    save(fig, 'robustness.png')

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for ax, key in zip(axes, (PRIMARY, PRIMARY.replace('it2', 't1')), strict=True):
        cfg = configs[key]
        e = np.linspace(-1.5 / cfg.kp, 1.5 / cfg.kp, 61)
        de = np.linspace(-1.5 / cfg.kd, 1.5 / cfg.kd, 61)
        z = control_surface(cfg, e, de)
        cs = ax.contourf(e * 1e3, de, z.T, levels=21, cmap='RdBu_r')
        fig.colorbar(cs, ax=ax, label='u [V]')
        ax.set_xlabel('e [mm]')
        ax.set_ylabel('de/dt [m/s]')
        ax.set_title(f'control surface, {short_label(key)}')
    save(fig, 'surface.png')

    # 10 real axis: worst settling time per step size, ideal and realistic plants (primary)
    ra = rep['real_axis']['sets']
    fig, axes = plt.subplots(1, len(ra), figsize=(9.6, 4.0), sharey=True)
    for ax, (set_name, sec) in zip(np.atleast_1d(axes), ra.items(), strict=True):
        for key in primary:
            by = sec['controllers'][key]['settling_by_size_s']
            sizes = [int(k) for k in by]
            # never settled: drawn at the top of the axis (3 s, the run length)
            vals = [min(v, 3.0) for v in by.values()]
            ax.plot(sizes, vals, marker='o', ms=3, **style(key))
        ax.set_xscale('log')
        ax.set_xlabel('step size [mm]')
        ax.set_title(f'{set_name} plants: worst 2 % settling')
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel('settling time [s] (3 = never)')
    np.atleast_1d(axes)[0].legend(fontsize=6)
    save(fig, 'real_axis.png')
    return figs
