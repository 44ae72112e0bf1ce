"""score_bag: bags (ours and ``ros2 bag record``-like) scored as the metrics module scores them.

The CLI cases run the installed executable as a subprocess (exit code, one stderr line per
failure naming the bag, never a traceback); the rest call :func:`ca_tuner.cli.score_bag.main` or
the reading functions in-process. Every bag goes to ``tmp_path``.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ros_harness import executable  # test/ is on sys.path (conftest.py)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ca_tuner.bags.io import BagWriter, msg_dir, pneu_typestore, read_trace
from ca_tuner.bags.score import find_step_time
from ca_tuner.cli.score_bag import main
from ca_tuner.errors import BagError, TunerError
from ca_tuner.records import Trace
from ca_tuner.scoring.metrics import step_metrics, tracking_metrics

STORAGES = ['mcap', 'sqlite3']
TAU_S = 0.1  # time constant of the first-order response [s]
STEP_M = 0.1  # step size [m]
T_STEP_S = 0.1  # step time [s]
DT_NS = 1_000_000  # 1 kHz
N = 1500  # samples, 1.5 s
KP_V_M = 100.0  # proportional command gain [V/m]
U_MAX_V = 5.0  # command limit [V]
STORE = pneu_typestore()


# ------------------------------------------------------------------------------ bag makers
def first_order_trace() -> Trace:
    """A first-order response to a 0.1 m step at 0.1 s, 1 kHz, with clipped P commands."""
    t = np.arange(N) * DT_NS * 1e-9
    r = np.where(t >= T_STEP_S, STEP_M, 0.0)
    y = np.where(t >= T_STEP_S, STEP_M * (1.0 - np.exp(-(t - T_STEP_S) / TAU_S)), 0.0)
    u_unsat = KP_V_M * (r - y)
    u = np.clip(u_unsat, -U_MAX_V, U_MAX_V)
    return Trace(t_s=t, setpoint_m=r, position_m=y, command_v=u,
                 saturated=np.abs(u_unsat) > U_MAX_V)


def _header(ns: int) -> Any:
    t = STORE.types
    return t['std_msgs/msg/Header'](
        stamp=t['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9),
        frame_id='axis')


def episode_messages(trace: Trace, *, latency_ns: int = 0,
                     drop_commands: frozenset[int] = frozenset()) -> list[tuple[str, int, Any]]:
    """(relative topic, log time [ns], message) of a trace; setpoints only when they change."""
    t = STORE.types
    out: list[tuple[str, int, Any]] = []
    last_sp = math.nan
    for k in range(len(trace)):
        ns = int(round(trace.t_s[k] * 1e9))
        if trace.setpoint_m[k] != last_sp:
            last_sp = float(trace.setpoint_m[k])
            out.append(('setpoint', ns, t['pneu_msgs/msg/PositionSetpoint'](
                header=_header(ns), position=last_sp, velocity=0.0)))
        out.append(('state', ns + latency_ns, t['pneu_msgs/msg/ActuatorState'](
            header=_header(ns), position=float(trace.position_m[k]), velocity=0.0,
            pressure_1=3.7e5, pressure_2=3.7e5, spool_position=0.0, supply_pressure=6e5,
            disturbance_force=0.0, status=0, sequence=k)))
        if k not in drop_commands:
            out.append(('valve_command', ns + 2 * latency_ns + 1000, t[
                'pneu_msgs/msg/ValveCommand'](header=_header(ns),
                                              voltage=float(trace.command_v[k]))))
        e = float(trace.setpoint_m[k] - trace.position_m[k])
        out.append(('controller_state', ns + 2 * latency_ns + 2000, t[
            'pneu_msgs/msg/ControllerState'](
            header=_header(ns), setpoint=float(trace.setpoint_m[k]),
            position=float(trace.position_m[k]), error=e, error_rate=0.0, z_lower=0.0,
            z_upper=0.0, pressure_feedback=0.0, command_unsaturated=KP_V_M * e,
            command=float(trace.command_v[k]), saturated=bool(trace.saturated[k]),
            safe_reason=0, fault_count=0, refused_setpoints=0, command_publishers=1,
                setpoint_publishers=1)))
    return out


def write_ours(path: Path, storage: str = 'mcap', trace: Trace | None = None,
               namespace: str = '', drop_commands: frozenset[int] = frozenset()) -> Path:
    """Write a trace with BagWriter (how the tuner records)."""
    trace = first_order_trace() if trace is None else trace
    with BagWriter(path, storage=storage, typestore=STORE, namespace=namespace) as bag:
        for name, ns, msg in episode_messages(trace, drop_commands=drop_commands):
            bag.write(name, msg, ns)
    return path


def write_recorded(path: Path, storage: str, *, version: int = 9, namespace: str = '/axis1',
                   store: Typestore = STORE, skip: tuple[str, ...] = ()) -> Path:
    """Write a bag as ``ros2 bag record -a`` would: its own metadata version, receive-time log
    stamps (with latency), graph topics beside ours, namespaced topic names."""
    plugin = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}[storage]
    types = {'state': 'pneu_msgs/msg/ActuatorState', 'valve_command': 'pneu_msgs/msg/ValveCommand',
             'setpoint': 'pneu_msgs/msg/PositionSetpoint',
             'controller_state': 'pneu_msgs/msg/ControllerState'}
    writer = Writer(path, version=version, storage_plugin=plugin)
    writer.open()
    conns = {name: writer.add_connection(f'{namespace}/{name}', typ, typestore=store)
             for name, typ in types.items() if name not in skip}
    rosout = writer.add_connection('/rosout', 'rcl_interfaces/msg/Log', typestore=STORE)
    log = STORE.types['rcl_interfaces/msg/Log'](
        stamp=STORE.types['builtin_interfaces/msg/Time'](sec=0, nanosec=0), level=20,
        name='plant', msg='started', file='', function='', line=0)
    writer.write(rosout, 5, STORE.serialize_cdr(log, 'rcl_interfaces/msg/Log'))
    for name, ns, msg in episode_messages(first_order_trace(), latency_ns=150_000):
        if name in conns:
            writer.write(conns[name], ns, store.serialize_cdr(msg, types[name])
                         if store is STORE else _reserialize(store, msg, types[name]))
    writer.close()
    return path


def _reserialize(store: Typestore, msg: Any, msgtype: str) -> bytes:
    """Serialize ``msg`` under another store's definition of ``msgtype`` (fields it knows)."""
    cls = store.types[msgtype]
    fields = {k: getattr(msg, k) for k in cls.__dataclass_fields__ if k != '__msgtype__'}
    return store.serialize_cdr(cls(**fields), msgtype)


