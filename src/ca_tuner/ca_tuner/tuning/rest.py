"""When an axis without a reset service is at rest: :class:`RestCriterion`, :class:`RestWatch`.

A real driver has no ``plant_sim/reset``: between two episodes the axis returns to the start
position under the incumbent's gains, and the next episode starts only once the axis has been
still there for a while. "Still" is judged on the measured states and their stamps (the sim's
time in lockstep, the driver's clock on a rig): within ``band_m`` of the start and slower than
``speed_m_s``, without a break, for ``time_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ca_tuner.errors import TunerError

__all__ = ['RestCriterion', 'RestWatch']


@dataclass(frozen=True)
class RestCriterion:
    """How still is still.

    Attributes
    ----------
    band_m : float
        Largest distance [m] from the target position.
    speed_m_s : float
        Largest speed [m/s].
    time_s : float
        How long [s, state stamps] both must hold without a break.
    """

    band_m: float = 5.0e-4
    speed_m_s: float = 2.0e-3
    time_s: float = 0.2

    def __post_init__(self) -> None:
        for name in ('band_m', 'speed_m_s', 'time_s'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0.0:
                msg = f'RestCriterion.{name}={value!r} must be a finite number > 0'
                raise TunerError(msg)


class RestWatch:
    """Feed states; :attr:`still` once the axis has rested at ``target_m`` long enough.

    A state outside the band or too fast (or a non-finite one) restarts the clock; so does a
    stamp that goes back (a reset of the clock).
    """

    def __init__(self, target_m: float, criterion: RestCriterion) -> None:
        self.target_m = float(target_m)
        self.criterion = criterion
        self._since_ns: int | None = None
        self._last_ns: int | None = None
        self.still = False

    @property
    def rested_s(self) -> float:
        """How long [s] the axis has been still so far (0 if it is not)."""
        if self._since_ns is None or self._last_ns is None:
            return 0.0
        return (self._last_ns - self._since_ns) * 1e-9

    def on_state(self, position_m: float, velocity_m_s: float, stamp_ns: int) -> bool:
        """Take one measured state; whether the axis is still long enough now."""
        c = self.criterion
        inside = (math.isfinite(position_m) and math.isfinite(velocity_m_s)
                  and abs(position_m - self.target_m) <= c.band_m
                  and abs(velocity_m_s) <= c.speed_m_s)
        if not inside or (self._last_ns is not None and stamp_ns < self._last_ns):
            self._since_ns = stamp_ns if inside else None
        elif self._since_ns is None:
            self._since_ns = stamp_ns
        self._last_ns = stamp_ns
        self.still = self._since_ns is not None and self.rested_s >= c.time_s - 1e-12
        return self.still
