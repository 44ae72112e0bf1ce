"""The package's import layering: each module imports only the modules listed before it."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / 'pneu_plant_sim'
#: the layers, lowest first (package README, "Modules")
ORDER = ['errors', 'flow', 'kernel_constants', 'params', 'model', 'disturbance', 'sensor',
         'kernels', 'integrate', 'linear', 'driver.delays', 'driver.episodes', 'driver.config',
         'driver.watchdog', 'driver.commanders', 'driver.axis', 'driver.fields', 'driver.lockstep',
         'driver.latency', 'driver.preset', 'driver.reports', 'driver.loop', 'driver', 'node',
         'entry']
ROS_FREE = [m for m in ORDER if m not in ('node', 'entry')]


def _module_path(name: str) -> Path:
    path = PKG.joinpath(*name.split('.'))
    return path / '__init__.py' if path.is_dir() else path.with_suffix('.py')


def _imports(name: str) -> set[str]:
    """Package modules imported by ``name`` (relative and absolute imports), and top names."""
    tree = ast.parse(_module_path(name).read_text())
    package = name.split('.')[:-1] if not _module_path(name).name == '__init__.py' \
        else name.split('.')
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                mod = '.'.join([*base, *(node.module.split('.') if node.module else [])])
                found.add(mod)
            elif node.module:
                found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return found


def test_layout_lists_every_module():
    """ORDER names every module of the package."""
    files = {'.'.join(p.relative_to(PKG).with_suffix('').parts).removesuffix('.__init__')
             for p in PKG.rglob('*.py')}
    assert files - {'__init__'} == set(ORDER)


@pytest.mark.parametrize('name', ORDER)
def test_layout_imports_only_lower_layers(name):
    """A module imports package modules listed before it only (so there is no cycle)."""
    lower = set(ORDER[:ORDER.index(name)])
    inside = {m for m in _imports(name) if m in ORDER or m.split('.')[0] in ('', 'driver')}
    assert inside <= lower, inside - lower


@pytest.mark.parametrize('name', ROS_FREE)
def test_layout_core_never_imports_rclpy(name):
    """Everything but the node shell is free of ROS."""
    assert not {m for m in _imports(name) if m.split('.')[0] in ('rclpy', 'pneu_msgs')}
