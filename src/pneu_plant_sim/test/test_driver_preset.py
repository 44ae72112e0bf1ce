"""Tests of the preset loader (``driver/preset.py``): shipped presets, bad files named."""

from pathlib import Path

import pytest

from pneu_plant_sim.driver.config import SimConfig, parameter_table
from pneu_plant_sim.driver.preset import load_preset, preset_path, preset_values
from pneu_plant_sim.errors import PlantError
from pneu_plant_sim.params import PlantParams

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def test_shipped_preset_is_found_by_name_and_loads_as_the_node_would() -> None:
    """By name (with or without .yaml) and by path; every value the file sets is taken, every
    other parameter keeps the node's default."""
    path = preset_path('realistic_32mm')
    assert path.name == 'realistic_32mm.yaml' and path == preset_path('realistic_32mm.yaml')
    cfg = load_preset('realistic_32mm')
    given = preset_values(CONFIG / 'realistic_32mm.yaml')
    assert given['plant.Fc'] == cfg.params.Fc > 0.0
    assert cfg.sensor.noise_pressure == given['noise.noise_pressure'] > 0.0
    assert cfg.params.M == PlantParams.nominal().M  # not in the file: the default
    defaults = {n: d for n, d, *_ in parameter_table()}
    assert cfg.rate_hz == defaults['rate_hz']
    assert load_preset(CONFIG / 'realistic_32mm.yaml') == cfg
    assert isinstance(cfg, SimConfig)


def test_unknown_preset_lists_the_shipped_ones() -> None:
    with pytest.raises(PlantError, match=r"no plant preset 'nope'.*realistic_32mm"):
        preset_path('nope')


@pytest.mark.parametrize(('text', 'match'), [
    ('controller:\n  ros__parameters:\n    kp: 1.0\n', 'not a plant_sim parameter file'),
    ('plant_sim:\n  ros__parameters:\n    plant:\n      Fx: 1.0\n',
     "'plant.Fx' is not a plant_sim parameter"),
    ('plant_sim:\n  ros__parameters:\n    plant:\n      Fc: 18\n',
     r'plant.Fc = 18 must be a float'),
    ('plant_sim:\n  ros__parameters:\n    plant:\n      Fc: -1.0\n', 'Fc'),
    ('plant_sim: [\n', 'cannot read the preset'),
])
def test_bad_preset_file_is_refused_naming_file_and_value(tmp_path: Path, text: str,
                                                          match: str) -> None:
    f = tmp_path / 'bad.yaml'
    f.write_text(text)
    with pytest.raises(PlantError, match=match) as err:
        load_preset(f)
    assert str(f) in str(err.value)


def test_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(PlantError, match='cannot read the preset'):
        preset_values(tmp_path / 'missing.yaml')
