"""pneu_util.early: a signal during the imports, the hand-over, the exit of a finished program."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from pneu_util import early
from pneu_util.lifecycle import ShutdownSignals


def _program(tmp: Path, import_s: float, body: str, *, buffered: bool = False
             ) -> subprocess.Popen[str]:
    """A program started like the console entry points: ``run_main('slowmod')``, where the
    import of ``slowmod`` takes ``import_s`` [s] and its ``main`` is ``body`` (``buffered``:
    its standard streams block-buffered whatever the environment says)."""
    (tmp / 'slowmod.py').write_text(textwrap.dedent(f'''
        import time
        time.sleep({import_s})

        def main():
        ''') + textwrap.indent(textwrap.dedent(body), '    '))
    code = 'from pneu_util.early import run_main\nrun_main("slowmod")\n'
    env = {k: v for k, v in os.environ.items() if not (buffered and k == 'PYTHONUNBUFFERED')}
    return subprocess.Popen([sys.executable, '-c', code], cwd=tmp, text=True,
                            env={**env, 'PYTHONPATH': f'{tmp}:{env["PYTHONPATH"]}'
                                 if env.get('PYTHONPATH') else str(tmp)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_signal_during_the_imports_exits_zero_without_traceback(tmp_path: Path) -> None:
    """SIGINT while the program's module is still importing: exit 0, one line, no main."""
    proc = _program(tmp_path, 5.0, 'print("main ran")\nreturn 0\n')
    deadline = time.monotonic() + 30.0
    while not early.has_handlers(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.001)
    os.kill(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=30.0)
    assert proc.returncode == 0, err
    assert 'Traceback' not in err and 'during start-up' in err
    assert 'main ran' not in out


def test_finished_program_exits_with_its_code_and_flushed_output(tmp_path: Path) -> None:
    """Main's code is the exit code; atexit functions ran; buffered output is not lost."""
    body = '''
        import atexit, sys
        atexit.register(lambda: print("atexit ran"))
        sys.stdout.write("buffered, no newline")
        return 3
        '''
    proc = _program(tmp_path, 0.0, body)
    out, err = proc.communicate(timeout=30.0)
    assert proc.returncode == 3, err
    assert 'buffered, no newline' in out and 'atexit ran' in out


def test_exception_in_main_propagates(tmp_path: Path) -> None:
    """A failure in main is not swallowed by the fast exit: traceback and exit code 1."""
    proc = _program(tmp_path, 0.0, 'raise RuntimeError("boom")\n')
    _, err = proc.communicate(timeout=30.0)
    assert proc.returncode == 1 and 'RuntimeError: boom' in err


def test_shutdown_signals_adopt_a_recorded_signal() -> None:
    """A signal recorded before the program's own handlers counts as received by them."""
    before = {s: signal.getsignal(s) for s in early.SIGNALS}
    try:
        early.install()
        os.kill(os.getpid(), signal.SIGTERM)
        stop = ShutdownSignals()
        try:
            assert stop.requested and stop.received == signal.SIGTERM
            assert early.take_pending() is None  # handed over once
        finally:
            stop.restore()
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)


def test_lazy_exports_import_on_first_use() -> None:
    """A lazily re-exported name resolves to the module's object; unknown names fail."""
    import pytest

    from pneu_util.lazy import lazy_exports

    getattr_, dir_ = lazy_exports('pneu_util', {'stamp_ns': '.stamps', 'dedent': 'textwrap'})
    from pneu_util.stamps import stamp_ns

    assert getattr_('stamp_ns') is stamp_ns and getattr_('dedent') is textwrap.dedent
    assert dir_() == ['dedent', 'stamp_ns']
    with pytest.raises(AttributeError, match="'pneu_util' has no attribute 'nope'"):
        getattr_('nope')


def test_entry_modules_import_no_core() -> None:
    """Importing a console entry module imports neither numpy nor rclpy (pneu_util.early)."""
    code = ('import sys, pneu_plant_sim.entry, it2flc_controller.entry, ca_tuner.entry, '
            'pneu_bringup.entry\nprint(sorted({"numpy", "rclpy"} & set(sys.modules)))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == '[]'


def test_exit_now_bounds_the_exit_functions(tmp_path: Path) -> None:
    """An atexit function that blocks for 30 s: the process still ends with the program's code
    about EXIT_FUNCS_BOUND_S later, with what was printed before; one that returns runs."""
    body = '''
        import atexit, sys, time
        atexit.register(time.sleep, 30.0)
        atexit.register(print, 'exit function ran')  # the last registered runs first
        print('main done')
        return 4
        '''
    t0 = time.monotonic()
    proc = _program(tmp_path, 0.0, body, buffered=True)
    out, err = proc.communicate(timeout=30.0)
    wall = time.monotonic() - t0
    assert (proc.returncode, out, err) == (4, 'main done\nexit function ran\n', '')
    assert early.EXIT_FUNCS_BOUND_S <= wall < 20.0
