"""Tests of the tune_offline command: outputs, resume, argument errors, improvement."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import pytest
import yaml

from ca_tuner.cli.tune_offline import main
from ca_tuner.errors import TunerError
from ca_tuner.tuning.offline import (
    DEFAULT_BOUNDS,
    TYPE_BOUNDS,
    load_params_yaml,
    offline_space,
)
from it2flc_controller import DEFAULT_GAINS, ControllerConfig

TINY = ['--population', '6', '--iterations', '3', '--t-end', '0.4', '--no-progress']


def _json(out: Path) -> dict:  # type: ignore[type-arg]
    return json.loads((out / 'tuning.json').read_text())


def test_tiny_run_writes_yaml_json_and_plots(tmp_path: Path) -> None:
    """YAML loads to the controller's parameter names; JSON best is the min of the history."""
    out = tmp_path / 'run'
    assert main(['--out', str(out), *TINY, '--baselines']) == 0
    doc = yaml.safe_load((out / 'controller.yaml').read_text())
    params = doc['/**']['ros__parameters']
    assert set(params) == {f.name for f in fields(ControllerConfig)}
    cfg = ControllerConfig.from_params(params)
    d = _json(out)
    assert (cfg.kp, cfg.kd, cfg.ka) == (d['best']['x']['Kp'], d['best']['x']['Kd'],
                                        d['best']['x']['Ka'])
    best = [g['best_cost'] for g in d['generations']]
    assert len(best) == 4 and d['best']['cost'] == min(best) == best[-1]
    assert d['best']['nfev'] == 24 == d['generations'][-1]['nfev']
    assert d['baselines']['random']['nfev'] == 24 and d['baselines']['de']['nfev'] <= 24
    assert d['best']['metrics_nominal']['step_size_m'] == pytest.approx(0.1)
    g = DEFAULT_GAINS['it2']
    assert d['start']['x'] == {'Kp': g['kp'], 'Kd': g['kd'], 'Ka': g['ka']}
    for name in ('convergence.png', 'step_response.png'):
        assert (out / name).read_bytes()[:4] == b'\x89PNG'


def test_resume_equals_uninterrupted(tmp_path: Path) -> None:
    """Stopping after 2 generations and resuming gives the uninterrupted result exactly."""
    a, b = tmp_path / 'a', tmp_path / 'b'
    args = [*TINY, '--no-plots', '--seed', '7', '--vars', 'Kp,Ka']
    assert main(['--out', str(a), *args]) == 0
    assert main(['--out', str(b), *args, '--stop-after', '2']) == 0
    assert not (b / 'tuning.json').exists() and (b / 'checkpoint.json').exists()
    assert main(['--out', str(b), '--resume', '--no-plots', '--no-progress']) == 0
    da, db = _json(a), _json(b)
    assert da['best']['x'] == db['best']['x'] and da['best']['cost'] == db['best']['cost']
    assert [g['best_cost'] for g in da['generations']] == \
        [g['best_cost'] for g in db['generations']]
    assert da['best']['nfev'] == db['best']['nfev']


@pytest.mark.parametrize('method', ['de', 'random', 'cmaes', 'bo'])
def test_every_method_resumes_to_the_uninterrupted_result(tmp_path: Path, method: str) -> None:
    """--method M: stop after 2 generations, --resume: the uninterrupted result, bit for bit;
    the same seed gives the same result, and the run starts from the base gains."""
    a, b = tmp_path / 'a', tmp_path / 'b'
    args = [*TINY, '--no-plots', '--seed', '3', '--vars', 'Kp,Ka', '--method', method]
    assert main(['--out', str(a), *args]) == 0
    assert main(['--out', str(b), *args, '--stop-after', '2']) == 0
    ckpt = json.loads((b / 'checkpoint.json').read_text())
    assert ckpt['settings']['method'] == method == ckpt['ca']['method']
    assert main(['--out', str(b), '--resume', '--no-plots', '--no-progress']) == 0
    da, db = _json(a), _json(b)
    assert da['method'] == db['method'] == method
    assert da['best'] == db['best']
    assert [g['best_cost'] for g in da['generations']] == \
        [g['best_cost'] for g in db['generations']]
    assert [g['nfev'] for g in da['generations']] == [g['nfev'] for g in db['generations']]
    assert da['best']['nfev'] <= 24


def test_robust_mode_reports_every_corner(tmp_path: Path) -> None:
    """--mode worst scores over the 32 corners and reports the best's metrics on each."""
    out = tmp_path / 'w'
    assert main(['--out', str(out), '--mode', 'worst', '--population', '3', '--iterations',
                 '1', '--t-end', '0.3', '--no-plots', '--no-progress']) == 0
    d = _json(out)
    assert len(d['best']['metrics_plants']) == 32 and len(d['plants']) == 32
    assert d['best']['worst_plant'] in d['best']['metrics_plants']


