"""Lint of the whole tree with ruff (STYLE 4: line length 99, pyflakes and pycodestyle rules)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing() -> None:
    """`ruff check` (settings in ruff.toml) reports no problem in src, test, bench, scripts."""
    out = subprocess.run([sys.executable, '-m', 'ruff', 'check', 'src', 'test', 'bench',
                          'scripts'], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
