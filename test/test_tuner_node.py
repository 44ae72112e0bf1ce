"""System tests of the online ``tuner`` node: CA episodes over ROS against lockstep sim axes.

Each test brings up plant_sim + controller (lockstep) pairs, runs the installed ``tuner`` with a
small budget (population 4, one generation after the initial population, 0.1 s hold + 0.5 s
after the step per episode) and checks what the tuner guarantees: it exits 0; the best cost is
the minimum over the episodes and no worse than the default-gain episode (candidate 0 of
generation 0) nor than generation 0's best; every episode's bag exists and scores, read back
with ``read_trace`` and the same cost function, to the cost the tuner used (1e-12); the best
gains are set on every controller; ``controller.yaml`` loads and names only the controller's
parameters. A tiny budget guarantees no strict improvement, so none is asserted.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import pytest

POPULATION = 4
ITERATIONS = 1
N_EPISODES = POPULATION * (ITERATIONS + 1)


def _bring_up(spawn: Any, ns: str = '', plant_args: tuple[str, ...] = ()) -> None:
    """plant_sim + controller in lockstep; a namespaced pair gets its own sim clock."""
    remap = ['-r', f'__ns:={ns}', '-r', f'/clock:={ns}/clock'] if ns else []
    tag = ns.strip('/') or 'root'
    spawn.start('pneu_plant_sim', 'plant_sim',
                ['--ros-args', *remap, '-p', 'clock_mode:=lockstep',
                 '-p', 'lockstep_max_rtf:=1.0', *plant_args], label=f'plant_sim_{tag}')
    spawn.start('it2flc_controller', 'controller',
                ['--ros-args', *remap, '-p', 'use_sim_time:=true'], label=f'controller_{tag}')


def _run_tuner(spawn: Any, out: Path, namespaces: list[str], timeout_s: float = 150.0,
               extra: tuple[str, ...] = ()) -> dict[str, Any]:
    ns_list = '[' + ', '.join(f"'{ns}'" for ns in namespaces) + ']'
    proc = spawn.start('ca_tuner', 'tuner', [
        '--ros-args', '-p', f'namespaces:={ns_list}', '-p', f'output_dir:={out}',
        '-p', f'population:={POPULATION}', '-p', f'iterations:={ITERATIONS}', '-p', 'seed:=3',
        '-p', 'hold_s:=0.1', '-p', 'episode_s:=0.5', '-p', 'axis_timeout_s:=60.0', *extra],
        label='tuner')
    try:
        rc = proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        pytest.fail(f'tuner still running after {timeout_s} s:\n{spawn.log("tuner")[-4000:]}')
    assert rc == 0, f'tuner exited {rc}:\n{spawn.log("tuner")[-4000:]}'
    return json.loads((out / 'summary.json').read_text())


def _controller_params(probe: Any, ns: str, names: list[str]) -> dict[str, Any]:
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    client = probe.node.create_client(GetParameters, f'{ns}/controller/get_parameters')
    res = probe.call(client, GetParameters.Request(names=names))
    return {n: parameter_value_to_python(v) for n, v in zip(names, res.values, strict=True)}


def _controller_names(probe: Any, ns: str) -> set[str]:
    from rcl_interfaces.srv import ListParameters

    client = probe.node.create_client(ListParameters, f'{ns}/controller/list_parameters')
    return set(probe.call(client, ListParameters.Request()).result.names)


def _check_bags_score_as_logged(summary: dict[str, Any]) -> None:
    from ca_tuner.bags.io import read_trace
    from ca_tuner.scoring.cost import CostWeights
    from ca_tuner.tuning.online import cost_weights, trace_cost

    weights = cost_weights(summary['cost'], summary['weights']['failure'])
    assert weights == CostWeights(**summary['weights'])
    for ep in summary['episodes']:
        assert ep['bag'] is not None, f'candidate never ran: {ep}'
        assert (Path(ep['bag']) / 'metadata.yaml').is_file(), ep['bag']
        assert 'unscorable' not in ep['message'], ep
        score = trace_cost(read_trace(ep['bag']), weights, completed=ep['completed'])
        assert abs(score.cost - ep['cost']) <= 1e-12 * max(1.0, abs(ep['cost'])), ep


def _check_result(summary: dict[str, Any], out: Path) -> None:
    from it2flc_controller import ControllerConfig

    episodes = summary['episodes']
    assert len(episodes) == N_EPISODES
    assert sorted((e['generation'], e['candidate']) for e in episodes) == [
        (g, i) for g in range(ITERATIONS + 1) for i in range(POPULATION)]
    costs = [e['cost'] for e in episodes]
    best = min(episodes, key=lambda e: e['cost'])
    assert summary['best_cost'] == min(costs)
    assert summary['best_x'] == best['x']
    history = summary['history']
    assert len(history) == ITERATIONS + 1
    assert all(b <= a for a, b in zip(history, history[1:], strict=False))
    assert history[0] == summary['generation_best'][0]
    assert summary['best_cost'] <= history[0]
    default = next(e for e in episodes if (e['generation'], e['candidate']) == (0, 0))
    config = ControllerConfig()
    assert default['x'] == pytest.approx({'kp': config.kp, 'kd': config.kd, 'ka': config.ka},
                                         rel=1e-12)
    assert summary['best_cost'] <= default['cost']
    lines = (out / 'episodes.jsonl').read_text().splitlines()
    assert len(lines) >= N_EPISODES
    assert json.loads((out / 'checkpoint.json').read_text())['ca']['nit'] == ITERATIONS


def _check_applied(probe: Any, summary: dict[str, Any], out: Path, namespaces: list[str]
                   ) -> None:
    from ca_tuner.tuning.offline import load_params_yaml

    best = summary['best_x']
    for ns in namespaces:
        assert _controller_params(probe, ns, list(best)) == best, ns
    params = load_params_yaml(out / 'controller.yaml')
    assert {k: params[k] for k in best} == best
    assert set(params) <= _controller_names(probe, namespaces[0])


def test_tuner_node_without_a_reset_service(spawn: Any, probe: Any, tmp_path: Path) -> None:
    """The sim with its reset switched off (``reset_service:=false``, as a real driver): every
    episode returns to the start under the incumbent's gains, rests there (the rest
    criterion), then steps; the run completes with every episode scored from its bag, and the
    summary reports the axis as reset-free with the episodes' wall times."""
    _bring_up(spawn, plant_args=('-p', 'reset_service:=false'))
    out = tmp_path / 'run'
    summary = _run_tuner(spawn, out, [''], timeout_s=240.0,
                         extra=('-p', 'settle_timeout_s:=10.0', '-p', 'rest_time_s:=0.1'))
    assert not probe.node.get_service_names_and_types_by_node('plant_sim', '/') or all(
        not name.endswith('/reset')
        for name, _ in probe.node.get_service_names_and_types_by_node('plant_sim', '/'))
    assert summary['reset_free'] == [True]
    _check_result(summary, out)
    _check_bags_score_as_logged(summary)
    walls = summary['episode_wall_s']
    assert walls['n'] == N_EPISODES and 0.0 < walls['median'] <= walls['max']
    log = spawn.log('tuner')
    assert 'plant reset' not in log
    _check_applied(probe, summary, out, [''])