def other_state_store() -> Typestore:
    """A typestore whose pneu_msgs/msg/ActuatorState lacks its last field (``status``)."""
    store = pneu_typestore()
    text = (msg_dir() / 'ActuatorState.msg').read_text()
    lines = [ln for ln in text.splitlines() if not ln.strip().startswith('uint8 status')]
    other = get_typestore(Stores.ROS2_JAZZY)
    types = {k: v for k, v in store.fielddefs.items() if k.startswith('pneu_msgs/')}
    types.update(get_types_from_msg('\n'.join(lines), 'pneu_msgs/msg/ActuatorState'))
    other.register(types)
    return other


def truncate(bag: Path) -> Path:
    """Cut the bag's storage file in half."""
    (f,) = [p for p in bag.iterdir() if p.suffix in ('.mcap', '.db3')]
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])
    return bag


def decode(value: Any) -> float:
    """Inverse of score_bag's JSON encoding of floats (null NaN, 'inf' strings)."""
    return math.nan if value is None else float(value)


def same(a: float, b: float) -> bool:
    """Equal floats, NaN equal to NaN."""
    return (math.isnan(a) and math.isnan(b)) or a == b


def run_cli(*args: str | Path) -> subprocess.CompletedProcess[str]:
    """Run the installed score_bag executable."""
    exe = executable('ca_tuner', 'score_bag')
    return subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True,
                          timeout=60, check=False)


