"""Delays of whole control periods (ROS-free): the measurement delay and the command delay.

A :class:`DelayLine` of ``N`` periods gives back, for each value pushed, the value pushed ``N``
pushes before. The axis (:class:`~.axis.SimAxis`) keeps two:

* the **command delay** (``command_delay_steps``): the valve command decided at period ``k``
  (after the watchdog and one-commander rules) is applied over period ``k + N``; the line
  starts and restarts (reset) full of 0 V, a closed valve. This is the transport delay of the
  offline closed loop's ``command_delay_steps`` (``ca_tuner.scoring.closed_loop``): the
  command computed from the state at ``t_k`` is held over ``[t_{k+N}, t_{k+N+1})``.
* the **measurement delay** (``measurement_delay_steps``): the state published at period
  ``k`` is the one measured at ``k - N`` (noise and quantization applied when it was
  measured). The line starts and restarts (reset) empty: until ``N`` states have been
  measured it gives back the oldest one, so a reset never publishes a state from before it.
"""

from __future__ import annotations

from collections import deque
from typing import Generic, TypeVar

from ..errors import PlantError

__all__ = ['MAX_DELAY_STEPS', 'DelayLine', 'check_delay_steps']

#: Largest delay of either line [periods] (50 ms at the default 1 ms period).
MAX_DELAY_STEPS = 50

T = TypeVar('T')


def check_delay_steps(name: str, steps: object) -> int:
    """``steps`` as a delay [periods]: an integer in ``[0, MAX_DELAY_STEPS]``.

    Raises
    ------
    PlantError
        Naming ``name`` and the value.
    """
    if isinstance(steps, bool) or not isinstance(steps, int) \
            or not 0 <= steps <= MAX_DELAY_STEPS:
        raise PlantError(f'{name} = {steps!r} must be an integer in [0, {MAX_DELAY_STEPS}] '
                         '[control periods]')
    return steps


class DelayLine(Generic[T]):
    """A first-in first-out line of ``steps`` control periods.

    Parameters
    ----------
    steps : int
        Delay [periods], in ``[0, MAX_DELAY_STEPS]`` (0: every value comes back at once).
    fill : optional
        Value the line holds at the start and after :meth:`clear` (``steps`` copies); None:
        the line starts empty and gives back its oldest value until it is full.

    Examples
    --------
    >>> line = DelayLine(2, fill=0.0)
    >>> [line.push(u) for u in (1.0, 2.0, 3.0)]
    [0.0, 0.0, 1.0]
    >>> meas = DelayLine(2)
    >>> [meas.push(x) for x in ('a', 'b', 'c', 'd')]
    ['a', 'a', 'a', 'b']
    """

    def __init__(self, steps: int, fill: T | None = None) -> None:
        self._steps = check_delay_steps('steps', steps)
        self._fill = fill
        self._line: deque[T] = deque(maxlen=self._steps + 1)
        self.clear()

    @property
    def steps(self) -> int:
        """Delay [periods]."""
        return self._steps

    def clear(self) -> None:
        """Back to the start: ``steps`` copies of ``fill``, or empty."""
        self._line.clear()
        if self._fill is not None:
            self._line.extend([self._fill] * self._steps)

    def push(self, value: T) -> T:
        """Put in this period's value; give back the one of ``steps`` periods before."""
        self._line.append(value)
        return self._line[0]

    def resize(self, steps: int) -> None:
        """A new delay from the next push, keeping the values in the line.

        A shorter line drops its oldest values; a longer one repeats its oldest value (or
        ``fill`` when empty) until the new length has passed, so a change never gives back a
        value newer than one already given back.
        """
        steps = check_delay_steps('steps', steps)
        items = list(self._line)
        if steps > self._steps and items:
            items = [items[0]] * (steps - self._steps) + items
        elif steps > self._steps and self._fill is not None:
            items = [self._fill] * (steps - self._steps)
        self._steps = steps
        self._line = deque(items, maxlen=steps + 1)