def test_tuner_node_one_axis(spawn: Any, probe: Any, tmp_path: Path) -> None:
    """Online tuning with one pair: bags score as logged, best applied and saved."""
    _bring_up(spawn)
    out = tmp_path / 'run'
    summary = _run_tuner(spawn, out, [''])
    _check_result(summary, out)
    _check_bags_score_as_logged(summary)
    _check_applied(probe, summary, out, [''])
    assert {e['namespace'] for e in summary['episodes']} == {''}
    print(f"one axis: {summary['episodes_per_min']:.1f} episodes/min")


def test_tuner_node_two_axes(spawn: Any, probe: Any, tmp_path: Path) -> None:
    """Two namespaced pairs share a generation's episodes; both get the best gains."""
    for ns in ('/a', '/b'):
        _bring_up(spawn, ns)
    out = tmp_path / 'run'
    summary = _run_tuner(spawn, out, ['/a', '/b'])
    _check_result(summary, out)
    _check_bags_score_as_logged(summary)
    _check_applied(probe, summary, out, ['/a', '/b'])
    assert {e['namespace'] for e in summary['episodes']} == {'/a', '/b'}
    print(f"two axes: {summary['episodes_per_min']:.1f} episodes/min")


def test_tuner_killed_resumes_to_the_uninterrupted_result(spawn, tmp_path) -> None:
    """Kill -9 the tuner mid-run; restarted on the same output folder it re-runs at most the
    interrupted episode and ends with the best gains of an uninterrupted run (same seed); every
    completed episode's bag reads back (doc/tuning.md, section 'Online tuning'). Needs
    deterministic episodes: the sim's reset and scheduled setpoints make the same gains give
    the same bag."""
    import os
    import signal
    import time

    from ca_tuner.bags.io import read_trace

    _bring_up(spawn)
    args = ['-p', 'namespaces:=[\'\']', '-p', f'population:={POPULATION}',
            '-p', f'iterations:={ITERATIONS}', '-p', 'seed:=5', '-p', 'hold_s:=0.1',
            '-p', 'episode_s:=0.3', '-p', 'axis_timeout_s:=60.0',
            '-p', 'include_current:=false']
    whole = tmp_path / 'whole'
    proc = spawn.start('ca_tuner', 'tuner', ['--ros-args', *args, '-p', f'output_dir:={whole}'],
                       label='tuner-whole')
    assert proc.wait(200) == 0, spawn.log('tuner-whole')[-3000:]
    reference = json.loads((whole / 'summary.json').read_text())

    cut = tmp_path / 'cut'
    cut_args = ['--ros-args', *args, '-p', f'output_dir:={cut}']
    proc = spawn.start('ca_tuner', 'tuner', cut_args, label='tuner-cut')
    log = cut / 'episodes.jsonl'
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if log.exists() and len(log.read_text().splitlines()) >= POPULATION + 1:
            break
        time.sleep(0.05)
    assert proc.poll() is None, 'the tuner finished before it could be killed'
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = len(log.read_text().splitlines())
    proc = spawn.start('ca_tuner', 'tuner', cut_args, label='tuner-resumed')
    assert proc.wait(200) == 0, spawn.log('tuner-resumed')[-3000:]
    resumed = json.loads((cut / 'summary.json').read_text())
    assert resumed['best_x'] == reference['best_x']
    assert resumed['best_cost'] == reference['best_cost']
    episodes = resumed['episodes']
    assert len(episodes) == len(reference['episodes'])
    reruns = len(log.read_text().splitlines()) - len(episodes)
    assert reruns <= 1, f'{reruns} episodes run twice'
    assert done_before >= POPULATION + 1
    for ep in episodes:
        assert read_trace(ep['bag']) is not None  # every completed episode's bag is intact