def test_base_params_yaml_is_the_start(tmp_path: Path) -> None:
    """--base-params reads a ROS parameter file; its gains are the first individual."""
    f = tmp_path / 'p.yaml'
    f.write_text('controller:\n  ros__parameters:\n    kp: 3.0\n    ka: 9.0\n    tau_d: 0.004\n')
    assert load_params_yaml(f) == {'kp': 3.0, 'ka': 9.0, 'tau_d': 0.004}
    out = tmp_path / 'o'
    assert main(['--out', str(out), *TINY, '--no-plots', '--base-params', str(f),
                 '--controller-type', 't1']) == 0
    d = _json(out)
    assert d['start']['x'] == {'Kp': 3.0, 'Kd': DEFAULT_GAINS['t1']['kd'], 'Ka': 9.0}
    assert d['best']['config']['tau_d'] == 0.004 and d['best']['config']['controller_type'] == 't1'


@pytest.mark.parametrize('argv, match', [
    (['--population', '1'], '--population must be at least 2'),
    (['--bounds', 'Kp=5:1'], 'finite LO < HI'),
    (['--bounds', 'Kp5:1'], 'NAME=LO:HI'),
    (['--bounds', 'Ki=0:1'], 'not decision variables'),
    (['--vars', 'Kp,gain'], 'not a numeric ControllerConfig field'),
    (['--vars', 'tau_w'], 'no default bounds'),
    (['--vars', 'kp,e_fou', '--controller-type', 't1'],
     "'e_fou': controller_type 't1' has no footprint of uncertainty"),
    (['--vars', 'e_spread,e_centers[2]'], "'e_spread' and 'e_centers[2]' set e_centers[2] twice"),
    (['--vars', 'shapes', '--controller-type', 'pid'], "'pid' has no fuzzy sets"),
    (['--vars', 'e_spread', '--base-params', 'ASYM'], 'the base parameters cannot start the run: '
                                                      "'e_spread' needs symmetric centres"),
    (['--bounds', 'Kp=0:1e6'], 'leave the valid range'),
    (['--resume'], 'cannot read checkpoint'),
    (['--step', '0'], '--step'),
    (['--base-params', '/nonexistent/p.yaml'], 'cannot read parameter file'),
])
def test_bad_arguments_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                              argv: list[str], match: str) -> None:
    """Bad arguments: exit code 2 and a one-line message, no traceback."""
    asym = tmp_path / 'asym.yaml'
    asym.write_text('/**:\n  ros__parameters:\n    e_centers: [-1.0, 0.1, 1.0]\n')
    argv = [str(asym) if a == 'ASYM' else a for a in argv]
    assert main(['--out', str(tmp_path / 'x'), '--no-progress', *argv]) == 2
    err = capsys.readouterr().err
    assert match in err and 'Traceback' not in err


def test_argparse_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    """Unknown options and bad choices are argparse errors (exit 2)."""
    assert main(['--mode', 'median']) == 2
    assert main(['--method', 'nelder']) == 2
    assert "invalid choice: 'nelder'" in capsys.readouterr().err
    assert main(['--frobnicate']) == 2
    assert 'usage' in capsys.readouterr().err


def test_offline_space_defaults() -> None:
    """Default bounds contain the controller defaults; log scale where positive."""
    space = offline_space(['Kp', 'Kd', 'Ka', 'k_pf'])
    cfg = ControllerConfig()
    assert space.contains([cfg.kp, cfg.kd, cfg.ka, cfg.k_pf])
    assert [v.log for v in space.variables] == [True, True, True, False]
    assert offline_space(['kp'], {'KP': (1.0, 2.0)}).bounds.tolist() == [[1.0, 2.0]]
    assert set(DEFAULT_BOUNDS) >= {'kp', 'kd', 'ka', 'k_pf'}
    with pytest.raises(TunerError, match='no default bounds'):
        offline_space(['tau_w'])


