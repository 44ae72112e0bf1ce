"""Layering of the Python packages: only the ROS layer imports ``rclpy`` (STYLE 1).

Every module of every package under ``src/`` is parsed, at any depth of its subpackages; the
only modules allowed to import ``rclpy`` are the ROS layer: ``ca_tuner/ros/``, the node modules
of the other packages and ``pneu_util.lifecycle`` (the signal-safe ROS start-up and shutdown).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: modules (paths relative to src/) and folders that form the ROS layer
ROS_LAYER_FILES = {
    'pneu_plant_sim/pneu_plant_sim/node.py',
    'it2flc_controller/it2flc_controller/node.py',
    'pneu_util/pneu_util/lifecycle.py',
}
ROS_LAYER_DIRS = ('ca_tuner/ca_tuner/ros/',)


def package_modules() -> list[Path]:
    """Every ``.py`` file of every Python package under src/ (``src/<pkg>/<pkg>/**``)."""
    modules: list[Path] = []
    for pkg_dir in sorted((ROOT / 'src').iterdir()):
        code = pkg_dir / pkg_dir.name
        if (code / '__init__.py').is_file():
            modules += sorted(code.rglob('*.py'))
    return modules


def imports_rclpy(path: Path) -> bool:
    """Whether the module imports ``rclpy`` or a submodule of it anywhere (also in functions)."""
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        else:
            continue
        if any(n == 'rclpy' or n.startswith('rclpy.') for n in names):
            return True
    return False


def in_ros_layer(path: Path) -> bool:
    """Whether ``path`` belongs to the ROS layer (exempt from the rule)."""
    rel = path.relative_to(ROOT / 'src').as_posix()
    return rel in ROS_LAYER_FILES or rel.startswith(ROS_LAYER_DIRS)


def test_layers_only_ros_layer_imports_rclpy() -> None:
    """No module outside the ROS layer imports rclpy, in any subpackage of any package."""
    modules = package_modules()
    cores = [p for p in modules if not in_ros_layer(p)]
    assert len(cores) > 0, 'no core module found under src/*/*/: the check would pass vacuously'
    subpackage_modules = [p for p in cores if len(p.relative_to(ROOT / 'src').parts) > 3]
    assert subpackage_modules, 'no module in a subpackage found: the walk is not recursive'
    offenders = [p.relative_to(ROOT).as_posix() for p in cores if imports_rclpy(p)]
    assert not offenders, f'core modules importing rclpy: {offenders}'


def test_layers_ros_layer_exists() -> None:
    """Every exempt module and folder exists, so the exemptions cannot hide a renamed core."""
    for rel in ROS_LAYER_FILES:
        assert (ROOT / 'src' / rel).is_file(), rel
    for rel in ROS_LAYER_DIRS:
        assert (ROOT / 'src' / rel).is_dir(), rel


def _lazy_init_tables(path: Path) -> tuple[dict[str, str], dict[str, str], set[str]] | None:
    """``(_EXPORTS, the TYPE_CHECKING imports as name -> module, __all__)`` of a package
    ``__init__`` that re-exports lazily, None for one that does not."""
    tree = ast.parse(path.read_text(encoding='utf-8'))
    exports: dict[str, str] | None = None
    typed: dict[str, str] = {}
    public: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name):
            name = node.targets[0].id
            if name == '_EXPORTS':
                exports = ast.literal_eval(node.value)
            elif name == '__all__':
                public = set(ast.literal_eval(node.value))
        elif (isinstance(node, ast.If) and isinstance(node.test, ast.Name)
              and node.test.id == 'TYPE_CHECKING'):
            for imp in node.body:
                assert isinstance(imp, ast.ImportFrom) and imp.module, ast.dump(imp)
                typed.update({a.asname or a.name: imp.module for a in imp.names})
    return None if exports is None else (exports, typed, public)


def test_lazy_reexports_agree() -> None:
    """In every lazily re-exporting ``__init__``, ``_EXPORTS``, the ``TYPE_CHECKING`` imports
    (what type checkers see) and ``__all__`` name the same things from the same modules."""
    checked = 0
    for init in sorted((ROOT / 'src').glob('*/*/**/__init__.py')):
        tables = _lazy_init_tables(init)
        if tables is None:
            continue
        exports, typed, public = tables
        where = init.relative_to(ROOT).as_posix()
        package = '.'.join(init.parent.relative_to(init.parents[len(
            init.relative_to(ROOT / 'src').parts) - 2]).parts)
        absolute = {n: (package + m if m.startswith('.') else m) for n, m in exports.items()}
        assert absolute == typed, f'{where}: _EXPORTS and the TYPE_CHECKING imports differ'
        assert set(exports) == public, f'{where}: _EXPORTS and __all__ differ'
        checked += 1
    assert checked >= 5, f'only {checked} lazily re-exporting package(s) found'
