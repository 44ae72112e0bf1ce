"""Tests of the tuner's run over axes without ROS: fake axes that record a first-order response.

:class:`FakeAxis` offers what the tuner needs of an axis (:class:`ca_tuner.tuning.tuner_run.Axis`)
and records each episode to a real bag: states every millisecond of a response to the step
whose time constant is ``TAU_KP / kp`` [s], the two setpoints and the valve commands. A larger
``kp`` is then a lower cost, so the tuner's best lies at the upper bound.
"""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest
import yaml

from ca_tuner.bags.io import BagWriter, pneu_typestore
from ca_tuner.errors import TunerError
from ca_tuner.tuning.episode_monitor import EpisodeResult
from ca_tuner.tuning.settings import DOUBLE_ARRAY, PARAMS, check_settings
from ca_tuner.tuning.tuner_run import TunerRun
from it2flc_controller import ControllerConfig

ROOT = Path(__file__).resolve().parents[4]
STORE = pneu_typestore(ROOT / 'src' / 'pneu_msgs' / 'msg')
T = STORE.types
MS = 1_000_000  # [ns]
T_R = 50 * 10**9  # stamp of the first state after a reset [ns]
TAU_KP = 0.5  # time constant of the fake axis times kp [s]


def _header(ns: int) -> Any:
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
        sec=ns // 10**9, nanosec=ns % 10**9), frame_id='fake')


def settings(tmp_path: Path, **changes: Any) -> dict[str, Any]:
    """Checked settings of a small run: kp in [1, 10], 4 candidates, 2 generations."""
    values = {name: ([] if default is DOUBLE_ARRAY else default)
              for name, (default, _) in PARAMS.items()}
    values.update(output_dir=str(tmp_path / 'run'), population=4, iterations=1,
                  variables=['kp'], lower_bounds=[1.0], upper_bounds=[10.0], hold_s=0.05,
                  episode_s=0.3, step_m=0.05, seed=3)
    values.update(changes)
    return check_settings(values)


