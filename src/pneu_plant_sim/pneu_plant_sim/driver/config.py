"""Parameters of the ``plant_sim`` node and their validation (ROS-free).

:data:`NODE_PARAMS` names the node's own parameters with default, range and description;
:func:`parameter_table` adds one ``plant.<field>`` per :class:`~pneu_plant_sim.params.
PlantParams` field and one ``noise.<field>`` per :class:`~pneu_plant_sim.sensor.SensorModel`
field. :meth:`SimConfig.from_values` checks a full set of values and builds the records.

The delays ``measurement_delay_steps`` and ``command_delay_steps`` are whole control periods
(integers, :mod:`.delays`), the same ``command_delay_steps`` as the offline closed loop of the
tuner (``ca_tuner.scoring.closed_loop``). The ``episode_*`` parameters are the noisy-episode
mode (:mod:`.episodes`, :attr:`SimConfig.episodes`): a start jitter and a load step drawn at
every ``~/reset``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from ..disturbance import Disturbance
from ..errors import PlantError
from ..params import (
    FIELD_NAMES,
    FRICTION_FIELDS,
    PARAM_RANGES,
    PARAM_UNITS,
    SUPPLY_FIELDS,
    VALVE_EFFECT_FIELDS,
    PlantParams,
)
from ..sensor import SensorModel
from .delays import MAX_DELAY_STEPS
from .episodes import EpisodeVariation

__all__ = ['CLOCK_MODES', 'NODE_PARAMS', 'SENSOR_FIELDS', 'SimConfig', 'parameter_table']

#: node parameters other than the plant's: name -> (default, (min, max) or None, description)
NODE_PARAMS: dict[str, tuple[Any, tuple[float, float] | None, str]] = {
    'rate_hz': (1000.0, (1.0, 20000.0), 'control / publish rate [Hz]'),
    'clock_mode': ('realtime', None, "'realtime' (wall timer) or 'lockstep' (publishes /clock)"),
    'lockstep_timeout_s': (2.0, (1e-3, 60.0),
                           'lockstep: wall time to wait for the command of a state while a '
                           'commander is connected; past it the sim advances without it (a '
                           'fault: STATUS_UNCOMMANDED, counted, logged) [s]'),
    'watchdog_s': (0.02, (1e-4, 10.0), 'no valid command for this sim time closes the valve [s]'),
    'commander_quiet_s': (0.5, (0.0, 60.0),
                          'more than one publisher on valve_command refuses every command (0 V, '
                          'STATUS_COMMANDERS); commands are taken again after this long with at '
                          'most one [s]'),
    'initial_position': (0.0, (-0.25, 0.25), 'initial and reset position from mid-stroke [m]'),
    'disturbance_time_s': (0.0, (0.0, 1e6), 'disturbance step time, sim clock since start [s]'),
    'disturbance_force_n': (0.0, (-1e4, 1e4), 'disturbance force, opposes extension [N]'),
    'noise_seed': (0, (0, 2**31 - 1),
                   'seed of the sensor noise and (a stream of its own) of the episode draws'),
    'episode_load_force_n': (0.0, (0.0, 1e4),
                             'noisy episodes: each ~/reset draws a load step uniform in +-this, '
                             'added to the disturbance (0: none) [N]'),
    'episode_load_window_s': (0.0, (0.0, 1e6),
                              'noisy episodes: the load switches on at a time uniform in [0, '
                              'this) after the reset state (0: at the reset) [s of sim time]'),
    'episode_start_jitter_m': (0.0, (0.0, 0.05),
                               'noisy episodes: each ~/reset goes to a position uniform in '
                               'initial_position +- this (0: exactly there) [m]'),
    'measurement_delay_steps': (0, (0, MAX_DELAY_STEPS),
                                'measurement delay: the state published at period k is the one '
                                'measured at k - N (sensor, converter and bus latency; reset by '
                                '~/reset) [control periods]'),
    'command_delay_steps': (0, (0, MAX_DELAY_STEPS),
                            'command delay: a valve command taken at period k is applied over '
                            'period k + N, 0 V before (valve dead time, driver latency; as the '
                            "offline loop's command_delay_steps; reset by ~/reset) [control "
                            'periods]'),
    'reset_service': (True, None, 'offer the ~/reset service (false: none, as on a real '
                                  'driver: e.g. to run the tuner\'s reset-free episodes on the '
                                  'sim; fixed at start)'),
    'frame_id': ('axis', None, 'frame_id of the published states'),
    'latency_report_period_s': (0.0, (0.0, 3600.0),
                                'real time: log command latency (arrival - stamp of the state '
                                'it answers) p50/p99/max and unanswered ticks every this many '
                                'seconds (0: off) [s]'),
    'lockstep_max_rtf': (0.0, (0.0, 1000.0),
                         'lockstep: run at most this many times faster than real time, so '
                         'that slower subscribers (a recorder) keep up (0: as fast as the '
                         'controller answers) [-]'),
    'clock_period_s': (0.01, (0.0, 1.0),
                       'lockstep: publish /clock at most this often in sim time [s] (0: every '
                       'step); stamps stay exact, only sim-time timers and clocks get coarser'),
}
#: fields of the sensor model, each a ``noise.<field>`` parameter
SENSOR_FIELDS: tuple[str, ...] = tuple(SensorModel.__dataclass_fields__)
CLOCK_MODES = ('realtime', 'lockstep')
#: parameters that cannot change while the node runs
FIXED_PARAMS = ('clock_mode', 'rate_hz', 'reset_service')


def parameter_table() -> Iterator[tuple[str, Any, tuple[float, float] | None, str]]:
    """Every parameter of the node: ``(name, default, (min, max) or None, description)``."""
    for name, (default, rng, text) in NODE_PARAMS.items():
        yield name, default, rng, text
    nominal = PlantParams.nominal()
    for name in FIELD_NAMES:
        effect = (' (optional effect, off by default: package README, "Optional plant '
                  'effects")' if name in FRICTION_FIELDS + VALVE_EFFECT_FIELDS + SUPPLY_FIELDS
                  else '')
        yield (f'plant.{name}', float(getattr(nominal, name)), PARAM_RANGES[name],
               f'plant parameter {name} [{PARAM_UNITS[name]}]{effect}')
    for name in SENSOR_FIELDS:
        yield f'noise.{name}', 0.0, (0.0, 1e9), f'sensor model {name} (SI)'


@dataclass(frozen=True)
class SimConfig:
    """A validated parameter set of the node (SI units; see :data:`NODE_PARAMS`)."""

    rate_hz: float
    clock_mode: str
    lockstep_timeout_s: float
    watchdog_s: float
    commander_quiet_s: float
    initial_position: float
    noise_seed: int
    episode_load_force_n: float
    episode_load_window_s: float
    episode_start_jitter_m: float
    measurement_delay_steps: int
    command_delay_steps: int
    reset_service: bool
    frame_id: str
    latency_report_period_s: float
    lockstep_max_rtf: float
    clock_period_s: float
    params: PlantParams
    sensor: SensorModel
    disturbance: Disturbance

    @property
    def lockstep(self) -> bool:
        """Whether the sim is the clock (``clock_mode == 'lockstep'``)."""
        return self.clock_mode == 'lockstep'

    @property
    def episodes(self) -> EpisodeVariation:
        """The per-reset variation of the noisy-episode mode (:mod:`.episodes`; all 0: off)."""
        return EpisodeVariation(float(self.episode_load_force_n),
                                float(self.episode_load_window_s),
                                float(self.episode_start_jitter_m))

    @property
    def dt_s(self) -> float:
        """Control period [s]."""
        return 1.0 / float(self.rate_hz)

    @property
    def dt_ns(self) -> int:
        """Control period [ns]."""
        return round(self.dt_s * 1e9)

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> SimConfig:
        """Validate a full set of parameter values (every name of :func:`parameter_table`).

        Raises
        ------
        PlantError
            Naming the first offending value.
        """
        mode = values['clock_mode']
        if mode not in CLOCK_MODES:
            raise PlantError(f'clock_mode = {mode!r} must be one of {CLOCK_MODES}')
        for name, (default, rng, _) in NODE_PARAMS.items():
            value = values[name]
            if isinstance(default, bool):
                if not isinstance(value, bool):
                    raise PlantError(f'{name} = {value!r} must be true or false')
                continue
            if isinstance(default, int) and (isinstance(value, bool)
                                             or not isinstance(value, int)):
                raise PlantError(f'{name} = {value!r} must be an integer')
            if rng is not None and not (isinstance(value, (int, float))
                                        and math.isfinite(value) and rng[0] <= value <= rng[1]):
                raise PlantError(f'{name} = {value!r} is outside [{rng[0]}, {rng[1]}]')
        params = PlantParams(**{n: float(values[f'plant.{n}']) for n in FIELD_NAMES}).validate()
        if abs(values['initial_position']) > params.x_stop:
            raise PlantError(f"initial_position = {values['initial_position']!r} m lies beyond "
                             f'the end stops +-{params.x_stop} m')
        reach = abs(values['initial_position']) + values['episode_start_jitter_m']
        if reach > params.x_stop:
            raise PlantError(f"episode_start_jitter_m = {values['episode_start_jitter_m']!r} m "
                             f"around initial_position = {values['initial_position']!r} m "
                             f'reaches beyond the end stops +-{params.x_stop} m')
        sensor = SensorModel(**{n: float(values[f'noise.{n}']) for n in SENSOR_FIELDS})
        dist = Disturbance(float(values['disturbance_time_s']),
                           float(values['disturbance_force_n']))
        node = {k: values[k] for k in NODE_PARAMS if k not in ('disturbance_time_s',
                                                               'disturbance_force_n')}
        return cls(**node, params=params, sensor=sensor, disturbance=dist)

    def fixed_change(self, values: Mapping[str, Any]) -> str | None:
        """The first of ``FIXED_PARAMS`` whose value in ``values`` differs from this config's,
        or None (checked before validation: these cannot change while the node runs)."""
        for name in FIXED_PARAMS:
            if values[name] != getattr(self, name):
                return name
        return None

    def changed(self, values: Mapping[str, Any]) -> SimConfig:
        """The config of a parameter change to ``values`` (a full set) while the node runs.

        Raises
        ------
        PlantError
            A parameter of ``FIXED_PARAMS`` changes, or ``values`` are invalid (the message is
            the reason the node gives for refusing the change).
        """
        fixed = self.fixed_change(values)
        if fixed is not None:
            msg = f'{fixed} cannot change while running'
            raise PlantError(msg)
        try:
            return SimConfig.from_values(values)
        except (TypeError, ValueError) as err:
            raise PlantError(str(err)) from err
