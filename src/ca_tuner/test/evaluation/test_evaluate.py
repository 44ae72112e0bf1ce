"""Tests of the evaluate report: structure, and that its figures follow from the recorded data."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ca_tuner.cli.evaluate import main
from ca_tuner.cli.tune_offline import main as tune_main
from ca_tuner.evaluation.analysis import disturbance_recovery
from ca_tuner.evaluation.common import PAPER_TABLE5, PRIMARY, fmt, json_clean, spread
from ca_tuner.evaluation.common import to_float as _num
from ca_tuner.evaluation.experiments import load_tuning as _load_tuning
from ca_tuner.evaluation.real_axis import run_real_axis
from ca_tuner.scoring.floor import _bb_voltage
from ca_tuner.scoring.margins import (
    MarginLimits,
    linearize_controller,
    loop_tf,
    margins_at_plants,
)
from ca_tuner.scoring.metrics import step_metrics, tracking_metrics
from ca_tuner.scoring.moves import LOAD_SHARE
from it2flc_controller import ControllerConfig
from pneu_plant_sim.driver.preset import load_preset
from pneu_plant_sim.linear import freqresp, operating_point, plant_tf
from pneu_plant_sim.params import PlantParams

SECTIONS = ('## Targets', '## 1. Open loop', '## 2. Tuning', '## 3. Optimal step',
            '## 4. Trajectory tracking', '## 5. Disturbance rejection',
            '## 6. Parameter variation', '## 7. Table 5', '## 8. The physical limit',
            '## 9. Linear analysis', '## 10. The real axis')
TOP_KEYS = {'version', 'command', 'quick', 'seed', 'generated_utc', 'machine', 'budget', 'cost',
            'primary_mode', 'primary_controller', 'plant', 'open_loop', 'controllers',
            'tuning', 'steps', 'tracking', 'disturbance', 'variation', 'physical_limit',
            'linear', 'real_axis', 'table5', 'targets', 'figures', 'wall_time_s'}
STEP_KEYS = ('rise_time_s', 'settling_time_s', 'overshoot_pct', 'steady_state_error_m',
             'ise_m2s', 'iae_ms', 'effort_v2s', 'saturation_share')


@pytest.fixture(scope='module')
def report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """One quick evaluation run shared by the tests of this module."""
    out = tmp_path_factory.mktemp('evaluate')
    assert main(['--out', str(out), '--quick', '--seed', '3', '--no-progress']) == 0
    return out, json.loads((out / 'report.json').read_text(encoding='utf-8'))


def _close(a: Any, b: Any, rel: float = 1e-9) -> bool:
    x, y = _num(a), _num(b)
    if math.isnan(x) or math.isnan(y):
        return math.isnan(x) and math.isnan(y)
    if math.isinf(x) or math.isinf(y):
        return x == y
    return math.isclose(x, y, rel_tol=rel, abs_tol=1e-15)


def test_evaluate_report_has_every_section_and_figure(report: tuple[Path, dict[str, Any]]
                                                      ) -> None:
    """report.md has the targets and sections 1-10; every figure is a PNG it links."""
    out, rep = report
    md = (out / 'report.md').read_text(encoding='utf-8')
    pos = [md.find(s) for s in SECTIONS]
    assert all(p >= 0 for p in pos) and pos == sorted(pos)
    assert len(rep['figures']) >= 10 and 'real_axis' in rep['figures']
    for name in rep['figures'].values():
        assert (out / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
        assert f']({name})' in md


def test_evaluate_json_keys_are_stable(report: tuple[Path, dict[str, Any]]) -> None:
    """Top-level keys, 18 controllers (3 types x 3 structures x 2 costs) in every section."""
    _, rep = report
    assert set(rep) == TOP_KEYS
    keys = rep['controllers']
    assert len(keys) == 18 and PRIMARY in keys
    assert {k.split('_')[1] for k in keys} == {'paper', 'pf', 'pfi'}
    assert {k.split('_')[2] for k in keys} == {'nominal', 'worst'}
    for name in ('step_50mm', 'step_100mm', 'step_200mm'):
        for k in keys:
            assert set(STEP_KEYS) <= set(rep['steps'][name]['controllers'][k])
    for k in keys:
        assert set(rep['tracking']['scurve']['controllers'][k]) == {'rms_m', 'peak_m'}
        assert {'recovery_time_s', 'residual_error_m'} <= set(
            rep['disturbance']['controllers'][k])
        assert {'gain_margin', 'phase_margin_deg', 'delay_margin_s', 'closed_loop_poles_rad_s',
                'corners_min_delay_margin_s'} <= set(rep['linear']['controllers'][k])
        assert set(rep['table5']['ours'][k]) == {'nominal', 'worst_corner'}
        tuning = rep['tuning'][k]
        assert len(tuning['history_m2s']) == rep['budget']['iterations'] + 1
        assert tuning['cost_m2s'] == min(tuning['history_m2s'])
        # the paper structure never has pressure feedback; only pfi integrates, every type
        structure = k.split('_')[1]
        assert ('k_pf' in tuning['x']) == (structure in ('pf', 'pfi'))
        assert ('Ki' in tuning['x']) == (structure == 'pfi')
        if 'k_pf' not in tuning['x']:
            assert tuning['config']['k_pf'] == 0.0
        if 'Ki' not in tuning['x']:
            assert tuning['config']['ki'] == 0.0
    assert rep['table5']['paper'] == PAPER_TABLE5
    assert PAPER_TABLE5['it2_flc']['rise_time_s'] == 0.471


def test_evaluate_step_metrics_follow_from_saved_traces(report: tuple[Path, dict[str, Any]]
                                                        ) -> None:
    """Recomputing step metrics from data/step_*.npz gives the report's numbers."""
    out, rep = report
    for name, sec in rep['steps'].items():
        d = np.load(out / sec['trace_file'])
        keys = list(d['controllers'])
        assert keys == rep['controllers']
        for i, k in enumerate(keys):
            m = step_metrics(d['t_s'], d['setpoint_m'][:, i], d['position_m'][:, i],
                             d['command_v'][:, i], saturated=d['saturated'][:, i]).to_dict()
            for f in STEP_KEYS:
                assert _close(m[f], sec['controllers'][k][f]), (name, k, f)
            assert math.isclose(m['step_size_m'], sec['size_m'], rel_tol=1e-9)