def test_offline_space_ki_bounds_per_controller_type() -> None:
    """Ki's default bounds are per type: the same integral gain Ka Ki <= 200 V/(m s) at the
    default Ka (1 for the PID, 8 V for the fuzzy types); overrides still win."""
    for kind in ('it2', 't1', 'pid'):
        ka = ControllerConfig(controller_type=kind).ka
        (lo, hi), = offline_space(['Ki'], controller_type=kind).bounds.tolist()
        assert lo == 0.0 and ka * hi == pytest.approx(200.0)
        assert offline_space(['Ki'], {'ki': (0.0, 3.0)}, controller_type=kind
                             ).bounds.tolist() == [[0.0, 3.0]]
    assert offline_space(['Ki']).bounds.tolist() == [[0.0, DEFAULT_BOUNDS['ki'][1]]]
    assert set(TYPE_BOUNDS) <= {'it2', 't1', 'pid'}


def test_tuning_from_default_gains_improves_cost(tmp_path: Path) -> None:
    """From the default gains, tuning with pressure feedback cuts the cost by >= 1.4x.

    Measured 1.55-1.56x for seeds 0-3 with this budget (20 x 26 evaluations, 1 s step); the
    paper structure (k_pf = 0) gains only ~1.04x (penalized cost) or ~1.14x (plain ISE) over
    the hand-set defaults, which are already near its optimum.
    """
    out = tmp_path / 'imp'
    assert main(['--out', str(out), '--population', '20', '--iterations', '25', '--t-end',
                 '1.0', '--vars', 'Kp,Kd,Ka,k_pf', '--seed', '1', '--no-plots',
                 '--no-progress']) == 0
    d = _json(out)
    assert d['start']['x']['k_pf'] == 0.0
    assert d['improvement_factor'] >= 1.4
    assert d['best']['cost'] * d['improvement_factor'] == pytest.approx(d['start']['cost'])


@pytest.fixture(scope='module')
def warm_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The controller.yaml of a tiny cold run (the file a warm start reads)."""
    out = tmp_path_factory.mktemp('cold') / 'run'
    assert main(['--out', str(out), *TINY, '--no-plots', '--seed', '2']) == 0
    return out / 'controller.yaml'


@pytest.mark.parametrize('method', ['ca', 'de', 'random', 'cmaes', 'bo'])
def test_warm_start_resumes_to_the_uninterrupted_result(tmp_path: Path, warm_file: Path,
                                                        method: str) -> None:
    """--warm-start: the start is the file's gains, the run never loses to it, and a run
    stopped after 2 generations and resumed ends bit for bit at the uninterrupted result."""
    a, b = tmp_path / 'a', tmp_path / 'b'
    args = [*TINY, '--no-plots', '--seed', '5', '--method', method, '--warm-start',
            str(warm_file), '--trust-region', '0.2']
    assert main(['--out', str(a), *args]) == 0
    assert main(['--out', str(b), *args, '--stop-after', '2']) == 0
    assert 'trust_region' in json.loads((b / 'checkpoint.json').read_text())['ca']
    assert main(['--out', str(b), '--resume', '--no-plots', '--no-progress']) == 0
    da, db = _json(a), _json(b)
    assert da['best'] == db['best']
    assert [g['best_cost'] for g in da['generations']] == \
        [g['best_cost'] for g in db['generations']]
    params = load_params_yaml(warm_file)
    assert da['start']['x'] == {'Kp': params['kp'], 'Kd': params['kd'], 'Ka': params['ka']}
    assert da['warm_start']['incumbent'] == da['start']['x']
    assert da['best']['cost'] <= da['start']['cost']
    assert da['generations'][0]['best_cost'] <= da['start']['cost']
    region = da['warm_start']['trust_region']  # it ends on the best, widened per improvement
    assert region['incumbent'] == list(da['best']['x'].values())
    assert region['radius'] == pytest.approx(0.2 * 1.5 ** region['n_improved'], rel=1e-12)
    assert (region['n_improved'] > 0) == (da['best']['cost'] < da['start']['cost'])


def test_warm_start_file_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                       ) -> None:
    """A warm-start file that does not exist, lacks a tuned variable or holds a value outside
    the bounds: exit 2 and one line naming the file and the value."""
    missing = tmp_path / 'none.yaml'
    partial = tmp_path / 'partial.yaml'
    partial.write_text('/**:\n  ros__parameters:\n    kp: 3.0\n    ka: 9.0\n')
    outside = tmp_path / 'outside.yaml'
    outside.write_text('/**:\n  ros__parameters:\n    kp: 80.0\n    kd: 0.1\n    ka: 9.0\n')
    cases = [
        (['--warm-start', str(missing)], f"--warm-start: cannot read parameter file '{missing}'"),
        (['--warm-start', str(partial)], f"warm-start file '{partial}' has no value for the "
                                         "tuned variable 'Kd'"),
        (['--warm-start', str(outside)], f"warm-start file '{outside}': Kp = 80.0 lies outside "
                                         'the search space bounds [0.5, 50.0] 1/m'),
        (['--trust-region', '0.5'], '--trust-region and --trust-widen need --warm-start'),
        (['--warm-start', str(outside), '--bounds', 'Kp=1:100', '--trust-region', '0'],
         'trust region radius must be in'),
    ]
    for argv, match in cases:
        assert main(['--out', str(tmp_path / 'x'), *TINY, '--no-plots', *argv]) == 2, argv
        err = capsys.readouterr().err
        assert match in err and 'Traceback' not in err, (argv, err)
        assert len(err.strip().splitlines()) == 1


def test_margins_option_gives_gains_that_pass_the_margins(tmp_path: Path) -> None:
    """--margins: the best of a run from a fragile start (kp 5, kd 0.1, ka 12, the former IT2
    defaults: worst-corner gain margin 4.4 dB) passes the margin limits; without it the same
    run's best does not."""
    from ca_tuner.scoring.margins import MarginLimits, margins_at_plants

    def violation(out: Path) -> float:
        cfg = ControllerConfig.from_params(load_params_yaml(out / 'controller.yaml'))
        named = margins_at_plants(cfg)
        return MarginLimits().violation(named[0][1], [m for _, m in named[1:]])

    start = tmp_path / 'fragile.yaml'
    start.write_text('controller:\n  ros__parameters:\n    kp: 5.0\n    kd: 0.1\n    ka: 12.0\n')
    args = ['--population', '8', '--iterations', '4', '--t-end', '0.6', '--no-plots',
            '--no-progress', '--seed', '1', '--base-params', str(start)]
    assert main(['--out', str(tmp_path / 'plain'), *args]) == 0
    assert main(['--out', str(tmp_path / 'm'), *args, '--margins']) == 0
    assert violation(tmp_path / 'plain') > 0.0
    assert violation(tmp_path / 'm') == 0.0
    assert _json(tmp_path / 'm')['settings']['margins'] is True


