"""The ``pneu_msgs/ActuatorState`` form of a published :class:`~.axis.Sample` (ROS-free).

:func:`state_fields` gives the values of the message's fields (all but the header) and
:data:`STATUS_BITS` the bit of each status flag in ``ActuatorState.status`` (the values of the
message's ``STATUS_*`` constants); the node copies them into its message. SI units: positions
[m], velocities [m/s], pressures [Pa abs], force [N].
"""

from __future__ import annotations

from typing import Any

from ..model import P1, P2, XV, V, X
from .axis import Sample

__all__ = ['STATUS_BITS', 'state_fields', 'status_word']

#: :class:`~.axis.Sample` flag -> its ``ActuatorState.status`` bit (``STATUS_WATCHDOG``,
#: ``STATUS_COMMAND_REFUSED``, ``STATUS_END_STOP``, ``STATUS_RESET``, ``STATUS_UNCOMMANDED``,
#: ``STATUS_COMMANDERS``)
STATUS_BITS = {'watchdog': 1, 'refused': 2, 'end_stop': 4, 'reset': 8, 'uncommanded': 16,
               'commanders': 32}


def status_word(sample: Sample) -> int:
    """``ActuatorState.status`` of ``sample``: the sum of the bits of its set flags."""
    return sum(bit for flag, bit in STATUS_BITS.items() if getattr(sample, flag))


def state_fields(sample: Sample) -> dict[str, Any]:
    """``ActuatorState`` field values of ``sample`` (every field but ``header``): the measured
    state as floats [SI], the supply pressure [Pa abs], the disturbance force [N], the status
    word and the sequence number."""
    s = sample.state
    return {'position': float(s[X]), 'velocity': float(s[V]),
            'pressure_1': float(s[P1]), 'pressure_2': float(s[P2]),
            'spool_position': float(s[XV]), 'supply_pressure': sample.supply_pressure,
            'disturbance_force': sample.disturbance_force, 'status': status_word(sample),
            'sequence': sample.sequence}