def test_evaluate_tracking_and_disturbance_follow_from_traces(
        report: tuple[Path, dict[str, Any]]) -> None:
    """Tracking errors and load-step recovery recomputed from the saved traces."""
    out, rep = report
    for name in ('scurve', 'sine'):
        sec = rep['tracking'][name]
        d = np.load(out / sec['trace_file'])
        for i, k in enumerate(d['controllers']):
            tm = tracking_metrics(d['t_s'], d['setpoint_m'][:, i], d['position_m'][:, i])
            assert _close(tm.rms_m, sec['controllers'][k]['rms_m'])
            assert _close(tm.peak_m, sec['controllers'][k]['peak_m'])
    dist = rep['disturbance']
    nominal = PlantParams.nominal()
    assert dist['force_n'] == pytest.approx(0.15 * nominal.A * (nominal.Ps - nominal.Patm))
    d = np.load(out / dist['trace_file'])
    for i, k in enumerate(d['controllers']):
        rec = disturbance_recovery(d['t_s'], d['setpoint_m'][:, i], d['position_m'][:, i],
                                   dist['step_time_s'], dist['band_m'])
        for f in ('recovery_time_s', 'peak_deviation_m', 'residual_error_m'):
            assert _close(rec[f], dist['controllers'][k][f]), (k, f)


def test_evaluate_physical_limit_bounds_every_settling_time(
        report: tuple[Path, dict[str, Any]]) -> None:
    """The bang-bang limit is feasible, at most every settling time; multiples are ratios."""
    out, rep = report
    lim = rep['physical_limit']
    t_lim = _num(lim['limit_settling_time_s'])
    assert math.isfinite(t_lim) and t_lim > 0.0
    feas = [s for s in lim['searches'].values() if s['feasible']]
    assert t_lim == min(s['settling_time_s'] for s in feas)
    best = next(s for s in feas if s['settling_time_s'] == t_lim)
    assert best['overshoot_pct'] == 0.0
    d = np.load(out / 'data' / 'bang_bang.npz')
    n = best['n_switch']
    t, y = d[f't_s_{n}'], d[f'position_m_{n}']
    m = step_metrics(t, np.full_like(t, 0.1), y, step_time=0.0)
    assert _close(m.settling_time_s, t_lim) and np.max(y) <= 0.1
    step = rep['steps']['step_100mm']['controllers']
    for k in rep['controllers']:
        ts = _num(step[k]['settling_time_s'])
        assert t_lim <= ts
        assert _close(lim['settling_time_multiple'][k], ts / t_lim)


