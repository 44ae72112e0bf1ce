"""Warm start and margin pre-check of a tuning run (no ``rclpy``).

A warm start takes the incumbent from a parameter file, typically the ``controller.yaml`` that
``tune_offline`` writes: :func:`warm_start_point` reads the file's values of the tuned
variables (each must be there and inside the search space bounds); the run then starts from it
inside a trust region (:mod:`ca_tuner.optim.trust`).

The margin pre-check keeps a real axis from ever running a candidate whose small-signal loop is
poor: :class:`MarginCheck` linearizes the controller config of a candidate (the controller's
other parameters from ``base``) on the model's nominal plant and its 32 Table 1 corners
(:func:`ca_tuner.scoring.margins.margins_at_plants`) and names what misses the
:class:`~ca_tuner.scoring.margins.MarginLimits`; the online tuner scores such a candidate as
refused without an episode (:class:`ca_tuner.tuning.online.OnlineTuning`, ``precheck``).
:func:`online_checks` is what the ``tuner`` node asks before its first episode.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ca_tuner.errors import TunerError
from ca_tuner.optim.space import SearchSpace
from ca_tuner.scoring.margins import MarginLimits, margins_at_plants
from ca_tuner.scoring.variables import VariableMap
from ca_tuner.tuning.online import candidate_params
from it2flc_controller import ControllerConfig
from it2flc_controller.errors import FuzzyError
from pneu_plant_sim.params import PlantParams

__all__ = ['MARGIN_CHECKS', 'MarginCheck', 'OnlineChecks', 'candidate_values', 'margin_check_on',
           'online_checks', 'warm_start_point']

#: values of the tuner's ``margin_check`` parameter
MARGIN_CHECKS = ('auto', 'on', 'off')


def candidate_values(names: Sequence[str], params: Mapping[str, Any]) -> list[float]:
    """Values of the decision variables ``names`` in the parameters ``params``
    (:meth:`ca_tuner.scoring.variables.VariableMap.values`: ``'Kp'`` is ``kp``,
    ``'e_sigma_upper[1]'`` one element, an array without index its common element,
    ``'e_spread'`` the ``s`` of symmetric centres ``(-s, 0, s)``, ``'e_sigma'`` the common mid
    sigma, ``'e_fou'`` the common footprint).

    Raises
    ------
    KeyError
        A parameter that ``params`` lacks.
    TunerError
        Arrays that a variable cannot represent (e.g. asymmetric centres for ``e_spread``),
        naming the variable and the arrays; conflicting names.
    """
    return VariableMap(names).values(params)


def warm_start_point(params: Mapping[str, Any], space: SearchSpace, source: str
                     ) -> NDArray[np.float64]:
    """The incumbent of a warm start: the values of ``space``'s variables in the parameter
    file ``params`` (read from ``source``, named in the errors), inside the bounds.

    A value within ``1e-9`` of the box width outside a bound (the rounding of a set-shape
    variable read back from the arrays it wrote at that bound) is taken as the bound.

    Raises
    ------
    TunerError
        The file lacks a tuned variable, holds a value that is not a number, arrays that a
        set-shape variable cannot represent (asymmetric centres, sets of different sigmas:
        no projection, tune the indexed fields), or a value outside the search space bounds.
    """
    out = []
    for var in space.variables:
        try:
            value = candidate_values([var.name], params)[0]
        except KeyError as err:
            msg = (f'warm-start file {source!r} has no value for the tuned variable '
                   f'{var.name!r} (parameter {err.args[0]!r})')
            raise TunerError(msg) from err
        except TunerError as err:
            msg = f'warm-start file {source!r}: {err}'
            raise TunerError(msg) from err
        except (TypeError, ValueError, IndexError) as err:
            msg = f'warm-start file {source!r}: {var.name!r} is not a number: {err}'
            raise TunerError(msg) from err
        slack = 1.0e-9 * (var.upper - var.lower)
        if not (math.isfinite(value) and var.lower - slack <= value <= var.upper + slack):
            msg = (f'warm-start file {source!r}: {var.name} = {value!r} lies outside the search '
                   f'space bounds [{var.lower!r}, {var.upper!r}] {var.unit}'.rstrip())
            raise TunerError(msg)
        out.append(min(max(value, var.lower), var.upper))
    return np.array(out, dtype=float)


def margin_check_on(mode: str, warm: bool) -> bool:
    """Whether the margin pre-check runs: ``'on'``, ``'off'``, or ``'auto'`` = with a warm start.

    Raises
    ------
    TunerError
        ``mode`` is not one of :data:`MARGIN_CHECKS`.
    """
    if mode not in MARGIN_CHECKS:
        msg = f'margin_check {mode!r} is not one of {list(MARGIN_CHECKS)!r}'
        raise TunerError(msg)
    return mode == 'on' or (mode == 'auto' and warm)


class MarginCheck:
    """The margin pre-check of candidates (module docstring).

    Parameters
    ----------
    limits : MarginLimits
        The limits (defaults: PM >= 35 deg and GM >= 6 dB and DM >= 3 ms at every plant,
        PM >= 45 deg at the nominal one).
    base : mapping
        The controller's parameters (``ControllerConfig.to_params()`` names) that the
        candidate's values replace.
    plants : sequence of (name, PlantParams), optional
        The nominal plant first; default the nominal and the 32 corners.
    dt_s : float
        Control period [s].
    """

    def __init__(self, limits: MarginLimits, base: Mapping[str, Any],
                 plants: Sequence[tuple[str, PlantParams]] | None = None,
                 dt_s: float = 1.0e-3) -> None:
        if not isinstance(limits, MarginLimits):
            msg = f'limits must be MarginLimits, got {limits!r}'
            raise TunerError(msg)
        self.limits = limits
        self.base = dict(base)
        self.plants = None if plants is None else list(plants)
        self.dt_s = float(dt_s)
        self.n_checked = 0
        self.n_refused = 0

    def config(self, x: Mapping[str, float]) -> ControllerConfig:
        """The controller config of candidate ``x`` (by variable name) on ``base``.

        Raises
        ------
        TunerError
            The parameters do not make a valid config.
        """
        try:
            return ControllerConfig.from_params({**self.base, **candidate_params(x, self.base)})
        except FuzzyError as err:
            raise TunerError(*err.args) from err

    def refusal(self, x: Mapping[str, float]) -> str | None:
        """Why candidate ``x`` is refused (``'margins: ...'``), or None if its margins pass."""
        self.n_checked += 1
        try:
            named = margins_at_plants(self.config(x), self.plants, self.dt_s)
            failures = self.limits.failures(named)
        except (TunerError, ValueError, np.linalg.LinAlgError) as err:
            failures = [f'not linearizable: {err}']
        if not failures:
            return None
        self.n_refused += 1
        return 'margins: ' + '; '.join(failures)

    __call__ = refusal


class OnlineChecks(NamedTuple):
    """What the tuner learns before its first episode (:func:`online_checks`)."""

    #: the margin pre-check of every candidate, or None when off
    precheck: MarginCheck | None
    #: a reason to stop with exit code 2 before any episode, or None
    error: str | None
    #: lines to log as warnings
    warnings: list[str]


def online_checks(settings: Mapping[str, Any], base: Mapping[str, Any]) -> OnlineChecks:
    """The margin pre-check and the warm start's checks of checked tuner ``settings`` against
    the first controller's parameters ``base``.

    Variables that the controller's type lacks (``e_fou`` for a ``'t1'``, a set shape for a
    ``'pid'``) are an error; so are, on a cold start, current arrays that a set-shape variable
    cannot represent (the start would not be the controller's own). An incumbent that fails
    the margin pre-check is an error (the run would start from a candidate it refuses); a
    warm-start file whose other controller parameters differ from the controller's is a
    warning (the incumbent is run with the controller's).
    """
    limits = settings.get('margin_limits')
    check = None if limits is None else MarginCheck(limits, base)
    incumbent = settings.get('incumbent')
    warnings: list[str] = []
    names = list(settings['space'].names)
    try:  # the variables fit the controller's type (no e_fou on a 't1', no shapes on a 'pid')
        variables = VariableMap(names, base.get('controller_type'))
    except TunerError as err:
        return OnlineChecks(check, f'variables {names}: {err}', warnings)
    if incumbent is None:
        try:  # a cold start begins at the controller's values: they must be representable
            variables.values(base)
        except (KeyError, TunerError) as err:
            return OnlineChecks(check, f"the controller's current parameters: {err}", warnings)
        return OnlineChecks(check, None, warnings)
    source = settings['warm_start']
    tuned = set(variables.fields)
    file_params = settings.get('warm_start_params') or {}
    differ = sorted(k for k, v in file_params.items()
                    if k in base and k not in tuned and _differs(v, base[k]))
    if differ:
        warnings.append(f'warm start {source!r}: the controller runs other values than the file '
                        f'for {differ} (the file is read only for {names})')
    x = dict(zip(names, incumbent, strict=True))
    why = None if check is None else check.refusal(x)
    if why is not None:
        error = (f'warm start {source!r}: the incumbent {x} fails the margin check ({why}); '
                 'tune offline with --margins, relax the min_*_margin_* limits or set '
                 'margin_check:=off')
        return OnlineChecks(check, error, warnings)
    return OnlineChecks(check, None, warnings)


def _differs(a: Any, b: Any) -> bool:
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        try:
            return len(a) != len(b) or any(_differs(u, v) for u, v in zip(a, b, strict=True))
        except TypeError:
            return True
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(
            a, bool) and not isinstance(b, bool):
        return not math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=0.0)
    return bool(a != b)