def test_shape_run_writes_a_file_the_controller_accepts_and_warm_starts(tmp_path: Path) -> None:
    """--vars Kp,Kd,Ka,shapes: the run tunes the set shapes too, never ends above its start,
    and writes a controller.yaml that ControllerConfig and the controller node's parameters
    take (types, ranges); a warm start from it recovers the set-shape variables."""
    from it2flc_controller.interface import declared_params, split_values

    out = tmp_path / 'shapes'
    assert main(['--out', str(out), *TINY, '--no-plots', '--seed', '4', '--vars',
                 'Kp,Kd,Ka,shapes']) == 0
    d = _json(out)
    names = ['Kp', 'Kd', 'Ka', 'e_spread', 'e_sigma', 'e_fou', 'de_spread', 'de_sigma',
             'de_fou']
    assert [v['name'] for v in d['space']] == names
    assert d['start']['x'] == {'Kp': 5.5, 'Kd': 0.04, 'Ka': 8.0, 'e_spread': 1.0,
                               'e_sigma': pytest.approx(0.5), 'e_fou': pytest.approx(0.2),
                               'de_spread': 1.0, 'de_sigma': pytest.approx(0.5),
                               'de_fou': pytest.approx(0.2)}
    assert d['best']['cost'] <= d['start']['cost']
    params = load_params_yaml(out / 'controller.yaml')
    cfg = ControllerConfig.from_params(params)
    best = d['best']['x']
    s, m, f = best['e_spread'], best['e_sigma'], best['e_fou']
    assert cfg.e_centers == pytest.approx((-s, 0.0, s))
    assert cfg.e_sigma_lower == pytest.approx((m * (1 - f),) * 3)
    assert cfg.e_sigma_upper == pytest.approx((m * (1 + f),) * 3)
    declared = declared_params(cfg.controller_type)
    for name, value in params.items():
        if name == 'controller_type':
            continue
        spec = declared[name]
        assert type(value) is type(spec.default), name
        if isinstance(value, list):
            assert all(type(v) is float for v in value), name
        elif spec.float_range is not None:
            assert spec.float_range[0] <= value <= spec.float_range[1], name
    assert split_values(params)[0] == cfg

    warm = tmp_path / 'warm'
    assert main(['--out', str(warm), '--population', '4', '--iterations', '1', '--t-end', '0.4',
                 '--no-progress', '--no-plots', '--vars', ','.join(names), '--warm-start',
                 str(out / 'controller.yaml')]) == 0
    dw = _json(warm)
    assert dw['warm_start']['incumbent'] == pytest.approx(best, rel=1e-9)
    assert dw['start']['cost'] == pytest.approx(d['best']['cost'], rel=1e-9)
