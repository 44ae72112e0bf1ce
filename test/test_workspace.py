"""The workspace as ROS tools see it: ament index, share directories, executables, and
package.xml dependencies against what each package's modules import."""

from __future__ import annotations

import ast
import importlib
import os
import sys
from pathlib import Path
from xml.etree import ElementTree

import pytest
from ament_index_python.packages import (
    get_package_prefix,
    get_package_share_directory,
    get_packages_with_prefixes,
)

ROOT = Path(__file__).resolve().parents[1]
#: pneu_util is ROS plumbing (signal-safe lifecycle, stamps) without executables of its own
PACKAGES = ['pneu_msgs', 'pneu_util', 'pneu_plant_sim', 'it2flc_controller', 'ca_tuner',
            'pneu_bringup']
PYTHON_PACKAGES = PACKAGES[2:]
#: the packages with ROS nodes of their own (pneu_bringup only starts those of others)
NODE_PACKAGES = ['pneu_plant_sim', 'it2flc_controller', 'ca_tuner']
#: every ament_python package, whose package.xml is checked against its imports
AMENT_PYTHON_PACKAGES = PACKAGES[1:]

#: top-level import name -> the rosdep key that package.xml declares for it. ROS 2 packages are
#: keys under their own name; Python distributions under rosdep's ``python3-*`` keys
#: (``rosbags`` and python-control's ``control`` are served by pip only:
#: ``python3-rosbags-pip``, ``python3-control-pip``; so are ``dask`` and ``distributed``,
#: ``python3-dask-pip``, ``python3-distributed-pip``). The workspace's own packages
#: map to themselves (added below). An import missing here fails the test: add its key.
IMPORT_KEYS = {
    'ament_index_python': 'ament_index_python',
    'builtin_interfaces': 'builtin_interfaces',
    'control': 'python3-control-pip',
    'launch': 'launch',
    'launch_ros': 'launch_ros',
    'rcl_interfaces': 'rcl_interfaces',
    'rclpy': 'rclpy',
    'rosgraph_msgs': 'rosgraph_msgs',
    'sensor_msgs': 'sensor_msgs',
    'std_msgs': 'std_msgs',
    'std_srvs': 'std_srvs',
    'cmaes': 'python3-cmaes-pip',
    'dask': 'python3-dask-pip',
    'distributed': 'python3-distributed-pip',
    'hypothesis': 'python3-hypothesis',
    'matplotlib': 'python3-matplotlib',
    'numba': 'python3-numba',
    'numpy': 'python3-numpy',
    'optuna': 'python3-optuna-pip',
    'pytest': 'python3-pytest',
    'rosbags': 'python3-rosbags-pip',
    'scipy': 'python3-scipy',
    'tqdm': 'python3-tqdm',
    'yaml': 'python3-yaml',
    **{package: package for package in PACKAGES},
}


def declared_scripts(package: str) -> dict[str, str]:
    """console_scripts of a package's setup.py: executable name -> 'module:function'."""
    tree = ast.parse((ROOT / 'src' / package / 'setup.py').read_text())
    scripts: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values, strict=True):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    for item in value.elts:  # type: ignore[attr-defined]
                        name, target = (s.strip() for s in item.value.split('='))
                        scripts[name] = target
    return scripts


