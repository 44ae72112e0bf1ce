"""What the ``plant_sim`` node decides, free of ROS (no ``rclpy`` import): its parameters
(:mod:`.config`), the simulated axis with its command watchdog and its one-commander rule
(:mod:`.axis`, :mod:`.watchdog`, :mod:`.commanders`), the command and measurement delays
(:mod:`.delays`), the lockstep clock (:mod:`.lockstep`) and the latency statistics
(:mod:`.latency`), the per-reset draws of the noisy-episode mode (:mod:`.episodes`), what
the node logs (:mod:`.reports`), the message fields of a published state (:mod:`.fields`) and
what each of the node's callbacks does with all of these (:mod:`.loop`). The node
(:mod:`pneu_plant_sim.node`) only translates messages, parameters and timers into calls of
:class:`~.loop.SimLoop`; the rules are those of the driver contract in the package README.
"""

from .axis import Sample, SimAxis
from .commanders import CommanderGuard
from .config import CLOCK_MODES, NODE_PARAMS, SENSOR_FIELDS, SimConfig, parameter_table
from .delays import MAX_DELAY_STEPS, DelayLine
from .episodes import EpisodeVariation, ResetDraw
from .fields import STATUS_BITS, state_fields
from .latency import LatencyReport, LatencyStats
from .lockstep import FREE_RUN_BURST, LOCKSTEP_TICK_S, Lockstep, Tick
from .loop import SimLoop
from .watchdog import CommandWatchdog

__all__ = [
    'CLOCK_MODES',
    'FREE_RUN_BURST',
    'LOCKSTEP_TICK_S',
    'MAX_DELAY_STEPS',
    'NODE_PARAMS',
    'SENSOR_FIELDS',
    'STATUS_BITS',
    'CommandWatchdog',
    'CommanderGuard',
    'DelayLine',
    'EpisodeVariation',
    'LatencyReport',
    'LatencyStats',
    'Lockstep',
    'ResetDraw',
    'Sample',
    'SimAxis',
    'SimConfig',
    'SimLoop',
    'Tick',
    'parameter_table',
    'state_fields',
]