def test_evaluate_target_flags_agree_with_numbers(report: tuple[Path, dict[str, Any]]) -> None:
    """Each target's measured figure is the report's number and its flag follows from it."""
    _, rep = report
    t = {x['id']: x for x in rep['targets']}
    assert len(t) == 7
    for x in t.values():
        meas, thr = _num(x['measured']), x['threshold']
        assert x['met'] == (meas <= thr if x['comparison'] == '<=' else meas < thr)
    step = rep['steps']['step_100mm']['controllers'][PRIMARY]
    var = rep['variation']['controllers'][PRIMARY]
    n_c = rep['variation']['n_corners']
    assert n_c == 32
    assert _close(t['overshoot_nominal_pct']['measured'], step['overshoot_pct'])
    assert _close(t['settling_time_nominal_s']['measured'], step['settling_time_s'])
    assert _close(t['steady_state_error_m']['measured'], step['steady_state_error_m'])
    assert _close(t['overshoot_every_corner_pct']['measured'],
                  max(var['per_plant']['overshoot_pct'][:n_c]))
    assert _close(t['settling_time_worst_corner_s']['measured'],
                  max(_num(v) for v in var['per_plant']['settling_time_s'][:n_c]))
    assert _close(t['load_step_recovery_s']['measured'],
                  rep['disturbance']['controllers'][PRIMARY]['recovery_time_s'])
    t1 = rep['variation']['controllers'][PRIMARY.replace('it2', 't1')]
    assert _close(t['it2_minus_t1_worst_corner_cost_m2s']['measured'],
                  var['worst_corner_cost_m2s'] - t1['worst_corner_cost_m2s'])
    assert _close(var['worst_corner_cost_m2s'], max(var['per_plant']['cost_m2s'][:n_c]))


def test_evaluate_variation_spread_is_ordered(report: tuple[Path, dict[str, Any]]) -> None:
    """Min <= median <= max of every metric; per-plant lists cover corners and samples."""
    _, rep = report
    var = rep['variation']
    n = var['n_corners'] + var['n_samples']
    assert len(var['plants']) == n
    for c in var['controllers'].values():
        for metric, s in c['spread_all'].items():
            assert len(c['per_plant'][metric]) == n
            lo, med, hi = _num(s['min']), _num(s['median']), _num(s['max'])
            if not any(math.isnan(v) for v in (lo, med, hi)):
                assert lo <= med <= hi


def test_evaluate_bad_arguments_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                       ) -> None:
    """No --out, or an unreadable --from-tuning folder: exit code 2 and one message."""
    assert main(['--quick']) == 2
    assert main(['--out', str(tmp_path / 'o'), '--quick', '--margins', '--no-margins']) == 2
    missing = tmp_path / 'nope'
    assert main(['--out', str(tmp_path / 'o'), '--quick', '--from-tuning', str(missing)]) == 2
    assert 'not a readable tune_offline tuning.json' in capsys.readouterr().err


def test_evaluate_loads_tune_offline_output(tmp_path: Path) -> None:
    """A tune_offline folder becomes the slot of its type, structure and mode."""
    out = tmp_path / 'tune'
    assert tune_main(['--out', str(out), '--population', '4', '--iterations', '1', '--t-end',
                      '0.3', '--vars', 'Kp,Kd,Ka,k_pf', '--controller-type', 't1',
                      '--no-progress', '--no-plots']) == 0
    slot = _load_tuning(out)
    assert slot.key == 't1_pf_nominal'
    assert slot.config.controller_type == 't1'
    assert slot.record['x']['Kp'] == slot.config.kp


