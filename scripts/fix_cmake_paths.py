"""Repair the build machine's include paths that the ROS 2 Jazzy wheels export in CMake files.

The wheels' ``share/*/cmake/*.cmake`` files name ``/opt/python/cp311-cp311/include/python3.11``
and that interpreter's numpy include directory; CMake refuses to generate while those paths do
not exist. This rewrites them, inside the venv only, to the running interpreter's paths.
Idempotent: files without the builder's paths are left untouched.

Usage: python fix_cmake_paths.py VENV
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy

BUILDER = re.compile(
    r'/opt/python/cp3\d+-cp3\d+/(?:lib/python3\.\d+/site-packages/numpy/_core/include'
    r'|lib/python3\.\d+/site-packages/numpy/core/include|include/python3\.\d+)'
)


def _replacement(match: re.Match[str]) -> str:
    text = match.group(0)
    if 'numpy' in text:
        return numpy.get_include()
    return sysconfig.get_paths()['include']


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    share = Path(argv[1]) / 'share'
    if not share.is_dir():
        print(f'fix_cmake_paths: no share directory in {argv[1]!r}', file=sys.stderr)
        return 1
    changed = 0
    for path in share.glob('*/cmake/*.cmake'):
        text = path.read_text(encoding='utf-8', errors='surrogateescape')
        new = BUILDER.sub(_replacement, text)
        if new != text:
            path.write_text(new, encoding='utf-8', errors='surrogateescape')
            changed += 1
    if changed:
        print(f'[setup] repaired include paths in {changed} CMake files under {share}',
              file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