def run_main(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, Any, str]:
    """Run main() in-process with ``--json -``; returns (exit code, JSON document, stderr)."""
    code = main([*map(str, args), '--json', '-'])
    out, err = capsys.readouterr()
    return code, json.loads(out), err


# ------------------------------------------------------------------------------ scoring
@pytest.mark.parametrize('storage', STORAGES)
def test_score_bag_equals_metrics_module(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                         storage: str) -> None:
    """The JSON of a bag equals step_metrics and tracking_metrics on its trace read back."""
    bag = write_ours(tmp_path / 'episode', storage)
    code, doc, err = run_main(capsys, bag)
    assert (code, err) == (0, '')
    (rec,) = doc['bags']
    back = read_trace(bag)
    want = step_metrics(back.t_s, back.setpoint_m, back.position_m, back.command_v,
                        saturated=back.saturated).to_dict()
    got = {k: decode(v) for k, v in rec['metrics'].items()}
    assert got.keys() == want.keys()
    assert all(same(got[k], want[k]) for k in want), (got, want)
    track = tracking_metrics(back.t_s, back.setpoint_m, back.position_m)
    assert rec['tracking'] == {'rms_m': track.rms_m, 'peak_m': track.peak_m}
    assert (rec['samples'], rec['missing_commands'], rec['namespace']) == (N, 0, '')
    assert doc['failed'] == [] and doc['settle_band'] == 0.02