class FakeAxis:
    """An axis whose controller takes every gain and whose episodes are first-order steps."""

    def __init__(self, ns: str, *, locked: bool = False, reset: bool = True,
                 refuse: float | None = None, invalid: int = 0,
                 refuse_after: int | None = None, restless: int = 0,
                 abort: float | None = None, unconfirmed: int = 0) -> None:
        self.ns = ns
        self.params = {**ControllerConfig().to_params(), 'gains_locked': locked}
        self.reset, self.refuse, self.invalid = reset, refuse, invalid
        self.refuse_after = refuse_after  # refuse every set_gains call after this many
        self.restless = restless  # wait_still fails this many times
        self.abort = abort  # episodes with kp above this are aborted by the safety monitor
        self.unconfirmed = unconfirmed  # confirm_setpoint times out this many times
        self.calls: list[tuple[str, Any]] = []
        self._lock = threading.Lock()

    def _call(self, name: str, arg: Any = None) -> None:
        with self._lock:
            self.calls.append((name, arg))

    def names(self) -> list[str]:
        return [name for name, _ in self.calls]

    def wait_for_axis(self, timeout_s: float = 20.0) -> None:
        self._call('wait_for_axis', timeout_s)

    def get_params(self, names: list[str], timeout_s: float = 20.0) -> dict[str, Any]:
        return {n: self.params[n] for n in names}

    def set_gains(self, values: Mapping[str, Any], timeout_s: float = 20.0
                  ) -> tuple[bool, str]:
        self._call('set_gains', dict(values))
        if self.refuse_after is not None and self.names().count('set_gains') > self.refuse_after:
            return False, 'gains locked meanwhile'
        if self.refuse is not None and values['kp'] > self.refuse:
            return False, f"kp = {values['kp']!r} is too large"
        self.params.update(values)
        return True, ''

    def has_reset(self) -> bool:
        return self.reset

    def confirm_setpoint(self, position: float, timeout_s: float = 5.0,
                         repeat_s: float = 0.2) -> None:
        self._call('confirm_setpoint', position)
        if self.unconfirmed:
            self.unconfirmed -= 1
            raise TunerError(f'{self.ns or "/"}: the controller did not confirm the setpoint '
                             f'{position!r} m within {timeout_s} s (last seen: 0.1)')

    def wait_for_rest(self, position_m: float, *, tol_m: float = 1e-3, tol_m_s: float = 5e-3,
                      timeout_s: float = 2.0) -> bool:
        self._call('wait_for_rest', (position_m, timeout_s))
        return True

    def reset_axis(self, settle_timeout_s: float = 5.0) -> str:
        self._call('reset_axis')
        return 'no reset service: axis at rest'

    def wait_still(self, position_m: float, criterion: Any, timeout_s: float) -> bool:
        self._call('wait_still', (position_m, criterion, timeout_s))
        if self.restless:
            self.restless -= 1
            return False
        return True

    def _record(self, start_m: float, step_m: float, hold_s: float, episode_s: float,
                bag_path: Path | str) -> EpisodeResult:
        """The episode's bag; an invalid result while ``invalid`` episodes are left."""
        if self.invalid:
            self.invalid -= 1
            with BagWriter(bag_path, typestore=STORE, namespace=self.ns):  # a partial bag
                pass
            return EpisodeResult(Path(bag_path), False, 'invalid: a lost state', 0, 0.0, False)
        tau = TAU_KP / float(self.params['kp'])
        step_ns = T_R + round(hold_s * 1e9)
        n = round((hold_s + episode_s) * 1e3) + 1
        with BagWriter(bag_path, typestore=STORE, namespace=self.ns) as bag:
            for t, r in ((T_R, start_m), (step_ns, start_m + step_m)):
                bag.write('setpoint', T['pneu_msgs/msg/PositionSetpoint'](
                    header=_header(t), position=r, velocity=0.0), t)
            for k in range(n):
                t = T_R + k * MS
                dt = max(t - step_ns, 0) * 1e-9
                y = start_m + step_m * (1.0 - math.exp(-dt / tau))
                bag.write('state', T['pneu_msgs/msg/ActuatorState'](
                    header=_header(t), position=y, velocity=0.0, pressure_1=3e5,
                    pressure_2=3e5, spool_position=0.0, supply_pressure=6e5,
                    disturbance_force=0.0, status=8 if k == 0 else 0, sequence=k), t)
                bag.write('valve_command', T['pneu_msgs/msg/ValveCommand'](
                    header=_header(t), voltage=1.0), t)
        if self.abort is not None and float(self.params['kp']) > self.abort:
            return EpisodeResult(Path(bag_path), False, 'aborted: |r - y| too large', n,
                                 hold_s + episode_s, True)
        return EpisodeResult(Path(bag_path), True, 'completed', n, hold_s + episode_s, True)

    def run_reset_step(self, start_m: float, step_m: float, hold_s: float, episode_s: float,
                       bag_path: Path | str, *, storage: str = 'mcap', limits: Any = None,
                       wall_timeout_s: float = 120.0) -> EpisodeResult:
        self._call('run_reset_step', (start_m, step_m, hold_s, episode_s, storage,
                                      wall_timeout_s))
        return self._record(start_m, step_m, hold_s, episode_s, bag_path)

    def run_episode(self, profile: Any, duration_s: float, bag_path: Path | str | None, *,
                    storage: str = 'mcap', step_size_m: float = 0.0, limits: Any = None,
                    wall_timeout_s: float = 120.0, setpoint_timeout_s: float | None = None,
                    after_change_s: float | None = None,
                    confirm_timeout_s: float | None = 5.0) -> EpisodeResult:
        self._call('run_episode', (profile(0.0), profile(duration_s), duration_s, step_size_m,
                                   setpoint_timeout_s, after_change_s))
        assert bag_path is not None
        return self._record(profile(0.0), step_size_m, 0.05, duration_s - 0.05, bag_path)


