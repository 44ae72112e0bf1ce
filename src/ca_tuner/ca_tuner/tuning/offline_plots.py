"""The PNG plots of an offline tuning run (``tune_offline``): convergence (cf. paper Fig. 7),
step response and control action of the best gains.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ['METHOD_LABELS', 'plot_run']

#: legend label of each method (``tune_offline --method``)
METHOD_LABELS = {'ca': 'cultural algorithm', 'de': 'differential evolution (scipy)',
                 'random': 'random search', 'cmaes': 'CMA-ES (cmaes)', 'bo': 'TPE (optuna)'}


def plot_run(out: Path, generations: list[dict[str, Any]], baselines: dict[str, Any],
             ev: Any, ev_nom: Any, setup: Any) -> None:
    """Write ``convergence.png`` and ``step_response.png`` of a finished run into ``out``.

    ``ev``/``ev_nom``: the final :class:`~ca_tuner.scoring.cost.CostEvaluation` of the best
    and the start gains (over the run's plants, and on the nominal plant); ``setup``: the
    run's :class:`~ca_tuner.tuning.offline.OfflineSetup`.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    p = setup.population
    ax.plot([g['nfev'] / p - 1 for g in generations], [g['best_cost'] for g in generations],
            'o-', ms=3, label=METHOD_LABELS[setup.method])
    for key in ('de', 'random'):
        label = f'{METHOD_LABELS[key]}, baseline'
        if key in baselines:
            h = baselines[key]['history']
            nfev = np.linspace(0, baselines[key]['nfev'], len(h) + 1)[1:]
            ax.plot(nfev / p - 1, h, '.-', ms=2, label=label)
    ax.set_yscale('log')
    ax.set_xlabel(f'iteration (evaluations / {p} - 1)')
    ax.set_ylabel(f'best cost J ({setup.cost.mode}) [m$^2$ s]')
    ax.set_title('Convergence (cf. paper Fig. 7)')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / 'convergence.png', dpi=110)
    plt.close(fig)

    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6))
    r = ev_nom.result
    t = r.t_s
    if ev.result is not None and len(setup.cost.plants) > 1:
        rr = ev.result
        n_pl = len(setup.cost.plants)
        for j in range(n_pl):
            a1.plot(t, (rr.position_m[:, j] - rr.initial_position_m[j]) * 1e3, color='0.75',
                    lw=0.6, label='best, Table 1 corners' if j == 0 else None)
    b = 0
    a1.plot(t, (r.setpoint_m[:, b] - r.initial_position_m[b]) * 1e3, 'k--', lw=1,
            label='setpoint')
    a1.plot(t, (r.position_m[:, 1] - r.initial_position_m[1]) * 1e3, color='tab:orange',
            lw=1, label='start gains')
    a1.plot(t, (r.position_m[:, b] - r.initial_position_m[b]) * 1e3, color='tab:blue',
            lw=1.5, label='tuned (nominal)')
    a1.set_ylabel('position - x0 [mm]')
    a1.grid(True, alpha=0.3)
    a1.legend(fontsize=8)
    a2.plot(t, r.command_v[:, 1], color='tab:orange', lw=0.8, label='start gains')
    a2.plot(t, r.command_v[:, b], color='tab:blue', lw=1.0, label='tuned')
    a2.set_ylabel('valve command [V]')
    a2.set_xlabel('time [s]')
    a2.grid(True, alpha=0.3)
    a2.legend(fontsize=8)
    t_show = min(float(t[-1]), 1.0)
    a2.set_xlim(0.0, t_show)
    fig.suptitle('Step response and control action of the best')
    fig.tight_layout()
    fig.savefig(out / 'step_response.png', dpi=110)
    plt.close(fig)
