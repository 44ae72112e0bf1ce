"""Search space records shared by the tuners: decision variables and their box bounds.

A :class:`SearchSpace` is an ordered tuple of :class:`Variable` records. Optimizers work on the
*internal* coordinates of the space: the value itself for a linear variable and ``log10`` of the
value for a ``log=True`` variable (which must then have ``lower > 0``). Candidates handed to cost
functions are always in *external* (physical) coordinates.

Examples
--------
>>> space = default_it2flc_space()
>>> space.names
('Kp', 'Kd', 'Ka')
>>> space.to_dict([4.0, 0.629, 6.899])
{'Kp': 4.0, 'Kd': 0.629, 'Ka': 6.899}
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError

__all__ = [
    'DEFAULT_IT2FLC_BOUNDS',
    'SearchSpace',
    'Variable',
    'default_it2flc_space',
]

#: Default box bounds ``(lower, upper)`` of the PD-like IT2-FLC gains (paper 2.2, Fig. 4).
#: The paper (Table 3) states one box [1, 6] for all three gains, yet reports Kd = 0.629 and
#: Ka = 6.899 (Table 4), both outside it; the bounds are therefore per variable. These numbers
#: are a provisional choice that contains the paper's optimum with margin; the lead may adjust.
DEFAULT_IT2FLC_BOUNDS: dict[str, tuple[float, float]] = {
    'Kp': (1.0, 6.0),
    'Kd': (0.1, 6.0),
    'Ka': (1.0, 10.0),
}

#: Units of the IT2-FLC gains: ``Kp * e`` and ``Kd * de/dt`` are the normalized FLC inputs
#: (e [m], de/dt [m/s]); ``u = Ka * z`` is the valve voltage [V] from the unitless FLC output z.
_IT2FLC_UNITS: dict[str, str] = {'Kp': '1/m', 'Kd': 's/m', 'Ka': 'V'}


@dataclass(frozen=True)
class Variable:
    """One bounded decision variable.

    Parameters
    ----------
    name : str
        Unique, non-empty name (e.g. ``'Kp'``).
    lower, upper : float
        Finite box bounds in the variable's unit, ``lower < upper``.
    unit : str
        Unit for reports (e.g. ``'1/m'``); informational only.
    log : bool
        Search in ``log10`` of the value (requires ``lower > 0``).
    """

    name: str
    lower: float
    upper: float
    unit: str = ''
    log: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            msg = f'variable name must be a non-empty string, got {self.name!r}'
            raise TunerError(msg)
        for label in ('lower', 'upper'):
            value = getattr(self, label)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                                  np.integer)):
                msg = f'{label} bound of {self.name!r} must be a number, got {value!r}'
                raise TunerError(msg)
            if not math.isfinite(float(value)):
                msg = f'{label} bound of {self.name!r} must be finite, got {value!r}'
                raise TunerError(msg)
            object.__setattr__(self, label, float(value))
        if not self.lower < self.upper:
            msg = (f'variable {self.name!r} needs lower < upper, '
                   f'got lower={self.lower!r}, upper={self.upper!r}')
            raise TunerError(msg)
        if self.log and self.lower <= 0.0:
            msg = f'log variable {self.name!r} needs lower > 0, got lower={self.lower!r}'
            raise TunerError(msg)

    def to_dict(self) -> dict[str, Any]:
        """Return the record as a JSON-serializable dict."""
        return {'name': self.name, 'lower': self.lower, 'upper': self.upper,
                'unit': self.unit, 'log': self.log}


class SearchSpace:
    """An ordered box of decision variables.

    Parameters
    ----------
    variables : iterable of Variable
        At least one variable; names must be unique. The order fixes the columns of every
        candidate array ``x`` of shape ``(n,)`` or ``(k, n)``.

    Raises
    ------
    TunerError
        Empty space, non-Variable item or duplicate names.
    """

    def __init__(self, variables: Iterable[Variable]) -> None:
        variables = tuple(variables)
        if not variables:
            msg = f'a search space needs at least one variable, got {variables!r}'
            raise TunerError(msg)
        for var in variables:
            if not isinstance(var, Variable):
                msg = f'search space items must be Variable records, got {var!r}'
                raise TunerError(msg)
        names = [var.name for var in variables]
        duplicates = sorted({name for name in names if names.count(name) > 1})
        if duplicates:
            msg = f'variable names must be unique, duplicated: {duplicates!r}'
            raise TunerError(msg)
        self._variables = variables
        self._bounds = np.array([[v.lower, v.upper] for v in variables], dtype=float)
        self._bounds.setflags(write=False)
        self._log = np.array([v.log for v in variables], dtype=bool)
        internal = self._bounds.copy()
        internal[self._log] = np.log10(internal[self._log])
        internal.setflags(write=False)
        self._internal_bounds = internal

    # ----------------------------------------------------------------------------- records
    @property
    def variables(self) -> tuple[Variable, ...]:
        """The variables in column order."""
        return self._variables

    @property
    def names(self) -> tuple[str, ...]:
        """The variable names in column order."""
        return tuple(v.name for v in self._variables)

    @property
    def n(self) -> int:
        """Number of variables."""
        return len(self._variables)

    def __len__(self) -> int:
        return len(self._variables)

    @property
    def bounds(self) -> NDArray[np.float64]:
        """Read-only array ``(n, 2)`` of ``[lower, upper]`` in external units."""
        return self._bounds

    @property
    def internal_bounds(self) -> NDArray[np.float64]:
        """Read-only array ``(n, 2)`` of the bounds in internal coordinates (log10 if log)."""
        return self._internal_bounds

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SearchSpace):
            return NotImplemented
        return self._variables == other._variables

    def __hash__(self) -> int:
        return hash(self._variables)

    def __repr__(self) -> str:
        return f'SearchSpace({list(self._variables)!r})'

    # ------------------------------------------------------------------------- conversions
    def check(self, x: ArrayLike) -> NDArray[np.float64]:
        """Return ``x`` as a float array of shape ``(n,)`` or ``(k, n)``.

        Raises
        ------
        TunerError
            Wrong shape or non-finite entries.
        """
        arr = np.asarray(x, dtype=float)
        if arr.ndim not in (1, 2) or arr.shape[-1] != self.n:
            msg = f'expected shape ({self.n},) or (k, {self.n}), got {arr.shape!r}'
            raise TunerError(msg)
        if not np.all(np.isfinite(arr)):
            msg = f'candidates must be finite, got {arr!r}'
            raise TunerError(msg)
        return arr

    def contains(self, x: ArrayLike) -> bool:
        """Whether every row of ``x`` lies inside the bounds (inclusive)."""
        arr = self.check(x)
        return bool(np.all((arr >= self._bounds[:, 0]) & (arr <= self._bounds[:, 1])))

    def clip(self, x: ArrayLike) -> NDArray[np.float64]:
        """Clip ``x`` (shape ``(n,)`` or ``(k, n)``) into the bounds."""
        arr = self.check(x)
        return np.clip(arr, self._bounds[:, 0], self._bounds[:, 1])

    def to_internal(self, x: ArrayLike) -> NDArray[np.float64]:
        """External values to internal coordinates (``log10`` on log variables)."""
        arr = self.check(x).copy()
        arr[..., self._log] = np.log10(arr[..., self._log])
        return arr

    def from_internal(self, z: ArrayLike) -> NDArray[np.float64]:
        """Internal coordinates to external values, clipped into the bounds."""
        arr = np.array(z, dtype=float)
        if arr.ndim not in (1, 2) or arr.shape[-1] != self.n:
            msg = f'expected shape ({self.n},) or (k, {self.n}), got {arr.shape!r}'
            raise TunerError(msg)
        arr[..., self._log] = 10.0 ** arr[..., self._log]
        clipped: NDArray[np.float64] = np.clip(arr, self._bounds[:, 0], self._bounds[:, 1])
        return clipped

    def to_dict(self, x: ArrayLike) -> dict[str, float]:
        """One candidate ``(n,)`` as ``{name: value}``."""
        arr = self.check(x)
        if arr.ndim != 1:
            msg = f'to_dict takes one candidate of shape ({self.n},), got {arr.shape!r}'
            raise TunerError(msg)
        return {name: float(value) for name, value in zip(self.names, arr, strict=True)}

    def from_dict(self, d: Mapping[str, float]) -> NDArray[np.float64]:
        """``{name: value}`` (exactly the space's names) as an array ``(n,)``.

        Raises
        ------
        TunerError
            Missing or unknown names, non-numeric values.
        """
        missing = [name for name in self.names if name not in d]
        unknown = sorted(set(d) - set(self.names))
        if missing or unknown:
            msg = f'dict keys must be {self.names!r}; missing {missing!r}, unknown {unknown!r}'
            raise TunerError(msg)
        try:
            values = [float(d[name]) for name in self.names]
        except (TypeError, ValueError) as err:
            msg = f'dict values must be numbers, got {dict(d)!r}'
            raise TunerError(msg) from err
        return self.check(values)

    def to_list(self) -> list[dict[str, Any]]:
        """The space as a JSON-serializable list of variable dicts."""
        return [v.to_dict() for v in self._variables]

    @classmethod
    def from_list(cls, items: Sequence[Mapping[str, Any]]) -> SearchSpace:
        """Inverse of :meth:`to_list`."""
        try:
            return cls(Variable(**dict(item)) for item in items)
        except TypeError as err:
            msg = f'cannot build a search space from {items!r}: {err}'
            raise TunerError(msg) from err


def default_it2flc_space(
    bounds: Mapping[str, tuple[float, float]] | None = None,
) -> SearchSpace:
    """The IT2-FLC gain space (Kp [1/m], Kd [s/m], Ka [V]).

    Parameters
    ----------
    bounds : mapping, optional
        Overrides of :data:`DEFAULT_IT2FLC_BOUNDS` by name, e.g. ``{'Kd': (0.2, 3.0)}``.
    """
    merged = dict(DEFAULT_IT2FLC_BOUNDS)
    if bounds is not None:
        unknown = sorted(set(bounds) - set(merged))
        if unknown:
            msg = f'unknown IT2-FLC gains {unknown!r}; known: {sorted(merged)!r}'
            raise TunerError(msg)
        merged.update(bounds)
    return SearchSpace(
        Variable(name, float(lo), float(hi), _IT2FLC_UNITS[name])
        for name, (lo, hi) in merged.items()
    )