def test_disturbance_recovery_on_a_known_signal() -> None:
    """An exponential error e0 exp(-t/tau) re-enters the band at tau ln(e0/band)."""
    t = np.linspace(0.0, 2.0, 200001)
    td, tau, e0, band = 0.5, 0.05, 0.01, 0.002
    e = np.where(t >= td, e0 * np.exp(-(t - td) / tau), 0.0)
    rec = disturbance_recovery(t, np.zeros_like(t), -e, td, band)
    assert rec['recovery_time_s'] == pytest.approx(tau * math.log(e0 / band), abs=1e-5)
    assert rec['peak_deviation_m'] == pytest.approx(e0)
    assert disturbance_recovery(t, np.zeros_like(t), 0.1 * e, td, band)['recovery_time_s'] == 0
    assert math.isinf(disturbance_recovery(t, np.zeros_like(t), np.full_like(t, 0.01), td,
                                           band)['recovery_time_s'])


def test_bang_bang_voltage_resolves_switches_inside_a_period() -> None:
    """Period-averaged +u/-u/0 sequence: its integral is u (t1 - (t2 - t1))."""
    u = _bb_voltage(np.array([[0.01234, 0.00567]]), 300, 1e-4, 10.0)[0]
    assert np.sum(u) * 1e-4 == pytest.approx(10.0 * (0.01234 - 0.00567))
    assert np.all(np.abs(u) <= 10.0) and np.all(u[182:] == 0.0)
    assert u[180] == pytest.approx(-1.0)   # t2 = 18.01 ms: a tenth of the period at -u


def test_loop_tf_of_a_pd_matches_its_frequency_response() -> None:
    """PID linearization is exact (Ka Kp, Ka Kd); the loop equals C(jw) G(jw) Pade(jw)."""
    cfg = ControllerConfig(controller_type='pid', kp=20.0, kd=0.5, ka=3.0)
    k_e, k_de = linearize_controller(cfg)
    assert k_e == pytest.approx(60.0) and k_de == pytest.approx(1.5)
    p = PlantParams.nominal()
    num, den, _ = loop_tf(cfg, p)
    w = np.array([1.0, 30.0, 300.0])
    s = 1j * w
    ng, dg = plant_tf(p, operating_point(p))
    dt = 1e-3
    ref = ((60.0 + 1.5 * s / (cfg.tau_d * s + 1)) * freqresp(ng, dg, w)
           * (1 - s * dt / 4) / (1 + s * dt / 4))
    assert np.allclose(freqresp(num, den, w), ref, rtol=1e-9)


def test_evaluate_real_axis_follows_from_the_move_benchmark(
        report: tuple[Path, dict[str, Any]]) -> None:
    """Section 10 of the primary controller equals a fresh move benchmark of its config; the
    realistic set is the plant preset and has the targets judged."""
    _, rep = report
    ra = rep['real_axis']
    assert set(ra['sets']) == {'ideal', 'realistic'} and ra['preset'] == 'realistic_32mm'
    cfg = ControllerConfig.from_params(rep['tuning'][PRIMARY]['config'])
    again = json_clean(run_real_axis({PRIMARY: cfg}, quick=True, seed=rep['seed']))
    for set_name, sec in ra['sets'].items():
        assert set(sec['controllers']) == set(rep['controllers'])
        mine = sec['controllers'][PRIMARY]
        fresh = again['sets'][set_name]['controllers'][PRIMARY]
        assert mine['targets_met'] == fresh['targets_met'] <= 4
        for metric, wm in mine['summary'].items():
            assert _close(wm['worst'], fresh['summary'][metric]['worst']), (set_name, metric)
            assert _close(wm['mean'], fresh['summary'][metric]['mean']), (set_name, metric)
        assert list(mine['settling_by_size_s']) == ['100']


def _margin_failures(rep: dict[str, Any], key: str) -> list[str]:
    """What of ``MarginLimits()`` the slot's gains miss at the nominal plant and the 32 corners,
    recomputed from its config in the report (not from the report's section 9)."""
    cfg = ControllerConfig.from_params(rep['tuning'][key]['config'])
    return MarginLimits().failures(margins_at_plants(cfg))


