"""The workspace as ROS tools see it: ament index, share directories, executables."""

from __future__ import annotations

import ast
import importlib
import os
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
PACKAGES = ['pneu_msgs', 'pneu_util', 'pneu_plant_sim', 'it2flc_controller', 'ca_tuner']
PYTHON_PACKAGES = PACKAGES[2:]


def declared_scripts(package: str) -> dict[str, str]:
    """console_scripts of a package's setup.py: executable name -> 'module:function'."""
    tree = ast.parse((ROOT / 'src' / package / 'setup.py').read_text())
    scripts: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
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


def test_issue_executable_names_kept() -> None:
    """The executable names that the issues give are the ones declared."""
    assert set(declared_scripts('pneu_plant_sim')) >= {'plant_sim'}
    assert set(declared_scripts('it2flc_controller')) >= {'controller'}
    assert set(declared_scripts('ca_tuner')) >= {
        'tuner', 'tune_offline', 'score_bag', 'replay_bag', 'evaluate'}


@pytest.mark.parametrize('package', PYTHON_PACKAGES)
def test_package_xml_lists_real_dependencies(package: str) -> None:
    """package.xml names rclpy, pneu_msgs and pneu_util, which the nodes import."""
    root = ElementTree.parse(ROOT / 'src' / package / 'package.xml').getroot()
    deps = {e.text for e in root if e.tag.endswith('depend')}
    assert {'rclpy', 'pneu_msgs', 'pneu_util'} <= deps


@pytest.mark.parametrize('package', PYTHON_PACKAGES)
def test_core_modules_do_not_import_rclpy(package: str) -> None:
    """Only node shells import rclpy: the cores stay usable without ROS (STYLE 1)."""
    offenders = []
    for path in (ROOT / 'src' / package / package).glob('*.py'):
        if path.stem.endswith('node') or path.stem in {'bringup', 'ros_params'}:
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            if any(n == 'rclpy' or n.startswith('rclpy.') for n in names):
                offenders.append(path.name)
    assert not offenders, f'core modules importing rclpy: {offenders}'
