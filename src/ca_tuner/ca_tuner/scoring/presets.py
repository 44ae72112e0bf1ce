"""The controller parameter files made for plant presets, for offline scoring.

A *plant preset* is a ROS 2 parameter file of the ``plant_sim`` node
(``src/pneu_plant_sim/config/*.yaml``, e.g. ``realistic_32mm.yaml``: the Table 1 axis with
friction, valve overlap, leakage and sensor noise), read without ROS by
:func:`pneu_plant_sim.driver.preset.load_preset` into the node's validated ``SimConfig``.

A *controller parameter file* is one of the ``controller`` node (top-level key ``controller``,
``/<ns>/controller`` or ``/**``; :func:`is_controller_params_file`). A controller file made for a
preset is named ``<preset>_<type>.yaml`` (e.g. ``realistic_32mm_it2.yaml``); :func:`preset_for`
finds its preset by that name.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ca_tuner.errors import TunerError

__all__ = ['is_controller_params_file', 'preset_for', 'read_param_file']

#: Top-level keys (node names) of a parameter file that address the controller node.
_CONTROLLER_KEYS = ('controller', '/**')


def read_param_file(path: str | Path) -> dict[str, Any]:
    """The mapping a ROS 2 parameter file holds (TunerError naming the file otherwise)."""
    import yaml

    try:
        data = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as err:
        msg = f'cannot read parameter file {str(path)!r}: {err}'
        raise TunerError(msg) from err
    if not isinstance(data, dict):
        msg = f'parameter file {str(path)!r} does not hold a mapping'
        raise TunerError(msg)
    return data


def is_controller_params_file(path: str | Path) -> bool:
    """Whether ``path`` is a parameter file of the ``controller`` node: a single top-level
    key ``controller``, ``/<ns>/controller`` or ``/**`` holding ``ros__parameters``."""
    data = read_param_file(path)
    if len(data) != 1:
        return False
    key, entry = next(iter(data.items()))
    node = str(key).rsplit('/', 1)[-1] if str(key) != '/**' else '/**'
    return node in _CONTROLLER_KEYS and isinstance(entry, Mapping) \
        and isinstance(entry.get('ros__parameters'), Mapping)


def preset_for(controller_file: str | Path, preset_dir: str | Path) -> Path | None:
    """The plant preset a controller file is made for, by name: ``<preset>_<type>.yaml``
    belongs to ``preset_dir/<preset>.yaml`` if that file exists; else None (a file for the
    paper's plant, ``PlantParams.nominal()``)."""
    stem = Path(controller_file).stem
    head, sep, _ = stem.rpartition('_')
    if not sep:
        return None
    candidate = Path(preset_dir) / f'{head}.yaml'
    return candidate if candidate.is_file() else None