def test_evaluate_default_constrains_robust_and_pressure_feedback_slots(
        report: tuple[Path, dict[str, Any]]) -> None:
    """By default every robust slot and every pf/pfi slot is tuned with ``MarginLimits()`` in
    its cost and its gains meet them at the nominal plant and all 32 corners; only the paper
    structure's nominal slots (the paper's own tuning) are tuned without. The report says so."""
    out, rep = report
    limits = MarginLimits()
    keys = rep['controllers']
    expected = [k for k in keys if not k.endswith('_paper_nominal')]
    assert len(expected) == 15
    assert rep['cost']['margin_slots'] == 'except_paper_nominal'
    assert rep['cost']['margin_limits'] == limits.to_dict()
    assert rep['cost']['margin_constrained'] == expected
    for k in keys:
        assert rep['tuning'][k]['margin_limits'] == (limits.to_dict() if k in expected
                                                     else None), k
    for k in expected:
        assert _margin_failures(rep, k) == [], k
        assert rep['linear']['controllers'][k]['margin_failures'] == [], k
        # feasible gains: the best cost carries no penalty (any penalty is >= the weight)
        assert rep['tuning'][k]['cost_m2s'] < limits.weight, k
    md = (out / 'report.md').read_text(encoding='utf-8')
    sec2 = _md_section(md, '## 2.')
    assert f'**Margin constraints** in the tuning cost of 15 of {len(keys)} slots' in sec2
    assert ('Without the constraints: `it2_paper_nominal`, `t1_paper_nominal`, '
            '`pid_paper_nominal`') in sec2
    for k in keys:
        row = next(line for line in sec2.splitlines() if line.startswith(f'| `{k}` |'))
        assert row.endswith('| yes |' if k in expected else '| no |'), row
    sec9 = _md_section(md, '## 9.')
    assert 'Every slot tuned with the margin constraints meets them.' in sec9
    assert 'all tuned with the margin constraints' in sec9


def test_evaluate_margins_options_all_and_none(tmp_path: Path,
                                              report: tuple[Path, dict[str, Any]]) -> None:
    """``--margins``: every slot tuned with the limits, each meeting them; ``--no-margins``: no
    limits anywhere (the earlier default), the paper structure's nominal slots tuned exactly as
    by default, and some slot that the default constrains misses a limit without them (so the
    check of the default run can fail)."""
    _, default = report
    limits = MarginLimits().to_dict()
    runs = {}
    for flag in ('--margins', '--no-margins'):
        out = tmp_path / flag.strip('-')
        assert main(['--out', str(out), '--quick', '--seed', '3', '--no-progress', flag]) == 0
        runs[flag] = (json.loads((out / 'report.json').read_text(encoding='utf-8')),
                      (out / 'report.md').read_text(encoding='utf-8'))
    rep, md = runs['--margins']
    keys = rep['controllers']
    assert rep['cost']['margin_slots'] == 'all' and rep['cost']['margin_constrained'] == keys
    assert rep['cost']['margin_limits'] == limits
    assert limits['min_gain_margin_db'] == 6.0 and limits['min_phase_margin_deg'] == 35.0
    for k in keys:
        assert rep['tuning'][k]['margin_limits'] == limits, k
        assert _margin_failures(rep, k) == [], k
        assert rep['tuning'][k]['cost_m2s'] < limits['weight'], k
    assert f'**Margin constraints** in the tuning cost of {len(keys)} of {len(keys)}' in md
    rep, md = runs['--no-margins']
    assert rep['cost']['margin_slots'] == 'none' and rep['cost']['margin_limits'] is None
    assert rep['cost']['margin_constrained'] == []
    assert all(rep['tuning'][k]['margin_limits'] is None for k in keys)
    assert '**Margin constraints off** (`--no-margins`)' in md
    for k in keys:
        if k.endswith('_paper_nominal'):
            assert rep['tuning'][k]['x'] == default['tuning'][k]['x'], k
    missed = [k for k in default['cost']['margin_constrained'] if _margin_failures(rep, k)]
    assert missed, 'no unconstrained slot misses a limit: the default run\'s check is void'
    for k in missed:
        assert rep['linear']['controllers'][k]['margin_failures'] == _margin_failures(rep, k)