#: gains tuned offline with the margin constraints (tune_offline --margins): they pass the
#: margin limits (worst-corner gain margin 6.07 dB), and about half of their +-30 % trust region
#: does not (a higher loop gain), so a warm-started run meets both kinds of candidate
WARM_GAINS = {'kp': 13.07, 'kd': 0.1515, 'ka': 3.86}


def test_tuner_warm_start_refuses_failing_margins_without_an_episode(spawn: Any, probe: Any,
                                                                     tmp_path: Path) -> None:
    """A warm start from a parameter file: the incumbent is the first episode, every candidate
    lies in the trust region, and a candidate whose linear margins fail (margin_check 'auto':
    on with a warm start) is refused without an episode: no bag, the refused cost. With seed 4
    generation 0 holds two such candidates (computed from the seed alone, before any cost)."""
    import yaml

    from ca_tuner.optim.trust import TrustRegion
    from ca_tuner.tuning.offline import offline_space
    from ca_tuner.tuning.online import cost_weights, refused_cost
    from it2flc_controller import ControllerConfig

    warm = tmp_path / 'warm.yaml'
    warm.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        **ControllerConfig().to_params(), **WARM_GAINS}}}))
    _bring_up(spawn)
    out = tmp_path / 'run'
    proc = spawn.start('ca_tuner', 'tuner', [
        '--ros-args', '-p', "namespaces:=['']", '-p', f'output_dir:={out}',
        '-p', f'population:={POPULATION}', '-p', f'iterations:={ITERATIONS}', '-p', 'seed:=4',
        '-p', 'hold_s:=0.1', '-p', 'episode_s:=0.5', '-p', 'axis_timeout_s:=60.0',
        '-p', f'warm_start:={warm}'], label='tuner-warm')
    rc = proc.wait(150)
    assert rc == 0, spawn.log('tuner-warm')[-4000:]
    summary = json.loads((out / 'summary.json').read_text())
    episodes = summary['episodes']
    assert len(episodes) == N_EPISODES
    assert episodes[0]['x'] == WARM_GAINS and episodes[0]['bag'] is not None
    refused = [e for e in episodes if e['message'].startswith('refused: margins:')]
    ran = [e for e in episodes if e not in refused]
    assert sum(1 for e in refused if e['generation'] == 0) == 2, episodes
    weights = cost_weights(summary['cost'], summary['weights']['failure'])
    for e in refused:
        assert e['bag'] is None and e['cost'] == refused_cost(weights), e
        assert not (out / 'episodes' / f"gen{e['generation']:03d}_cand{e['candidate']:02d}"
                    ).exists()
    _check_bags_score_as_logged({**summary, 'episodes': ran})
    space = offline_space(list(WARM_GAINS))
    region = TrustRegion(space, list(WARM_GAINS.values()), radius=0.3)
    gen0 = [list(e['x'].values()) for e in episodes if e['generation'] == 0]
    assert region.contains(gen0)
    assert summary['best_cost'] <= episodes[0]['cost']
    assert _controller_params(probe, '', list(WARM_GAINS)) == summary['best_x']


