"""Lint of the whole tree: ruff (STYLE 4: line length 99; pycodestyle, pyflakes, isort,
pyupgrade, bugbear and numpydoc docstring rules, see ruff.toml), mypy (STYLE 4: strict on the
cores, settings in mypy.ini) and a repository that stands alone (STYLE 16: no reference outside
the clone)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing() -> None:
    """`ruff check` (settings in ruff.toml) reports no problem in src, test, bench, scripts."""
    out = subprocess.run([sys.executable, '-m', 'ruff', 'check', 'src', 'test', 'bench',
                          'scripts'], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_mypy_finds_nothing() -> None:
    """`mypy` (settings in mypy.ini: the packages' source trees, strict on the cores, mypy's
    default level on the ROS shells and command lines) reports no error."""
    out = subprocess.run([sys.executable, '-m', 'mypy', '--config-file', 'mypy.ini'], cwd=ROOT,
                         capture_output=True, text=True)
    report = out.stdout + out.stderr
    assert out.returncode == 0, report
    checked = re.search(r'Success: no issues found in (\d+) source files', out.stdout)
    assert checked and int(checked.group(1)) >= 50, 'mypy checked too few files:\n' + report


#: what a file of a self-contained repository never says: a path into a sibling folder or into
#: one machine's work tree, or a tracker's issue number (written so as not to match itself)
OUTSIDE_REFERENCES = {
    'a sibling folder of the clone': re.compile(r'\.\./s[h]ared'),
    "one machine's work tree": re.compile(r'/w[o]rk/'),
    'an issue number': re.compile(r'\bi[s]sues?\s*(?:#|no\.?\s*)?\d+', re.IGNORECASE),
}


def repository_files() -> list[Path]:
    """The files git tracks, plus new ones not ignored (the tree as it would be committed)."""
    out = subprocess.run(['git', 'ls-files', '--cached', '--others', '--exclude-standard', '-z'],
                         cwd=ROOT, capture_output=True, text=True, check=True)
    return [ROOT / name for name in out.stdout.split('\0') if name and (ROOT / name).is_file()]


def test_no_reference_outside_the_repository() -> None:
    """No file refers to a folder beside the clone, a machine's paths or an issue number; the
    documentation lives in doc/ and the READMEs."""
    files = repository_files()
    assert any(path.name == 'README.md' for path in files), 'git ls-files found no README'
    hits = []
    for path in files:
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        for number, line in enumerate(text.splitlines(), 1):
            for what, pattern in OUTSIDE_REFERENCES.items():
                if pattern.search(line):
                    hits.append(f'{path.relative_to(ROOT)}:{number}: {what}: {line.strip()}')
    assert not hits, 'references outside the repository:\n' + '\n'.join(hits)


def test_documentation_cites_existing_paths() -> None:
    """Every repository path that doc/ and the top-level README cite in backquotes exists."""
    pages = [ROOT / 'README.md', *sorted((ROOT / 'doc').glob('*.md'))]
    cited = re.compile(r'`((?:src|test|bench|scripts|requirements|doc)/[\w./-]*)`')
    missing = []
    for page in pages:
        for path in cited.findall(page.read_text()):
            if '<' not in path and not (ROOT / path).exists():
                missing.append(f'{page.relative_to(ROOT)}: {path}')
    assert not missing, 'cited paths that do not exist:\n' + '\n'.join(missing)
