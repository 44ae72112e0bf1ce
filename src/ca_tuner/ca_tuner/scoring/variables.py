"""Decision variables of the tuner: names -> :class:`ControllerConfig` fields, in one place.

Every part of the tuner that turns a candidate into controller values (the batched cost,
:class:`ca_tuner.scoring.cost.BatchCost`; the online tuner's parameters,
:func:`ca_tuner.tuning.online.candidate_params`) or controller values back into a candidate
(the warm start and the cold start, :mod:`ca_tuner.tuning.warm_start`,
:mod:`ca_tuner.tuning.offline`) goes through :class:`VariableMap`. No ROS.

Names are case-insensitive and of two kinds.

**Field variables**: a numeric config field (``'Kp'`` -> ``kp``, ``'k_pf'``, ``'tau_d'``), one
element of a tuple field (``'e_sigma_upper[1]'``), or a tuple field without an index (every
element set to the value). The indexed fields are the *asymmetric* set shapes: each centre and
each sigma of each set on its own.

**Set-shape variables**: the *symmetric* family of the antecedent sets of input ``in`` in
``{e, de}`` (``x1 = Kp e``, ``x2 = Kd de``, unitless, clipped to the universe [-1, 1] by
default; the sets are Low, Medium, High = 0, 1, 2). A set's sigma interval
``[lower, upper]`` is read as its mid sigma ``m = (lower + upper) / 2`` and its relative
footprint half-width ``f = (upper - lower) / (upper + lower)``, so ``lower = m (1 - f)`` and
``upper = m (1 + f)``:

=====================  =========================================================  ===========
name                   sets                                                        default box
=====================  =========================================================  ===========
``{in}_spread`` s      centres ``(-s, 0, s)`` [-]                                  0.25..2 log
``{in}_sigma`` m       the mid sigma of every set [-], each set's footprint kept   0.1..1.5 log
``{in}_sigma_mid``     the mid sigma of Medium [-]                                 0.1..1.5 log
``{in}_sigma_outer``   the mid sigma of Low and High [-]                           0.1..1.5 log
``{in}_fou`` f         the footprint of every set [-], each set's mid sigma kept   0..0.9
=====================  =========================================================  ===========

The controller defaults are ``s = 1``, ``m = 0.5``, ``f = 0.2`` (sigmas 0.4 / 0.6). A sigma
pair is rewritten only for the sets a variable touches; the others keep the base values
exactly. ``{in}_sigma`` and ``{in}_fou`` combine (mid and footprint of the same sets);
``'t1'`` uses the mid sigmas without the footprint (``fls_from_config``), so ``{in}_sigma``
shapes its sets the same way and ``{in}_fou`` is refused for it; ``'pid'`` has no sets, every
set-shape variable is refused for it.

**Conflicts**: two variables that set the same value are refused with a :class:`TunerError`
naming both: ``kp`` and ``Kp``, ``e_spread`` and ``e_centers[0]``, ``e_sigma`` and
``e_sigma_mid``, ``e_fou`` and ``e_sigma_upper[2]`` (the raw sigmas and the mid / footprint of
one set are two descriptions of the same two numbers).

**Validity**: a candidate whose values make an invalid config (centres not strictly
increasing, a lower sigma above the upper one, a value out of
:data:`it2flc_controller.PARAM_RANGES`) is refused by :class:`ControllerConfig` with a
:class:`~it2flc_controller.errors.FuzzyError`; the batched cost scores it as infeasible
(``2 failure``) without a simulation, the online tuner's controller refuses it (the same
cost). Inside the default boxes (:data:`SHAPE_VARIABLES`, ``tuning.offline.DEFAULT_BOUNDS``)
every symmetric shape is valid.

**Reading back** (:meth:`VariableMap.values`): the value of each variable in a full parameter
set, e.g. a ``controller.yaml`` of ``tune_offline``: ``{in}_spread`` is ``centres[2]`` when
the centres are ``(-s, 0, s)``, ``{in}_sigma`` the common mid sigma, ``{in}_fou`` the common
footprint, a tuple field without index its common element. Arrays that the variable cannot
represent (asymmetric centres, sets of different sigmas) are a :class:`TunerError` naming the
variable and the arrays (no silent projection: the run would not start from the file's
controller); tune the indexed fields instead.

**Variable sets** (:data:`VARIABLE_SETS`, :func:`expand_variables`): ``gains`` = kp, kd, ka;
``it2_shapes`` = the gains and ``e_spread, e_sigma, e_fou, de_spread, de_sigma, de_fou``;
``t1_shapes`` the same without the footprints; ``pid`` = kp, kd, ki, tau_d (``ka`` scales
the whole PID law, so it is left at 1); ``shapes`` = the set-shape variables of the
controller type (it2: six, t1: four).

Examples
--------
>>> vm = VariableMap(['kp', 'e_spread', 'e_sigma', 'e_fou'], 'it2')
>>> ch = vm.changes([4.0, 0.75, 0.5, 0.5], ControllerConfig().to_params())
>>> ch['e_centers'], ch['e_sigma_lower'], ch['e_sigma_upper']
([-0.75, 0.0, 0.75], [0.25, 0.25, 0.25], [0.75, 0.75, 0.75])
>>> vm.values({**ControllerConfig().to_params(), **ch})
[4.0, 0.75, 0.5, 0.5]
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import Any

from ca_tuner.errors import TunerError
from it2flc_controller import CONTROLLER_TYPES, ControllerConfig, ParamRange

__all__ = ['SHAPE_INPUTS', 'SHAPE_VARIABLES', 'VARIABLE_SETS', 'ShapeVariable', 'Target',
           'VariableMap', 'expand_variables', 'resolve', 'resolve_variable']

#: inputs of the fuzzy system with set-shape variables: x1 = Kp e, x2 = Kd de
SHAPE_INPUTS = ('e', 'de')
#: relative tolerance of the symmetry checks when reading values back [-]
REL_TOL = 1.0e-9

_DEFAULTS = ControllerConfig().to_params()
_FIELD_NAMES = tuple(f.name for f in fields(ControllerConfig))
_TUPLE_FIELDS = frozenset(n for n, v in _DEFAULTS.items() if isinstance(v, list))
_NUMERIC = frozenset(n for n, v in _DEFAULTS.items() if not isinstance(v, str))
_N_SETS = len(_DEFAULTS['e_centers'])
_SET_NAMES = ('Low', 'Medium', 'High')
_INDEXED = re.compile(r'^([A-Za-z_][A-Za-z0-9_]*)\[(\d+)\]$')


@dataclass(frozen=True)
class ShapeVariable:
    """One set-shape variable of the symmetric family (module docstring).

    Attributes
    ----------
    name : str
        ``'{input}_{quantity}'``, e.g. ``'e_spread'``.
    input : str
        ``'e'`` or ``'de'``.
    part : str
        What it sets: ``'center'`` (the centres), ``'mid'`` (mid sigmas) or ``'fou'``
        (relative footprint half-widths).
    sets : tuple of int
        The sets it sets (0 Low, 1 Medium, 2 High).
    lower, upper : float
        Default search box [-].
    log : bool
        Default search scale.
    valid : ParamRange
        Values for which every config it writes is valid whatever the other shape values
        (with the footprint at most 0.9), unit and description.
    """

    name: str
    input: str
    part: str
    sets: tuple[int, ...]
    lower: float
    upper: float
    log: bool
    valid: ParamRange


def _shape_variables() -> dict[str, ShapeVariable]:
    # quantity: (part, sets, lower, upper, log, valid min, valid max, description)
    table: dict[str, tuple[str, tuple[int, ...], float, float, bool, float, float, str]] = {
        'spread': ('center', (0, 1, 2), 0.25, 2.0, True, 1.0e-3, 100.0,
                   'centres of Low, Medium, High at (-s, 0, s)'),
        'sigma': ('mid', (0, 1, 2), 0.1, 1.5, True, 2.0e-2, 50.0,
                  'mid sigma (lower + upper) / 2 of every set, footprints kept'),
        'sigma_mid': ('mid', (1,), 0.1, 1.5, True, 2.0e-2, 50.0,
                      'mid sigma of the Medium set, footprint kept'),
        'sigma_outer': ('mid', (0, 2), 0.1, 1.5, True, 2.0e-2, 50.0,
                        'mid sigma of the Low and High sets, footprints kept'),
        'fou': ('fou', (0, 1, 2), 0.0, 0.9, False, 0.0, 0.9,
                'footprint (upper - lower) / (upper + lower) of every set, mid sigmas kept; '
                'it2 only'),
    }
    out = {}
    for inp in SHAPE_INPUTS:
        for q, (part, sets, lo, hi, log, vmin, vmax, text) in table.items():
            name = f'{inp}_{q}'
            out[name] = ShapeVariable(name, inp, part, sets, lo, hi, log,
                                      ParamRange(vmin, vmax, '-', f'{inp}: {text}'))
    return out


#: The set-shape variables by name (module docstring), with their default boxes.
SHAPE_VARIABLES: Mapping[str, ShapeVariable] = MappingProxyType(_shape_variables())

_SHAPES_OF_TYPE: Mapping[str, tuple[str, ...]] = MappingProxyType({
    'it2': ('e_spread', 'e_sigma', 'e_fou', 'de_spread', 'de_sigma', 'de_fou'),
    't1': ('e_spread', 'e_sigma', 'de_spread', 'de_sigma'),
})
_GAINS = ('kp', 'kd', 'ka')

#: Named sets of decision variables (module docstring); ``shapes`` depends on the controller
#: type and is expanded by :func:`expand_variables`.
VARIABLE_SETS: Mapping[str, tuple[str, ...]] = MappingProxyType({
    'gains': _GAINS,
    'it2_shapes': _GAINS + _SHAPES_OF_TYPE['it2'],
    't1_shapes': _GAINS + _SHAPES_OF_TYPE['t1'],
    'pid': ('kp', 'kd', 'ki', 'tau_d'),
})
_TYPE_SET = 'shapes'


def expand_variables(names: Sequence[str], controller_type: str | None = None) -> list[str]:
    """``names`` with every variable set of :data:`VARIABLE_SETS` (and ``shapes``) replaced
    by its variables, in order; other names are kept as spelled.

    Parameters
    ----------
    names : sequence of str
        Decision variables and set names (case-insensitive), e.g. ``['gains', 'k_pf']``.
    controller_type : str, optional
        ``'it2'``, ``'t1'`` or ``'pid'``; needed for ``shapes``. The set ``pid`` is refused for
        the fuzzy types (``ki`` does not act there).

    Raises
    ------
    TunerError
        ``shapes`` without a controller type or for ``'pid'``; ``pid`` for a fuzzy type.

    >>> expand_variables(['gains', 'shapes'], 't1')
    ['kp', 'kd', 'ka', 'e_spread', 'e_sigma', 'de_spread', 'de_sigma']
    """
    if controller_type is not None and controller_type not in CONTROLLER_TYPES:
        msg = f'controller_type={controller_type!r} is not one of {CONTROLLER_TYPES!r}'
        raise TunerError(msg)
    out: list[str] = []
    for name in names:
        key = name.strip().lower()
        if key == _TYPE_SET:
            if controller_type is None:
                msg = (f'variable set {name!r} depends on the controller type, which is not '
                       f'known here: name {sorted(k for k in VARIABLE_SETS if "shapes" in k)!r} '
                       'or the variables themselves')
                raise TunerError(msg)
            if controller_type not in _SHAPES_OF_TYPE:
                msg = (f'variable set {name!r}: controller_type {controller_type!r} has no fuzzy '
                       'sets to shape')
                raise TunerError(msg)
            out.extend(_SHAPES_OF_TYPE[controller_type])
        elif key in VARIABLE_SETS:
            if key == 'pid' and controller_type not in (None, 'pid'):
                msg = (f"variable set {name!r} is for controller_type 'pid', not "
                       f'{controller_type!r} (ki does not act on a fuzzy controller)')
                raise TunerError(msg)
            out.extend(VARIABLE_SETS[key])
        else:
            out.append(name.strip())
    return out


@dataclass(frozen=True)
class Target:
    """What one decision variable sets (:func:`resolve`).

    Attributes
    ----------
    name : str
        The name as given (stripped).
    field : str or None
        A field variable's :class:`ControllerConfig` field; None for a set-shape variable.
    index : int or None
        A field variable's element (None: a scalar field, or every element).
    shape : ShapeVariable or None
        A set-shape variable's record; None for a field variable.
    """

    name: str
    field: str | None = None
    index: int | None = None
    shape: ShapeVariable | None = None

    @property
    def writes(self) -> tuple[tuple[str, int | None], ...]:
        """The config values it sets, as ``(field, element)`` (element None: a scalar)."""
        if self.shape is not None:
            s = self.shape
            if s.part == 'center':
                return tuple((f'{s.input}_centers', k) for k in s.sets)
            return tuple((f'{s.input}_sigma_{side}', k) for k in s.sets
                         for side in ('lower', 'upper'))
        assert self.field is not None
        if self.field in _TUPLE_FIELDS:
            n = len(_DEFAULTS[self.field])
            return tuple((self.field, k) for k in
                         (range(n) if self.index is None else (self.index,)))
        return ((self.field, None),)

    @property
    def fields(self) -> tuple[str, ...]:
        """The config fields it writes (in part)."""
        return tuple(dict.fromkeys(f for f, _ in self.writes))


def resolve(name: str) -> Target:
    """The :class:`Target` of one decision variable name (case-insensitive).

    Raises
    ------
    TunerError
        Unknown or non-numeric field, an index on a scalar field or out of range, an index on
        a set-shape variable.

    >>> resolve('E_Sigma_Upper[1]')
    Target(name='E_Sigma_Upper[1]', field='e_sigma_upper', index=1, shape=None)
    >>> resolve('de_spread').writes
    (('de_centers', 0), ('de_centers', 1), ('de_centers', 2))
    """
    if not isinstance(name, str):
        msg = f'decision variable {name!r} is not a string'
        raise TunerError(msg)
    stripped = name.strip()
    m = _INDEXED.match(stripped)
    base, index = (m.group(1), int(m.group(2))) if m else (stripped, None)
    key = base.lower()
    if key in SHAPE_VARIABLES:
        if index is not None:
            msg = (f'decision variable {name!r}: {key!r} is a set-shape variable, no index '
                   f'allowed (the indexed fields, e.g. {SHAPE_VARIABLES[key].input}_centers[0], '
                   'shape one set)')
            raise TunerError(msg)
        return Target(stripped, shape=SHAPE_VARIABLES[key])
    if key not in _NUMERIC:
        msg = (f'decision variable {name!r} is not a numeric ControllerConfig field nor a '
               f'set-shape variable; fields: {sorted(_NUMERIC)!r}, set-shape variables: '
               f'{sorted(SHAPE_VARIABLES)!r}, variable sets: '
               f'{sorted([*VARIABLE_SETS, _TYPE_SET])!r}')
        raise TunerError(msg)
    if index is not None:
        if key not in _TUPLE_FIELDS:
            msg = f'decision variable {name!r}: {key!r} is a scalar field, no index allowed'
            raise TunerError(msg)
        n = len(_DEFAULTS[key])
        if index >= n:
            msg = f'decision variable {name!r}: index {index} outside 0..{n - 1}'
            raise TunerError(msg)
    return Target(stripped, field=key, index=index)


def resolve_variable(name: str) -> tuple[str, int | None]:
    """Map a field variable's name to ``(ControllerConfig field, element index or None)``.

    Case-insensitive: ``'Kp'`` -> ``('kp', None)``, ``'E_SIGMA_UPPER[1]'`` ->
    ``('e_sigma_upper', 1)``; a tuple field without an index sets every element.

    Raises
    ------
    TunerError
        Unknown or non-numeric field, index on a scalar field or out of range; a set-shape
        variable, which writes several fields (:func:`resolve` gives its :class:`Target`).
    """
    t = resolve(name)
    if t.field is None:
        msg = (f'decision variable {name!r} is a set-shape variable writing '
               f'{list(t.fields)!r}, not one field')
        raise TunerError(msg)
    return t.field, t.index


def _element(field: str, k: int | None) -> str:
    return field if k is None else f'{field}[{k}]'


def _conflict(a: Target, b: Target) -> str | None:
    """What ``a`` and ``b`` both set, or None if they can be tuned together."""
    if a.shape is not None and b.shape is not None and a.shape.input == b.shape.input \
            and {a.shape.part, b.shape.part} == {'mid', 'fou'}:
        return None  # mid and footprint of the same sets: two coordinates, they combine
    common = [w for w in a.writes if w in set(b.writes)]
    if not common:
        return None
    return ', '.join(_element(f, k) for f, k in common)


class VariableMap:
    """The decision variables ``names``, in order, checked together (module docstring).

    Parameters
    ----------
    names : sequence of str
        Decision variables (no sets: :func:`expand_variables` first).
    controller_type : str, optional
        The controller's type: ``{in}_fou`` is refused for ``'t1'``, every set-shape variable
        for ``'pid'``. None: no check by type (the type is not known yet).

    Raises
    ------
    TunerError
        An unknown name (:func:`resolve`), two variables that set the same value (naming
        both and the value), a variable the controller type does not have.
    """

    def __init__(self, names: Sequence[str], controller_type: str | None = None) -> None:
        if isinstance(names, str):
            msg = f'names must be a sequence of names, got the string {names!r}'
            raise TunerError(msg)
        self.targets: tuple[Target, ...] = tuple(resolve(n) for n in names)
        for i, a in enumerate(self.targets):
            for b in self.targets[:i]:
                what = _conflict(b, a)
                if what is not None:
                    msg = (f'decision variables {b.name!r} and {a.name!r} set {what} twice: '
                           'tune one of them')
                    raise TunerError(msg)
        if controller_type is not None:
            self._check_type(controller_type)

    def _check_type(self, controller_type: str) -> None:
        if controller_type not in CONTROLLER_TYPES:
            msg = f'controller_type={controller_type!r} is not one of {CONTROLLER_TYPES!r}'
            raise TunerError(msg)
        for t in self.targets:
            if t.shape is None:
                continue
            if controller_type == 'pid':
                msg = (f"decision variable {t.name!r}: controller_type 'pid' has no fuzzy sets "
                       'to shape')
                raise TunerError(msg)
            if controller_type == 't1' and t.shape.part == 'fou':
                msg = (f"decision variable {t.name!r}: controller_type 't1' has no footprint of "
                       'uncertainty (its sets take the mid sigma); tune '
                       f'{t.shape.input}_sigma, or use controller_type it2')
                raise TunerError(msg)

    @property
    def names(self) -> tuple[str, ...]:
        """The names as given."""
        return tuple(t.name for t in self.targets)

    @property
    def fields(self) -> tuple[str, ...]:
        """Every config field the variables write (in part), in order."""
        return tuple(dict.fromkeys(f for t in self.targets for f in t.fields))

    def changes(self, values: Sequence[float], base: Mapping[str, Any]) -> dict[str, Any]:
        """The config values that set candidate ``values`` (one per variable, in order) on
        ``base``.

        Parameters
        ----------
        values : sequence of float
            The candidate, in the variables' units.
        base : mapping
            Parameters (``ControllerConfig.to_params()`` names) the candidate changes: the
            other elements of a written array, and the mid sigma or footprint a set-shape
            variable keeps. A missing array takes the :class:`ControllerConfig` default.

        Returns
        -------
        dict
            ``field -> value`` for every written field (arrays as lists of float), e.g. for
            ``ControllerConfig.replace`` or the controller's ROS parameters. Not validated.

        Raises
        ------
        TunerError
            Not one value per variable, or a written array that ``base`` holds as a scalar.
        """
        vals = [float(v) for v in values]
        if len(vals) != len(self.targets):
            msg = f'{len(vals)} values {vals!r} for {len(self.targets)} variables {self.names!r}'
            raise TunerError(msg)
        out: dict[str, Any] = {}

        def array(name: str) -> list[float]:
            if name not in out:
                cur = base.get(name, _DEFAULTS[name])
                if not _is_array(cur):
                    msg = f'{name!r} of the base parameters is {cur!r}, not an array'
                    raise TunerError(msg)
                out[name] = [float(v) for v in cur]
            arr: list[float] = out[name]
            return arr

        shaped: list[tuple[ShapeVariable, float]] = []
        for t, v in zip(self.targets, vals, strict=True):
            if t.shape is not None:
                shaped.append((t.shape, v))
            elif t.field in _TUPLE_FIELDS:
                arr = array(t.field)
                if t.index is None:
                    arr[:] = [v] * len(arr)
                else:
                    arr[t.index] = v
            else:
                assert t.field is not None
                out[t.field] = v
        for inp in SHAPE_INPUTS:
            mine = [(s, v) for s, v in shaped if s.input == inp]
            for s, v in mine:
                if s.part == 'center':
                    array(f'{inp}_centers')[:] = [-v, 0.0, v]
            sigma = [(s, v) for s, v in mine if s.part != 'center']
            if not sigma:
                continue
            lo, up = array(f'{inp}_sigma_lower'), array(f'{inp}_sigma_upper')
            mid = [0.5 * (a + b) for a, b in zip(lo, up, strict=True)]
            fou = [(b - a) / (b + a) if a + b > 0.0 else 0.0 for a, b in zip(lo, up, strict=True)]
            touched: set[int] = set()
            for s, v in sigma:
                for k in s.sets:
                    (mid if s.part == 'mid' else fou)[k] = v
                    touched.add(k)
            for k in sorted(touched):
                lo[k] = mid[k] * (1.0 - fou[k])
                up[k] = mid[k] * (1.0 + fou[k])
        return out

    def values(self, params: Mapping[str, Any]) -> list[float]:
        """The variables' values in the parameters ``params`` (module docstring, 'Reading
        back'): the inverse of :meth:`changes` for the arrays it writes.

        Raises
        ------
        KeyError
            A parameter that ``params`` lacks (the parameter's name).
        TunerError
            Arrays the variable cannot represent (asymmetric centres, different sigmas or
            footprints over its sets, different elements for a tuple field without index),
            naming the variable and the arrays.
        TypeError, ValueError, IndexError
            A value that is not a number or an array too short.
        """
        return [_value_of(t, params) for t in self.targets]


def _is_array(value: Any) -> bool:
    """Whether a parameter value is an array (list, tuple, ``array.array``, numpy array)."""
    return not isinstance(value, (str, bytes)) and hasattr(value, '__len__')


def _close(a: float, b: float, scale: float) -> bool:
    return math.isclose(a, b, rel_tol=REL_TOL, abs_tol=REL_TOL * scale)


def _unrepresentable(t: Target, what: str, arrays: dict[str, Any]) -> TunerError:
    shown = ', '.join(f'{k}={v!r}' for k, v in arrays.items())
    return TunerError(f'{t.name!r} needs {what}; the parameters have {shown}: tune the indexed '
                      'fields (asymmetric shapes) instead')


def _value_of(t: Target, params: Mapping[str, Any]) -> float:
    if t.shape is None:
        assert t.field is not None
        value = params[t.field]
        if not _is_array(value):
            return float(value)
        if t.index is not None:
            return float(value[t.index])
        elems = [float(v) for v in value]
        if not all(_close(x, elems[0], max(abs(x) for x in elems)) for x in elems):
            raise _unrepresentable(t, f'equal elements of {t.field}', {t.field: list(value)})
        return elems[0]
    s = t.shape
    if s.part == 'center':
        name = f'{s.input}_centers'
        c = [float(v) for v in params[name]]
        spread = 0.5 * (c[2] - c[0])
        if not (spread > 0.0 and _close(c[1], 0.0, spread) and _close(-c[0], c[2], spread)):
            raise _unrepresentable(t, f'symmetric centres (-s, 0, s) of {name}', {name: c})
        return spread
    lo_name, up_name = f'{s.input}_sigma_lower', f'{s.input}_sigma_upper'
    lo = [float(v) for v in params[lo_name]]
    up = [float(v) for v in params[up_name]]
    if s.part == 'mid':
        got = [0.5 * (lo[k] + up[k]) for k in s.sets]
        what = 'one mid sigma (lower + upper) / 2'
    else:
        got = [(up[k] - lo[k]) / (up[k] + lo[k]) if up[k] + lo[k] > 0.0 else math.nan
               for k in s.sets]
        what = 'one footprint (upper - lower) / (upper + lower)'
    if not all(math.isfinite(g) and _close(g, got[0], 1.0) for g in got):
        sets = ', '.join(_SET_NAMES[k] for k in s.sets)
        raise _unrepresentable(t, f'{what} for the sets {sets}',
                               {lo_name: lo, up_name: up})
    return math.fsum(got) / len(got)