def test_score_bag_first_order_analytic(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    """A first-order step scores to the analytic answers within the 1 ms sampling."""
    code, doc, _ = run_main(capsys, write_ours(tmp_path / 'episode'))
    assert code == 0
    m = {k: decode(v) for k, v in doc['bags'][0]['metrics'].items()}
    horizon = (N - 1) * 1e-3 - T_STEP_S
    decay = 1.0 - math.exp(-2.0 * horizon / TAU_S)
    assert m['step_time_s'] == pytest.approx(T_STEP_S, abs=1e-12)
    assert m['step_size_m'] == pytest.approx(STEP_M, abs=1e-12)
    assert m['rise_time_s'] == pytest.approx(TAU_S * math.log(9.0), abs=1e-4)
    assert m['settling_time_s'] == pytest.approx(TAU_S * math.log(50.0), abs=1e-4)
    assert m['ise_m2s'] == pytest.approx(STEP_M**2 * TAU_S / 2 * decay, rel=1e-4)
    assert m['iae_ms'] == pytest.approx(STEP_M * TAU_S, rel=1e-4)
    assert m['itae_ms2'] == pytest.approx(STEP_M * TAU_S**2, rel=1e-3)
    assert m['overshoot_pct'] == 0.0
    assert m['steady_state_error_m'] < 1e-6
    # u = 5 V (clipped) until e = 0.05 m at tau ln 2, then Kp S exp(-t/tau)
    effort = U_MAX_V**2 * TAU_S * math.log(2.0) + 0.5 * (KP_V_M * STEP_M) ** 2 * TAU_S / 4
    assert m['effort_v2s'] == pytest.approx(effort, rel=1e-3)
    assert m['saturation_share'] == pytest.approx(TAU_S * math.log(2.0) / horizon, abs=2e-3)


def test_score_bag_step_time_constant_setpoint() -> None:
    """A setpoint held from the first sample puts the step there; a late change at the change."""
    t = np.linspace(0.0, 1.0, 11)
    y = np.zeros(11)
    assert find_step_time(Trace(t, np.full(11, 0.1), y, y)) == 0.0
    assert find_step_time(Trace(t, np.where(t > 0.25, 0.1, 0.0), y, y)) == pytest.approx(0.3)
    with pytest.raises(TunerError, match='only at the last sample'):
        find_step_time(Trace(t, np.where(t > 0.95, 0.1, 0.0), y, y))


def test_score_bag_constant_setpoint_bag(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """A bag whose setpoint is applied before the first state scores its step from t[0]."""
    full = first_order_trace()
    k = int(round(T_STEP_S / 1e-3))
    tail = Trace(full.t_s[k:], full.setpoint_m[k:], full.position_m[k:], full.command_v[k:],
                 saturated=full.saturated[k:])
    code, doc, _ = run_main(capsys, write_ours(tmp_path / 'late', trace=tail))
    assert code == 0
    m = doc['bags'][0]['metrics']
    assert m['step_time_s'] == 0.0
    assert m['rise_time_s'] == pytest.approx(TAU_S * math.log(9.0), abs=1e-4)


@pytest.mark.parametrize(('storage', 'version'), [('mcap', 9), ('sqlite3', 8)])
def test_score_bag_recorded_namespaced(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       storage: str, version: int) -> None:
    """A ros2-bag-record-like bag (v8/v9, /axis1/..., /rosout, latency) scores like ours."""
    rec_bag = write_recorded(tmp_path / 'recorded', storage, version=version)
    ours = write_ours(tmp_path / 'ours', storage)
    code, doc, err = run_main(capsys, rec_bag, ours)
    assert (code, err) == (0, '')
    got, want = doc['bags']
    assert got['namespace'] == '/axis1'
    assert got['metrics'] == want['metrics']
    for ns in ('/axis1', 'axis1', '/axis1/'):
        code, doc, _ = run_main(capsys, rec_bag, '--namespace', ns)
        assert code == 0 and doc['bags'][0]['metrics'] == want['metrics']


def test_score_bag_missing_commands_counted(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """States without a command are counted; after the step they make the efforts inf."""
    code, doc, _ = run_main(capsys, write_ours(tmp_path / 'before', drop_commands=frozenset({0})))
    assert code == 0
    assert doc['bags'][0]['missing_commands'] == 1
    assert math.isfinite(doc['bags'][0]['metrics']['effort_v2s'])  # before the step
    code, doc, _ = run_main(capsys, write_ours(tmp_path / 'episode',
                                               drop_commands=frozenset({200, 201, 202})))
    assert code == 0
    rec = doc['bags'][0]
    assert rec['missing_commands'] == 3
    assert rec['metrics']['effort_v2s'] == 'inf'
    assert rec['metrics']['ise_m2s'] > 0


def test_score_bag_without_commands_or_diagnostics(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """No valve commands: NaN (null) efforts; no controller_state: null saturation share."""
    bag = write_recorded(tmp_path / 'bare', 'mcap', skip=('valve_command', 'controller_state'))
    code, doc, _ = run_main(capsys, bag)
    assert code == 0
    m = doc['bags'][0]['metrics']
    assert m['effort_v2s'] is None and m['saturation_share'] is None
    assert doc['bags'][0]['missing_commands'] == N


def test_score_bag_settle_band_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--settle-band 0.05 gives the 5 % settling time tau ln 20."""
    code, doc, _ = run_main(capsys, write_ours(tmp_path / 'episode'), '--settle-band', '0.05')
    assert code == 0 and doc['settle_band'] == 0.05
    assert doc['bags'][0]['metrics']['settling_time_s'] == pytest.approx(
        TAU_S * math.log(20.0), abs=1e-4)


def test_score_bag_folder_expands(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A folder of bags scores each bag inside, and reports an interrupted one."""
    runs = tmp_path / 'runs'
    runs.mkdir()
    write_ours(runs / 'ep0', 'mcap')
    write_ours(runs / 'ep1', 'sqlite3')
    (runs / 'ep2.incomplete').mkdir()  # a killed recording: no metadata.yaml
    code, doc, err = run_main(capsys, runs)
    assert code == 1
    assert [Path(b['bag']).name for b in doc['bags']] == ['ep0', 'ep1']
    assert doc['bags'][0]['metrics'] == doc['bags'][1]['metrics']
    assert err.splitlines() == [
        f"score_bag: error: {runs / 'ep2.incomplete'}: bag "
        f"{str(runs / 'ep2.incomplete')!r} is an interrupted recording (marked incomplete)"]


def test_score_bag_table_has_a_row_per_bag(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """Without --json - the table goes to stdout: a header and one row per bag."""
    a, b = write_ours(tmp_path / 'a'), write_ours(tmp_path / 'b', 'sqlite3')
    json_path = tmp_path / 'scores.json'
    assert main([str(a), str(b), '--json', str(json_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 3
    assert lines[0].split()[:4] == ['bag', 'samples', 'ISE', '[m^2']
    assert lines[1].split()[:2] == [str(a), str(N)] and lines[2].startswith(str(b))
    assert len(json.loads(json_path.read_text())['bags']) == 2


# ------------------------------------------------------------------------------ broken bags
def _broken_cases(tmp: Path) -> dict[str, tuple[Path, str]]:
    """Every broken-bag case (doc/tuning.md, section 'Bags'): path and a regex of its error."""
    cases: dict[str, tuple[Path, str]] = {}
    (tmp / 'empty').mkdir()
    cases['empty folder'] = (tmp / 'empty', 'empty folder')
    nometa = write_ours(tmp / 'nometa')
    (nometa / 'metadata.yaml').unlink()
    cases['no metadata'] = (nometa, 'no metadata.yaml')
    for storage in STORAGES:
        cases[f'truncated {storage}'] = (truncate(write_ours(tmp / f'cut_{storage}', storage)),
                                         'truncated or corrupt')
    foreign = tmp / 'foreign'
    writer = Writer(foreign, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conn = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=STORE)
    writer.write(conn, 1, STORE.serialize_cdr(STORE.types['std_msgs/msg/String'](data='hi'),
                                              'std_msgs/msg/String'))
    writer.close()
    cases['no topics'] = (foreign, r'has none of the topics .*/chatter')
    other = other_state_store()
    for storage in STORAGES:
        bag = write_recorded(tmp / f'otherdef_{storage}', storage, store=other)
        cases[f'other definition {storage}'] = (bag, 'different message definition')
    nohash = write_recorded(tmp / 'otherdef_nohash', 'mcap', store=other)
    meta = nohash / 'metadata.yaml'
    meta.write_text(re.sub(r'type_description_hash:\s*RIHS01_[0-9a-f]+',
                           "type_description_hash: ''", meta.read_text()))
    cases['other definition, no hash'] = (nohash, 'different message definition')
    liar = tmp / 'otherdef_ourhash'
    writer = Writer(liar, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    msgdef, _ = other.generate_msgdef('pneu_msgs/msg/ActuatorState', ros_version=2)
    writer.add_connection('/state', 'pneu_msgs/msg/ActuatorState', msgdef=msgdef,
                          rihs01=STORE.hash_rihs01('pneu_msgs/msg/ActuatorState'))
    writer.close()
    cases['other definition, our hash'] = (liar, 'hash mismatch')
    with pytest.raises(RuntimeError), BagWriter(tmp / 'killed') as bag:
        bag.write('setpoint', episode_messages(first_order_trace())[0][2], 0)
        raise RuntimeError('recording interrupted')
    cases['incomplete'] = (tmp / 'killed.incomplete', 'interrupted recording')
    cases['not a bag'] = (tmp / 'nope', 'does not exist')
    return cases


@pytest.fixture(scope='module')
def broken(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, str]]:
    """The broken bags, written once for the module."""
    return _broken_cases(tmp_path_factory.mktemp('broken'))


CASES = ['empty folder', 'no metadata', 'truncated mcap', 'truncated sqlite3', 'no topics',
         'other definition mcap', 'other definition sqlite3', 'other definition, no hash',
         'other definition, our hash', 'incomplete', 'not a bag']


@pytest.mark.parametrize('case', CASES)
def test_score_bag_broken_bag_raises_bag_error(broken: dict[str, tuple[Path, str]],
                                               case: str) -> None:
    """Each broken bag gives a BagError that names the bag."""
    path, pattern = broken[case]
    with pytest.raises(BagError, match=pattern) as info:
        read_trace(path)
    assert repr(str(path)) in str(info.value)
    assert '\n' not in str(info.value)


def test_score_bag_truncated_db3_fails_during_iteration(tmp_path: Path) -> None:
    """A db3 with its last page cut short opens but fails while iterating: still BagError."""
    bag = write_ours(tmp_path / 'cut', 'sqlite3')
    (f,) = bag.glob('*.db3')
    data = f.read_bytes()
    f.write_bytes(data[:-100])  # within the last 4096-byte page
    with pytest.raises(BagError, match=r"unreadable \(truncated or corrupt\?\)"):
        read_trace(bag)


def test_score_bag_cli_broken_bags(broken: dict[str, tuple[Path, str]], tmp_path: Path) -> None:
    """The executable scores the good bags, prints one line per broken one and exits 1."""
    good = write_ours(tmp_path / 'good')
    paths = [broken[c][0] for c in CASES]
    out_json = tmp_path / 'scores.json'
    proc = run_cli(good, *paths, '--json', out_json)
    assert proc.returncode == 1, proc.stderr
    assert 'Traceback' not in proc.stderr + proc.stdout
    lines = proc.stderr.splitlines()
    assert len(lines) == len(CASES), proc.stderr
    for line, case in zip(lines, CASES, strict=True):
        path, pattern = broken[case]
        assert line.startswith(f'score_bag: error: {path}: '), line
        assert re.search(pattern, line), line
    doc = json.loads(out_json.read_text())
    assert [b['bag'] for b in doc['bags']] == [str(good)]
    assert [f['bag'] for f in doc['failed']] == list(map(str, paths))
    assert str(good) in proc.stdout


def test_score_bag_cli_exit_codes(tmp_path: Path) -> None:
    """Exit 0 when all bags scored (JSON on stdout), 2 for bad arguments, never a traceback."""
    good = write_ours(tmp_path / 'good')
    proc = run_cli(good, '--json', '-')
    assert proc.returncode == 0 and proc.stderr == ''
    assert json.loads(proc.stdout)['bags'][0]['samples'] == N
    for bad in ([], [good, '--settle-band', '2'], [good, '--settle-band', 'x'], [good, '--nope']):
        proc = run_cli(*bad)
        assert proc.returncode == 2, (bad, proc.stderr)
        assert 'Traceback' not in proc.stderr and 'score_bag: error:' in proc.stderr
    proc = run_cli(good, '--namespace', '/axis9')
    assert proc.returncode == 1
    assert proc.stderr.splitlines() == [
        f"score_bag: error: {good}: bag {str(good)!r} has no episode topics in namespace "
        "'/axis9' (namespaces found: [''])"]


def test_score_bag_unwritable_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A JSON file that cannot be written is one error line and exit 1."""
    target = tmp_path / 'no' / 'such' / 'dir' / 'x.json'
    assert main([str(write_ours(tmp_path / 'good')), '--json', str(target)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f'score_bag: error: {target}: cannot write JSON')


def test_score_bag_several_axes_need_a_namespace(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """A bag of two axes is refused without --namespace and scored per namespace with it."""
    bag = tmp_path / 'two'
    trace = first_order_trace()
    writer = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    types = {'state': 'pneu_msgs/msg/ActuatorState', 'valve_command': 'pneu_msgs/msg/ValveCommand',
             'setpoint': 'pneu_msgs/msg/PositionSetpoint',
             'controller_state': 'pneu_msgs/msg/ControllerState'}
    conns = {(ns, n): writer.add_connection(f'{ns}/{n}', typ, typestore=STORE)
             for ns in ('/axis1', '/axis2') for n, typ in types.items()}
    for name, t_ns, msg in episode_messages(trace):
        for ns in ('/axis1', '/axis2'):
            writer.write(conns[ns, name], t_ns, STORE.serialize_cdr(msg, types[name]))
    writer.close()
    assert main([str(bag)]) == 1
    assert "holds several axes ['/axis1', '/axis2']" in capsys.readouterr().err
    code, doc, _ = run_main(capsys, bag, '--namespace', 'axis2')
    assert code == 0 and doc['bags'][0]['namespace'] == '/axis2'