class Lines:
    """The log and warning lines of a run."""

    def __init__(self) -> None:
        self.info: list[str] = []
        self.warn: list[str] = []


def _run(s: dict[str, Any], axes: list[FakeAxis]) -> tuple[TunerRun, Lines]:
    lines = Lines()
    return TunerRun(s, axes, log=lines.info.append, warn=lines.warn.append), lines


def test_check_axes_waits_for_each_and_names_locked_ones(tmp_path: Path) -> None:
    s = settings(tmp_path, namespaces=['/a', '/b'], axis_timeout_s=7.0)
    axes = [FakeAxis('/a'), FakeAxis('/b', locked=True)]
    tuner, _ = _run(s, axes)
    reason = tuner.check_axes()
    assert reason is not None and reason.startswith("axis '/b': gains locked")
    assert [a.calls for a in axes] == [[('wait_for_axis', 7.0)], [('wait_for_axis', 7.0)]]
    axes[1].params['gains_locked'] = False
    assert tuner.check_axes() is None


def test_run_tunes_applies_and_saves(tmp_path: Path) -> None:
    """Two axes share the episodes; the current kp is candidate 0; the best kp (the upper
    end) is set on both controllers and saved in controller.yaml and summary.json."""
    s = settings(tmp_path, namespaces=['/a', '/b'])
    axes = [FakeAxis('/a'), FakeAxis('/b')]
    tuner, lines = _run(s, axes)
    summary = tuner.run()
    episodes = [c for a in axes for c in a.calls if c[0] == 'run_reset_step']
    assert len(episodes) == 8 and summary['episodes_run'] == 8
    assert all(a.names().count('run_reset_step') > 0 for a in axes)  # both axes worked
    assert episodes[0][1] == (0.0, 0.05, 0.05, 0.3, 'mcap', 60.0)
    first_gains = [c[1]['kp'] for a in axes for c in a.calls if c[0] == 'set_gains']
    assert ControllerConfig().kp == pytest.approx(first_gains[0])  # include_current: first
    best = summary['best_x']['kp']
    assert best > 5.0 and summary['best_cost'] == min(e['cost'] for e in summary['episodes'])
    for axis in axes:
        assert axis.calls[-1] == ('set_gains', summary['applied'])
        assert axis.params['kp'] == best
    doc = yaml.safe_load((tmp_path / 'run' / 'controller.yaml').read_text())
    assert doc['/**']['ros__parameters']['kp'] == best
    saved = json.loads((tmp_path / 'run' / 'summary.json').read_text())
    assert saved['namespaces'] == ['/a', '/b'] and saved['method'] == 'ca'
    assert saved['episode'] == {'start_m': 0.0, 'step_m': 0.05, 'hold_s': 0.05,
                                'episode_s': 0.3, 'storage': 'mcap'}
    assert lines.info[-1].startswith(f'best cost {summary["best_cost"]:.6g} with ')
    assert lines.info[-1].endswith('applied to 2 controller(s); 8 episodes in '
                                   f'{saved["wall_s"]:.1f} s; wrote {tmp_path}/run/'
                                   'controller.yaml, summary.json')
    assert not lines.warn


def test_each_episode_from_rest_at_the_start(tmp_path: Path) -> None:
    """Gains, then the start setpoint confirmed, then rest, then the episode."""
    axis = FakeAxis('')
    tuner, _ = _run(settings(tmp_path, start_m=0.01, settle_timeout_s=1.5), [axis])
    tuner.run()
    steps = axis.names()
    first = steps.index('run_reset_step')
    assert steps[first - 3:first + 1] == ['set_gains', 'confirm_setpoint', 'wait_for_rest',
                                         'run_reset_step']
    assert ('confirm_setpoint', 0.01) in axis.calls
    assert ('wait_for_rest', (0.01, 1.5)) in axis.calls