def _md_section(md: str, head: str) -> str:
    """The text of the report section starting at ``head`` up to the next ``## ``."""
    start = md.index(head)
    end = md.find('\n## ', start + len(head))
    return md[start:] if end < 0 else md[start:end]


def test_evaluate_real_axis_text_quotes_the_benchmark_load(
        report: tuple[Path, dict[str, Any]]) -> None:
    """Section 10 quotes the hold's load step of the move benchmark (15 % of A (Ps - Patm) of
    each set's plant, recorded per set), not a fixed figure."""
    out, rep = report
    sec10 = _md_section((out / 'report.md').read_text(encoding='utf-8'), '## 10.')
    bases = {'ideal': PlantParams.nominal(), 'realistic': load_preset('realistic_32mm').params}
    loads = []
    for set_name, sec in rep['real_axis']['sets'].items():
        p = bases[set_name]
        load = sec['hold_load_n']
        assert load == pytest.approx(LOAD_SHARE * p.A * (p.Ps - p.Patm))
        hold = next(m for m in sec['moves'] if m.startswith('hold'))
        assert f'{load:.0f} N load step' in hold
        loads.append(fmt(load))
    if len(set(loads)) == 1:
        assert f'a hold under a {loads[0]} N load step' in sec10
    else:
        assert all(f'{v} N ({name})' in sec10
                   for v, name in zip(loads, rep['real_axis']['sets'], strict=True))


def test_evaluate_physical_limit_table_shows_why_a_search_is_infeasible(
        report: tuple[Path, dict[str, Any]]) -> None:
    """Section 8's table gives every search's overshoot and final error beside its flag, so an
    infeasible search shows whether it overshot or stopped short; feasible means no overshoot
    and settled within the horizon."""
    out, rep = report
    sec8 = _md_section((out / 'report.md').read_text(encoding='utf-8'), '## 8.')
    assert '| final error [mm] |' in sec8
    for name, s in rep['physical_limit']['searches'].items():
        row = next(line for line in sec8.splitlines()
                   if line.startswith(f'| {name.replace("_", " ")} |'))
        cells = [c.strip() for c in row.strip('|').split('|')]
        assert cells[4] == fmt(s['overshoot_pct'])
        assert cells[5] == fmt(s['final_error_m'], 3, 1e3)
        assert s['feasible'] == (_num(s['overshoot_pct']) == 0.0
                                 and math.isfinite(_num(s['settling_time_s'])))
        assert cells[7] == ('yes' if s['feasible'] else 'no')


def test_evaluate_structure_comparison_follows_from_the_variation(
        report: tuple[Path, dict[str, Any]]) -> None:
    """The structure-for-structure table (section 9) has one row per structure: the robust
    slots' worst-corner costs and IT2 against the better of T1 and PID in %."""
    out, rep = report
    sec9 = _md_section((out / 'report.md').read_text(encoding='utf-8'), '## 9.')
    assert '| structure | IT2 | T1 | PID | IT2 vs best other [%] |' in sec9
    var = rep['variation']['controllers']
    for structure in ('paper', 'pf', 'pfi'):
        cost = {t: _num(var[f'{t}_{structure}_worst']['worst_corner_cost_m2s'])
                for t in ('it2', 't1', 'pid')}
        other = min(cost['t1'], cost['pid'])
        rel = 100.0 * (cost['it2'] - other) / other
        row = (f'| {structure} | {fmt(cost["it2"], 4)} | {fmt(cost["t1"], 4)} | '
               f'{fmt(cost["pid"], 4)} | {fmt(rel, 3)} |')
        assert row in sec9


def test_spread_counts_inf_and_refuses_to_hide_a_missing_figure() -> None:
    """min/median/max of finite values; an unsettled run (inf) is the max; a NaN (a missing
    figure) or no values give NaN for all three, not a spread over the other runs."""
    assert spread([0.3, 0.1, 0.2]) == {'min': 0.1, 'median': 0.2, 'max': 0.3}
    assert spread([0.1, math.inf, 0.2]) == {'min': 0.1, 'median': 0.2, 'max': math.inf}
    for values in ([0.1, math.nan, 0.2], [math.nan, 0.1], []):
        got = spread(values)
        assert all(math.isnan(v) for v in got.values()), (values, got)
