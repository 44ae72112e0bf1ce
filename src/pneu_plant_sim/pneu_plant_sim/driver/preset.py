"""Plant presets: ``plant_sim`` parameter files read into a :class:`SimConfig` without ROS.

A preset is a ROS 2 parameter file for the ``plant_sim`` node (``plant_sim: ros__parameters:``,
nested keys such as ``plant: {Fc: 18.0}`` for the parameter ``plant.Fc``), shipped in the
package's ``config/`` folder (installed to ``share/pneu_plant_sim/config``) and loaded by the
node with ``--ros-args --params-file``. :func:`load_preset` reads the same file into the
validated :class:`~pneu_plant_sim.driver.config.SimConfig` the node would build from it (every
parameter the file does not set keeps the node's default), so that offline tools (the closed
loop, the move benchmark, the tuner) run the very plant the node runs. :func:`preset_path`
finds a shipped preset by name.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import yaml

from ..errors import PlantError
from .config import SimConfig, parameter_table

__all__ = ['NODE_NAME', 'load_preset', 'preset_path', 'preset_values']

#: node name under which a preset file holds its parameters
NODE_NAME = 'plant_sim'


def _flatten(tree: Mapping[str, Any], prefix: str = '') -> Iterator[tuple[str, Any]]:
    for key, value in tree.items():
        if isinstance(value, Mapping):
            yield from _flatten(value, f'{prefix}{key}.')
        else:
            yield f'{prefix}{key}', value


def preset_path(name: str) -> Path:
    """Path of the shipped preset ``name`` (``'realistic_32mm'`` or ``'realistic_32mm.yaml'``).

    Looks in the installed share folder (``ament_index``), then beside the package sources.

    Raises
    ------
    PlantError
        No such preset (the message lists the shipped ones).
    """
    file = name if name.endswith('.yaml') else f'{name}.yaml'
    folders: list[Path] = []
    try:
        from ament_index_python.packages import (  # noqa: PLC0415 - optional at import time
            PackageNotFoundError,
            get_package_share_directory,
        )
        try:
            folders.append(Path(get_package_share_directory('pneu_plant_sim')) / 'config')
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    folders.append(Path(__file__).resolve().parents[2] / 'config')
    for folder in folders:
        if (folder / file).is_file():
            return folder / file
    shipped = sorted({p.stem for f in folders if f.is_dir() for p in f.glob('*.yaml')})
    raise PlantError(f'no plant preset {name!r}; shipped presets: {shipped}')


def preset_values(path: Path | str) -> dict[str, Any]:
    """The parameter values a preset file sets, flattened (``{'plant.Fc': 18.0, ...}``).

    Raises
    ------
    PlantError
        The file is missing or unreadable, is not a ``plant_sim`` parameter file, or names a
        parameter the node does not have (naming the file and the parameter).
    """
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise PlantError(f'{path}: cannot read the preset: {err}') from err
    params = doc.get(NODE_NAME, {}).get('ros__parameters') if isinstance(doc, dict) else None
    if not isinstance(params, Mapping):
        raise PlantError(f'{path}: not a {NODE_NAME} parameter file (expected '
                         f'"{NODE_NAME}: ros__parameters: ...")')
    values = dict(_flatten(params))
    known = {name for name, *_ in parameter_table()}
    unknown = sorted(set(values) - known)
    if unknown:
        raise PlantError(f'{path}: {unknown[0]!r} is not a {NODE_NAME} parameter')
    return values


def load_preset(name_or_path: Path | str) -> SimConfig:
    """The :class:`SimConfig` of a preset: a shipped name or a parameter file's path.

    Raises
    ------
    PlantError
        As :func:`preset_path` and :func:`preset_values`, or a value the node would refuse
        (also a value of another type than the parameter's, e.g. ``1`` for a double, as ROS
        refuses it).
    """
    text = str(name_or_path)
    path = Path(text) if ('/' in text or Path(text).is_file()) else preset_path(text)
    values = {name: default for name, default, *_ in parameter_table()}
    given = preset_values(path)
    for name, value in given.items():
        default = values[name]
        if type(value) is not type(default):  # the node refuses a type change too
            raise PlantError(f'{path}: {name} = {value!r} must be a '
                             f'{type(default).__name__} like its default {default!r}')
        values[name] = value
    try:
        return SimConfig.from_values(values)
    except PlantError as err:
        raise PlantError(f'{path}: {err}') from err