def test_without_reset_service_the_axis_returns_under_the_incumbent(tmp_path: Path) -> None:
    """An axis without the sim's reset: per episode the candidate's gains are checked, the
    incumbent's set for the return, the start confirmed, rest awaited (the rest criterion of
    the settings), the candidate's gains set again, then the step profile, recorded
    ``episode_s`` past the change; the incumbent is the best scored episode so far."""
    axis = FakeAxis('', reset=False)
    s = settings(tmp_path, iterations=1, rest_band_m=2e-4, rest_time_s=0.3,
                 settle_timeout_s=4.0)
    tuner, _ = _run(s, [axis])
    summary = tuner.run()
    calls = [c for c in axis.calls if c[0] == 'run_episode']
    assert len(calls) == 8 and 'run_reset_step' not in axis.names()
    assert 'reset_axis' not in axis.names()
    assert calls[0][1] == (0.0, 0.05, pytest.approx(0.35), 0.05, 0.5, 0.3)
    names = axis.names()
    first = names.index('run_episode')
    assert names[first - 5:first + 1] == ['set_gains', 'set_gains', 'confirm_setpoint',
                                         'wait_still', 'set_gains', 'run_episode']
    waits = [c[1] for c in axis.calls if c[0] == 'wait_still']
    assert all(w[0] == 0.0 and w[2] == 4.0 for w in waits)
    assert waits[0][1].band_m == 2e-4 and waits[0][1].time_s == 0.3
    # the return of each episode is under the best gains scored before it
    sets = [c[1]['kp'] for c in axis.calls if c[0] == 'set_gains']
    returns = sets[1::3]
    episodes = summary['episodes']
    best = ControllerConfig().to_params()['kp']  # the controller's own gains first
    best_cost = math.inf
    for e, kp_return in zip(episodes, returns, strict=True):
        assert kp_return == pytest.approx(best), (e, kp_return)
        if e['cost'] < best_cost:
            best, best_cost = e['x']['kp'], e['cost']
    assert summary['reset_free'] == [True]
    assert summary['episode_wall_s']['n'] == 8 and summary['episode_wall_s']['max'] > 0.0


def test_an_axis_that_does_not_rest_gives_an_invalid_episode_run_again(tmp_path: Path
                                                                       ) -> None:
    axis = FakeAxis('', reset=False, restless=2)
    tuner, lines = _run(settings(tmp_path, iterations=0), [axis])
    tuner.run()
    assert axis.names().count('wait_still') == 4 + 2
    assert axis.names().count('run_episode') == 4
    assert sum('did not rest at start_m' in w for w in lines.warn) == 2


@pytest.mark.parametrize('reset', [True, False])
def test_an_unconfirmed_start_gives_an_invalid_episode_run_again(tmp_path: Path, reset: bool
                                                                 ) -> None:
    """A start setpoint the controller does not confirm in time is an invalid episode, run
    again (not an error that ends the run); the episodes all run."""
    axis = FakeAxis('', reset=reset, unconfirmed=2)
    tuner, lines = _run(settings(tmp_path, iterations=0), [axis])
    summary = tuner.run()
    episode = 'run_reset_step' if reset else 'run_episode'
    assert axis.names().count(episode) == 4
    assert axis.names().count('confirm_setpoint') == 4 + 2
    assert sum('did not confirm the setpoint' in w and 'running it again' in w
               for w in lines.warn) == 2
    assert all(e['completed'] for e in summary['episodes'])