def test_tuner_warm_start_incumbent_failing_margins_exits_2(spawn: Any, tmp_path: Path
                                                           ) -> None:
    """A warm-start incumbent that fails the margin check stops the tuner before any episode:
    exit 2, one error line naming the file and the failing margin, nothing written."""
    import yaml

    from it2flc_controller import ControllerConfig

    # kp 5, kd 0.1, ka 12 (the former IT2 defaults) miss the gain margin: 4.43 dB
    warm = tmp_path / 'fragile.yaml'
    fragile = {**ControllerConfig().to_params(), 'kp': 5.0, 'kd': 0.1, 'ka': 12.0}
    warm.write_text(yaml.safe_dump({'/**': {'ros__parameters': fragile}}))
    _bring_up(spawn)
    out = tmp_path / 'run'
    proc = spawn.start('ca_tuner', 'tuner', [
        '--ros-args', '-p', f'output_dir:={out}', '-p', 'axis_timeout_s:=60.0',
        '-p', f'warm_start:={warm}'], label='tuner-refused')
    assert proc.wait(90) == 2, spawn.log('tuner-refused')[-3000:]
    log = spawn.log('tuner-refused')
    assert f"tuner: error: warm start '{warm}': the incumbent" in log
    assert 'fails the margin check (margins: gain margin 4.43 dB < 6 dB' in log
    assert not (out / 'episodes.jsonl').exists()


def test_tuner_node_tunes_set_shapes(spawn: Any, probe: Any, tmp_path: Path) -> None:
    """Set-shape variables online: every candidate's arrays are set on the controller (none
    refused), the bags score as logged, and the best shapes end on the controller and in
    controller.yaml as the arrays they stand for (ca_tuner.scoring.variables)."""
    from ca_tuner.tuning.offline import load_params_yaml
    from ca_tuner.tuning.online import candidate_params
    from it2flc_controller import ControllerConfig

    _bring_up(spawn)
    out = tmp_path / 'run'
    summary = _run_tuner(spawn, out, [''],
                         extra=('-p', "variables:=['kp', 'e_spread', 'e_fou', 'de_sigma']"))
    episodes = summary['episodes']
    assert len(episodes) == N_EPISODES
    assert not [e for e in episodes if e['message'].startswith('refused')], episodes
    _check_bags_score_as_logged(summary)
    default = next(e for e in episodes if (e['generation'], e['candidate']) == (0, 0))
    assert default['x'] == pytest.approx({'kp': 5.5, 'e_spread': 1.0, 'e_fou': 0.2,
                                          'de_sigma': 0.5}, rel=1e-12)
    arrays = candidate_params(summary['best_x'], ControllerConfig().to_params())
    assert set(arrays) == {'kp', 'e_centers', 'e_sigma_lower', 'e_sigma_upper',
                           'de_sigma_lower', 'de_sigma_upper'}
    assert summary['applied'] == arrays
    got = _controller_params(probe, '', list(arrays))
    assert {k: (list(v) if not isinstance(v, float) else v) for k, v in got.items()} == arrays
    params = load_params_yaml(out / 'controller.yaml')
    assert {k: params[k] for k in arrays} == arrays


def test_tuner_node_refuses_a_footprint_on_a_type_1_controller(spawn: Any, tmp_path: Path
                                                                ) -> None:
    """e_fou on a 't1' controller (no footprint): exit 2 before any episode, one error line
    naming the variable and the type."""
    spawn.start('pneu_plant_sim', 'plant_sim',
                ['--ros-args', '-p', 'clock_mode:=lockstep'], label='plant_sim_t1')
    spawn.start('it2flc_controller', 'controller',
                ['--ros-args', '-p', 'use_sim_time:=true', '-p', 'controller_type:=t1'],
                label='controller_t1')
    out = tmp_path / 'run'
    proc = spawn.start('ca_tuner', 'tuner', [
        '--ros-args', '-p', f'output_dir:={out}', '-p', 'axis_timeout_s:=60.0',
        '-p', "variables:=['t1_shapes', 'e_fou']"], label='tuner-t1')
    assert proc.wait(90) == 2, spawn.log('tuner-t1')[-3000:]
    log = spawn.log('tuner-t1')
    assert "'e_fou': controller_type 't1' has no footprint of uncertainty" in log
    assert not (out / 'episodes.jsonl').exists()