@pytest.mark.parametrize('package', PACKAGES)
def test_ament_index_finds_package(package: str) -> None:
    """Every package is registered in the ament index with its package.xml in share/."""
    assert package in get_packages_with_prefixes()
    share = Path(get_package_share_directory(package))
    assert (share / 'package.xml').is_file()
    root = ElementTree.parse(share / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == package


@pytest.mark.parametrize('package', PYTHON_PACKAGES)
def test_declared_executables_are_installed(package: str) -> None:
    """Every console script a package declares is an executable in lib/<pkg> (ros2 run's path)."""
    scripts = declared_scripts(package)
    assert scripts, f'{package} declares no executables'
    lib = Path(get_package_prefix(package)) / 'lib' / package
    for name, target in scripts.items():
        path = lib / name
        assert path.is_file() and os.access(path, os.X_OK), f'{path} missing or not executable'
        module, func = target.split(':')
        assert callable(getattr(importlib.import_module(module), func)), target


def test_documented_executable_names_kept() -> None:
    """The executable names that the READMEs give are the ones declared."""
    assert set(declared_scripts('pneu_plant_sim')) >= {'plant_sim'}
    assert set(declared_scripts('it2flc_controller')) >= {'controller'}
    assert set(declared_scripts('pneu_bringup')) >= {'sim_axis'}
    assert set(declared_scripts('ca_tuner')) >= {
        'tuner', 'tune_offline', 'score_bag', 'replay_bag', 'evaluate'}


@pytest.mark.parametrize('package', NODE_PACKAGES)
def test_package_xml_lists_real_dependencies(package: str) -> None:
    """package.xml names rclpy, pneu_msgs and pneu_util, which the nodes import."""
    root = ElementTree.parse(ROOT / 'src' / package / 'package.xml').getroot()
    deps = {e.text for e in root if e.tag.endswith('depend')}
    assert {'rclpy', 'pneu_msgs', 'pneu_util'} <= deps


def imported_names(paths: list[Path]) -> dict[str, set[str]]:
    """Top-level names of the absolute imports in ``paths`` (at any depth of the module, so
    that lazy imports count) -> the files importing them; the standard library left out."""
    found: dict[str, set[str]] = {}
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names and top != '__future__':
                    found.setdefault(top, set()).add(str(path.relative_to(ROOT)))
    return found


def package_modules(package: str) -> tuple[list[Path], list[Path]]:
    """(run-time files, test files) of a package: every ``.py`` under ``src/<package>`` except
    ``setup.py``; those under ``test/`` are test files."""
    base = ROOT / 'src' / package
    run, tests = [], []
    for path in sorted(base.rglob('*.py')):
        rel = path.relative_to(base)
        if rel == Path('setup.py'):
            continue
        (tests if rel.parts[0] == 'test' else run).append(path)
    return run, tests


def declared(package: str) -> tuple[set[str], set[str]]:
    """(run-time keys, test-only keys) of a package.xml: ``depend`` and ``exec_depend`` run,
    ``test_depend`` test."""
    root = ElementTree.parse(ROOT / 'src' / package / 'package.xml').getroot()
    run = {e.text or '' for e in root if e.tag in ('depend', 'exec_depend')}
    test = {e.text or '' for e in root if e.tag == 'test_depend'}
    return run, test


def import_keys(found: dict[str, set[str]], package: str) -> dict[str, set[str]]:
    """Rosdep keys of the imported names (the package itself left out) -> importing files;
    a name without a key in ``IMPORT_KEYS`` fails."""
    unknown = {name: files for name, files in found.items() if name not in IMPORT_KEYS}
    assert not unknown, f'imports without a rosdep key in IMPORT_KEYS: {unknown}'
    keys: dict[str, set[str]] = {}
    for name, files in found.items():
        if name != package:
            keys.setdefault(IMPORT_KEYS[name], set()).update(files)
    return keys


@pytest.mark.parametrize('package', AMENT_PYTHON_PACKAGES)
def test_package_xml_declares_every_import(package: str) -> None:
    """Each package's package.xml declares a key for every distribution its modules import
    (run-time modules and launch files: depend/exec_depend; tests: also test_depend)."""
    run_files, test_files = package_modules(package)
    run_decl, test_decl = declared(package)
    run_keys = import_keys(imported_names(run_files), package)
    test_keys = import_keys(imported_names(test_files), package)
    missing = {k: sorted(f) for k, f in run_keys.items() if k not in run_decl}
    missing.update({k: sorted(f) for k, f in test_keys.items()
                    if k not in run_decl | test_decl})
    assert not missing, f'{package}/package.xml does not declare: {missing}'


@pytest.mark.parametrize('package', AMENT_PYTHON_PACKAGES)
def test_package_xml_declares_nothing_unused(package: str) -> None:
    """Every run dependency of a package.xml is imported by its run-time modules, every test
    dependency by its tests (transitive needs come through the package that imports them)."""
    run_files, test_files = package_modules(package)
    run_decl, test_decl = declared(package)
    run_keys = set(import_keys(imported_names(run_files), package))
    test_keys = set(import_keys(imported_names(test_files), package))
    assert run_decl <= run_keys, f'declared, never imported: {sorted(run_decl - run_keys)}'
    assert test_decl <= test_keys, f'declared for tests, never imported there: ' \
                                   f'{sorted(test_decl - test_keys)}'


@pytest.mark.parametrize('package', PACKAGES)
def test_license_is_apache_everywhere(package: str) -> None:
    """The root LICENSE is Apache-2.0, and so are each package.xml and setup.py (STYLE 16)."""
    assert 'Apache License' in (ROOT / 'LICENSE').read_text()
    root = ElementTree.parse(ROOT / 'src' / package / 'package.xml').getroot()
    assert [e.text for e in root.iter('license')] == ['Apache-2.0']
    setup_py = ROOT / 'src' / package / 'setup.py'
    if setup_py.exists():
        licenses = [kw.value.value for node in ast.walk(ast.parse(setup_py.read_text()))
                    if isinstance(node, ast.Call) for kw in node.keywords
                    if kw.arg == 'license' and isinstance(kw.value, ast.Constant)]
        assert licenses == ['Apache-2.0']