@pytest.mark.parametrize('reset', [True, False])
def test_an_aborted_episode_gets_the_incumbent_gains_back(tmp_path: Path, reset: bool) -> None:
    """The safety monitor aborts candidates with kp > 6: right after each abort the
    controller gets the incumbent's gains (the controller's own ones before any better)."""
    axis = FakeAxis('', reset=reset, abort=6.0)
    tuner, lines = _run(settings(tmp_path, iterations=1), [axis])
    summary = tuner.run()
    aborted = [e for e in summary['episodes'] if e['message'].startswith('aborted')]
    assert aborted and all(not e['completed'] for e in aborted)
    runs = [k for k, c in enumerate(axis.calls) if c[0] in ('run_episode', 'run_reset_step')]
    # the gains of each episode: the last ones set before it
    kp_at = [float(next(c[1]['kp'] for c in reversed(axis.calls[:k]) if c[0] == 'set_gains'))
             for k in runs]
    n_abort = 0
    for k, kp in zip(runs, kp_at, strict=True):
        if kp > 6.0:
            n_abort += 1
            after = axis.calls[k + 1]
            assert after[0] == 'set_gains' and after[1]['kp'] <= 6.0, after
    assert n_abort == len(aborted)
    assert sum('the incumbent gains are back' in w for w in lines.warn) == len(aborted)
    assert summary['best_x']['kp'] <= 6.0


def test_refused_candidates_cost_without_an_episode(tmp_path: Path) -> None:
    """A refused candidate costs refused_cost, is logged, and runs no episode."""
    axis = FakeAxis('', refuse=8.0)
    tuner, lines = _run(settings(tmp_path, iterations=0, upper_bounds=[20.0]), [axis])
    summary = tuner.run()
    kps = [c[1]['kp'] for c in axis.calls if c[0] == 'set_gains'][:4]
    refused = [e for e in summary['episodes'] if e['message'].startswith('refused: ')]
    assert len(refused) == sum(kp > 8.0 for kp in kps) >= 1
    assert all(e['cost'] == 2 * 1.0e3 and e['bag'] is None for e in refused)
    assert axis.names().count('run_reset_step') == 4 - len(refused)
    assert [w for w in lines.warn if 'controller refused' in w] == [
        f"gen 0 cand {e['candidate']}: controller refused {e['x']}: kp = {e['x']['kp']!r} is "
        'too large' for e in refused]
    assert summary['best_x']['kp'] <= 8.0


def test_best_gains_refused_is_an_error(tmp_path: Path) -> None:
    axis = FakeAxis('/a', refuse_after=4)
    tuner, _ = _run(settings(tmp_path, namespaces=['/a'], iterations=0), [axis])
    with pytest.raises(TunerError, match=r"^/a/controller refused the best gains \{.*\}: gains "
                                         r'locked meanwhile$'):
        tuner.run()
    assert not (tmp_path / 'run' / 'controller.yaml').exists()


def test_invalid_episodes_rerun_then_give_up(tmp_path: Path) -> None:
    """An invalid episode is run again (its partial bag deleted first), at most max_retries
    times; then the run stops naming the axis."""
    axis = FakeAxis('/a', invalid=2)
    tuner, lines = _run(settings(tmp_path, namespaces=['/a'], iterations=0, max_retries=2),
                        [axis])
    tuner.run()
    assert [w.split(': ', 1)[1] for w in lines.warn] == [
        'invalid: a lost state; running it again (1/2)',
        'invalid: a lost state; running it again (2/2)']
    assert lines.warn[0].startswith('gen 0 cand 0 on /a: ')
    axis = FakeAxis('/a', invalid=3)
    tuner, _ = _run(settings(tmp_path / 'again', namespaces=['/a'], iterations=0,
                             max_retries=2), [axis])
    with pytest.raises(TunerError) as err:
        tuner.run()
    assert str(err.value) == '/a: 3 invalid episodes in a row, last: invalid: a lost state'


def test_current_gains_outside_the_bounds_are_no_candidate(tmp_path: Path) -> None:
    axis = FakeAxis('')
    tuner, lines = _run(settings(tmp_path, iterations=0, lower_bounds=[6.0]), [axis])
    tuner.run()
    assert lines.warn == [f'current gains [{ControllerConfig().kp}] lie outside the bounds '
                          '[[6.0, 10.0]]: not a candidate']
    assert all(c[1]['kp'] >= 6.0 for c in axis.calls if c[0] == 'set_gains')
