"""Warm start and trust region: every method starts from an incumbent and never leaves a box
around it.

A warm-started run knows a good candidate beforehand, the *incumbent* (e.g. the gains of an
offline tuning, refined on a real axis). :class:`TrustRegion` is the box around it that every
evaluated candidate stays in; :class:`TrustRegionSolver` wraps any method's solver
(:mod:`ca_tuner.optim.methods`) and passes every asked candidate through the region, so that
no candidate outside it is ever evaluated; :func:`warm_start_solver` builds both, seeding the
method with the incumbent.

Region, per variable j with incumbent value ``v_j``, box ``[lo_j, hi_j]`` and relative radius
``r``::

    s_j = |v_j|                                  (log variable: v_j > 0)
    s_j = max(|v_j|, zero_fraction (hi_j - lo_j)) (linear variable)
    region_j = [max(lo_j, v_j - r s_j), min(hi_j, v_j + r s_j)]

so ``r = 0.3`` is +-30 % of the incumbent's value, clipped to the box; a linear variable whose
incumbent is 0 (or small against its range, e.g. ``k_pf = 0`` of [0, 0.1] V/N) gets
``r zero_fraction`` of its range instead (+-0.003 V/N with the defaults ``r = 0.3``,
``zero_fraction = 0.1``), so it can leave 0. The region grows only when the incumbent
improves: a told candidate with a lower cost than the incumbent's becomes the incumbent (the
region moves to it) and ``r`` is multiplied by ``widen`` (1.5), at most up to the radius at
which the region is the whole box. The incumbent's own cost is learnt from the first told
batch, which must hold it (the wrapper makes it candidate 0 of the first batch).

How the wrapper keeps the method inside: the method asks as usual (over the whole box); each
candidate is clipped into the region in force (``mapping='clip'``) and the method is told the
cost of the clipped point for its own point, the usual projection of a box constraint; for
random search, which has no model, the box is mapped affinely onto the region instead
(``mapping='map'``, internal coordinates), so that its points are uniform in the region rather
than piled on its faces. The result is the best *evaluated* candidate. The region's state is
part of the checkpoint (:meth:`TrustRegionSolver.state_dict`), and the region changes only on
``tell``, so a resumed run asks exactly the batches of the uninterrupted one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError
from ca_tuner.optim.checkpoint import STATE_VERSION, dec, enc
from ca_tuner.optim.common import (
    Solver,
    check_float,
    clean_costs,
    make_result,
    to_rng,
)
from ca_tuner.optim.space import SearchSpace
from ca_tuner.records import TuneResult

__all__ = ['DEFAULT_RADIUS', 'DEFAULT_WIDEN', 'DEFAULT_ZERO_FRACTION', 'TrustRegion',
           'TrustRegionSolver', 'warm_start_solver']

#: relative half width of the initial region (+-30 % of the incumbent)
DEFAULT_RADIUS = 0.3
#: factor on the radius when the incumbent improves
DEFAULT_WIDEN = 1.5
#: scale floor of a linear variable, as a fraction of its range (an incumbent at 0)
DEFAULT_ZERO_FRACTION = 0.1

Mapping_ = Literal['clip', 'map']


class TrustRegion:
    """The box around an incumbent that candidates must stay in (module docstring).

    Parameters
    ----------
    space : SearchSpace
        Decision variables and bounds.
    incumbent : array_like, shape (n,)
        The starting candidate, external units, inside the bounds.
    radius : float
        Relative half width ``r`` > 0 (0.3: +-30 % of each value).
    widen : float
        Factor >= 1 on ``r`` each time the incumbent improves.
    zero_fraction : float
        Scale floor of a linear variable as a fraction of its range, in (0, 1].

    Raises
    ------
    TunerError
        An incumbent outside the bounds (naming the variable), or a bad radius, factor or
        fraction.
    """

    def __init__(self, space: SearchSpace, incumbent: ArrayLike, *,
                 radius: float = DEFAULT_RADIUS, widen: float = DEFAULT_WIDEN,
                 zero_fraction: float = DEFAULT_ZERO_FRACTION) -> None:
        if not isinstance(space, SearchSpace):
            msg = f'space must be a SearchSpace, got {space!r}'
            raise TunerError(msg)
        x = np.array(space.check(incumbent), dtype=float)
        if x.ndim != 1:
            msg = f'the incumbent is one candidate of shape ({space.n},), got {x.shape!r}'
            raise TunerError(msg)
        lo, hi = space.bounds[:, 0], space.bounds[:, 1]
        for name, v, a, b in zip(space.names, x, lo, hi, strict=True):
            if not a <= v <= b:
                msg = (f'incumbent {name} = {float(v)!r} lies outside the bounds '
                       f'[{float(a)!r}, {float(b)!r}]')
                raise TunerError(msg)
        self._space = space
        self._radius = check_float('trust region radius', radius, 0.0, math.inf, lo_open=True)
        if math.isinf(self._radius):
            msg = f'trust region radius must be finite, got {radius!r}'
            raise TunerError(msg)
        self._widen = check_float('trust region widening factor', widen, 1.0, 1e6)
        self._zero_fraction = check_float('trust region zero fraction', zero_fraction, 0.0,
                                          1.0, lo_open=True)
        self._linear = np.array([not v.log for v in space.variables], dtype=bool)
        self._x = x
        self._cost = math.inf
        self._known = False
        self._n_improved = 0

    # ------------------------------------------------------------------------ records
    @property
    def space(self) -> SearchSpace:
        """The search space."""
        return self._space

    @property
    def incumbent(self) -> NDArray[np.float64]:
        """The incumbent (n,), external units (a copy)."""
        return self._x.copy()

    @property
    def incumbent_cost(self) -> float:
        """Its cost (``inf`` until the first batch is told)."""
        return self._cost

    @property
    def radius(self) -> float:
        """The relative half width ``r`` in force."""
        return self._radius

    @property
    def n_improved(self) -> int:
        """How often the incumbent improved (and the region moved and widened)."""
        return self._n_improved

    def scale(self, x: ArrayLike | None = None) -> NDArray[np.float64]:
        """``s_j`` of the module docstring at ``x`` (default: the incumbent), external units."""
        v = self._x if x is None else np.asarray(x, dtype=float)
        b = self._space.bounds
        s = np.abs(v)
        floor = self._zero_fraction * (b[:, 1] - b[:, 0])
        out: NDArray[np.float64] = np.where(self._linear, np.maximum(s, floor), s)
        return out

    def bounds(self) -> NDArray[np.float64]:
        """The region ``(n, 2)`` of ``[lower, upper]`` in force, external units."""
        half = self._radius * self.scale()
        b = self._space.bounds
        return np.column_stack([np.maximum(b[:, 0], self._x - half),
                                np.minimum(b[:, 1], self._x + half)])

    def internal_bounds(self) -> NDArray[np.float64]:
        """The region ``(n, 2)`` in internal coordinates (log10 on log variables)."""
        out: NDArray[np.float64] = self._space.to_internal(self.bounds().T).T
        return out

    def _full_radius(self, x: NDArray[np.float64]) -> float:
        """The smallest ``r`` at which the region around ``x`` is the whole box."""
        b = self._space.bounds
        reach = np.maximum(x - b[:, 0], b[:, 1] - x)
        return float(np.max(reach / self.scale(x)))

    @property
    def covers_space(self) -> bool:
        """Whether the region has grown to the whole box."""
        return bool(np.array_equal(self.bounds(), self._space.bounds))

    def contains(self, x: ArrayLike) -> bool:
        """Whether every row of ``x`` lies in the region (inclusive)."""
        arr = self._space.check(x)
        b = self.bounds()
        return bool(np.all((arr >= b[:, 0]) & (arr <= b[:, 1])))

    def project(self, x: ArrayLike) -> NDArray[np.float64]:
        """``x`` (n,) or (k, n) clipped into the region."""
        b = self.bounds()
        return np.clip(self._space.check(x), b[:, 0], b[:, 1])

    def map_box(self, x: ArrayLike) -> NDArray[np.float64]:
        """``x`` (n,) or (k, n) of the box mapped affinely onto the region (internal
        coordinates: a uniform sample of the box becomes a uniform sample of the region)."""
        ib = self._space.internal_bounds
        rb = self.internal_bounds()
        z = self._space.to_internal(x)
        u = (z - ib[:, 0]) / (ib[:, 1] - ib[:, 0])
        out = self._space.from_internal(rb[:, 0] + u * (rb[:, 1] - rb[:, 0]))
        return np.clip(out, *self.bounds().T)

    def sample(self, k: int, rng: np.random.Generator) -> NDArray[np.float64]:
        """``k`` candidates (k, n) uniform in the region (internal coordinates)."""
        rb = self.internal_bounds()
        z = rb[:, 0] + (rb[:, 1] - rb[:, 0]) * rng.random((k, self._space.n))
        return np.clip(self._space.from_internal(z), *self.bounds().T)

    # ------------------------------------------------------------------------ update
    def observe(self, x: ArrayLike, costs: ArrayLike) -> bool:
        """Take the costs of evaluated candidates ``x`` (k, n); True if the incumbent improved
        (then the best of them is the incumbent and the radius has widened).

        Raises
        ------
        TunerError
            The first batch told does not hold the incumbent (its cost is then unknown), or
            shapes that do not match.
        """
        arr = np.atleast_2d(self._space.check(x))
        c, _ = clean_costs(costs, arr.shape[0])
        if not self._known:
            own = np.all(arr == self._x, axis=1)
            if not np.any(own):
                msg = ('the first batch told to a trust region must hold its incumbent '
                       f'{self._space.to_dict(self._x)!r}')
                raise TunerError(msg)
            self._cost, self._known = float(np.min(c[own])), True
        i = int(np.argmin(c))
        if not c[i] < self._cost:
            return False
        self._x, self._cost = arr[i].copy(), float(c[i])
        self._radius = min(self._radius * self._widen, self._full_radius(self._x))
        self._n_improved += 1
        return True

    # -------------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict[str, Any]:
        """Strict-JSON state: settings, incumbent, its cost (null while unknown), radius."""
        return {'incumbent': self._x.tolist(), 'incumbent_cost': enc(self._cost),
                'known': self._known, 'radius': self._radius, 'widen': self._widen,
                'zero_fraction': self._zero_fraction, 'n_improved': self._n_improved}

    @classmethod
    def from_state(cls, space: SearchSpace, state: Mapping[str, Any]) -> TrustRegion:
        """Inverse of :meth:`state_dict` for ``space``."""
        try:
            region = cls(space, state['incumbent'], radius=state['radius'],
                         widen=state['widen'], zero_fraction=state['zero_fraction'])
            region._cost = dec(state['incumbent_cost'])
            region._known = bool(state['known'])
            region._n_improved = int(state['n_improved'])
        except (KeyError, TypeError) as err:
            msg = f'malformed trust region checkpoint: {err!r}'
            raise TunerError(msg) from err
        return region


class TrustRegionSolver:
    """A method's solver whose every evaluated candidate lies in a :class:`TrustRegion`.

    The interface of :class:`~ca_tuner.optim.common.Solver` (module docstring for how the
    candidates are brought into the region). Candidate 0 of the first batch is the incumbent
    itself, so it is the first candidate evaluated and told.

    Parameters
    ----------
    inner : Solver
        The method's solver, over the region's space.
    region : TrustRegion
        The region (updated on every ``tell``).
    mapping : {'clip', 'map'}
        Clip the method's candidates into the region, or map the box onto it (random
        search).
    """

    def __init__(self, inner: Solver, region: TrustRegion, *, mapping: Mapping_ = 'clip'
                 ) -> None:
        if inner.space != region.space:
            msg = f'the solver searches {inner.space!r}, the trust region {region.space!r}'
            raise TunerError(msg)
        if mapping not in ('clip', 'map'):
            msg = f"mapping must be 'clip' or 'map', got {mapping!r}"
            raise TunerError(msg)
        self._inner = inner
        self._region = region
        self._mapping: Mapping_ = mapping
        self._n_told = 0
        self._raw: NDArray[np.float64] | None = None
        self._asked: NDArray[np.float64] | None = None
        self._best_x = region.incumbent
        self._best_f = math.inf
        self._history: list[float] = []

    # ---------------------------------------------------------------------- properties
    @property
    def inner(self) -> Solver:
        """The method's own solver."""
        return self._inner

    @property
    def region(self) -> TrustRegion:
        """The trust region in force."""
        return self._region

    @property
    def space(self) -> SearchSpace:
        """The search space."""
        return self._inner.space

    @property
    def nit(self) -> int:
        """Batches told after the first one."""
        return self._inner.nit

    @property
    def nfev(self) -> int:
        """Evaluations told so far."""
        return self._inner.nfev

    @property
    def done(self) -> bool:
        """Whether the run has ended."""
        return self._inner.done

    @property
    def max_batches(self) -> int | None:
        """The inner solver's ``max_batches`` if it has one (DE rounds its budget)."""
        value = getattr(self._inner, 'max_batches', None)
        return None if value is None else int(value)

    # ------------------------------------------------------------------------ ask/tell
    def ask(self) -> NDArray[np.float64]:
        """The batch (k, n) to evaluate, inside the region; the same until :meth:`tell`."""
        if self._asked is None:
            raw = self._inner.ask()
            x = (self._region.project(raw) if self._mapping == 'clip'
                 else self._region.map_box(raw))
            if self._n_told == 0:
                x[0] = self._region.incumbent
            self._raw, self._asked = raw, x
        return self._asked.copy()

    def tell(self, x: ArrayLike, costs: ArrayLike) -> None:
        """Take the costs of the batch the last :meth:`ask` returned.

        Raises
        ------
        TunerError
            No pending ask, a different batch, or wrong cost shape.
        """
        if self._asked is None or self._raw is None:
            msg = 'tell() without a pending ask(); call ask() first'
            raise TunerError(msg)
        arr = np.asarray(x, dtype=float)
        if arr.shape != self._asked.shape or not np.array_equal(arr, self._asked):
            msg = f'tell() got a batch of shape {arr.shape!r} that is not the one asked'
            raise TunerError(msg)
        clean, _ = clean_costs(costs, arr.shape[0])
        self._inner.tell(self._raw, costs)
        self._region.observe(arr, clean)
        i = int(np.argmin(clean))
        if clean[i] < self._best_f or self._n_told == 0:
            self._best_x, self._best_f = arr[i].copy(), float(clean[i])
        self._history.append(self._best_f)
        self._n_told += 1
        self._raw = self._asked = None

    def stop(self, message: str = 'stopped by request') -> None:
        """End the run."""
        self._inner.stop(message)
        self._raw = self._asked = None

    def result(self) -> TuneResult:
        """The best evaluated candidate (``message`` as the method's own).

        Raises
        ------
        TunerError
            Nothing has been evaluated yet.
        """
        inner = self._inner.result()
        return make_result(self.space, self._best_x, self._best_f, inner.nit, inner.nfev,
                           inner.message, self._history)

    # ---------------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict[str, Any]:
        """Strict-JSON checkpoint: the method's own (``inner``), the region, the best.

        ``method`` and ``space`` repeat the inner ones (so a reader that checks them needs
        nothing else); ``nit`` and ``nfev`` are for reading.
        """
        inner = self._inner.state_dict()
        return {
            'version': STATE_VERSION, 'method': inner.get('method', 'ca'),
            'space': inner['space'], 'trust_region': self._region.state_dict(),
            'mapping': self._mapping, 'n_told': self._n_told,
            'best_x': self._best_x.tolist(), 'best_cost': enc(self._best_f),
            'history': [enc(h) for h in self._history],
            'nit': self.nit, 'nfev': self.nfev, 'inner': inner,
        }

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> TrustRegionSolver:
        """Rebuild from :meth:`state_dict` (the inner solver by its method's ``from_state``)."""
        from ca_tuner.optim.methods import solver_from_state

        if not isinstance(state, Mapping) or state.get('version') != STATE_VERSION:
            version = state.get('version') if isinstance(state, Mapping) else None
            msg = f'unsupported checkpoint version {version!r}, expected {STATE_VERSION!r}'
            raise TunerError(msg)
        try:
            inner = solver_from_state(state['inner'])
            region = TrustRegion.from_state(inner.space, state['trust_region'])
            solver = cls(inner, region, mapping=state['mapping'])
            solver._n_told = int(state['n_told'])
            solver._best_x = np.array(state['best_x'], dtype=float).reshape(inner.space.n)
            solver._best_f = dec(state['best_cost'])
            solver._history = [dec(h) for h in state['history']]
        except (KeyError, TypeError, ValueError) as err:
            if isinstance(err, TunerError):
                raise
            msg = f'malformed checkpoint: {err!r}'
            raise TunerError(msg) from err
        return solver


def warm_start_solver(method: str, space: SearchSpace, incumbent: ArrayLike, *,
                      radius: float = DEFAULT_RADIUS, widen: float = DEFAULT_WIDEN,
                      zero_fraction: float = DEFAULT_ZERO_FRACTION,
                      rng: np.random.Generator | int | None = None,
                      **kw: Any) -> TrustRegionSolver:
    """A solver of ``method`` started from ``incumbent``, inside its trust region.

    Every method is seeded with the incumbent, and its first batch lies in the initial region:

    ========  ==================================================================================
    ``ca``    population: the incumbent and ``population - 1`` points uniform in the region
    ``de``    initial population (scipy's ``init``): the incumbent and ``N - 1`` such points
    ``bo``    the first trials (``enqueue_trial``): the incumbent and ``population - 1`` points
    ``cmaes`` the mean is the incumbent, evaluated as the first candidate; ``sigma0`` (unless
              given) a quarter of the region's mean width in the normalised box
    ``random`` every batch uniform in the region in force (``mapping='map'``), the incumbent
              first
    ========  ==================================================================================

    Parameters
    ----------
    method : str
        One of :data:`ca_tuner.optim.methods.METHODS`.
    space : SearchSpace
        Decision variables and bounds.
    incumbent : array_like, shape (n,)
        External units, inside the bounds.
    radius, widen, zero_fraction : float
        Of the :class:`TrustRegion`.
    rng : numpy.random.Generator, int or None
        Randomness source (converted once): the seeding points, then the method.
    **kw
        Keywords of the method's solver (``population``, ``iterations``, ...; not ``x0``).

    Raises
    ------
    TunerError
        An ``x0`` among the keywords, an incumbent outside the bounds, bad region settings.
    """
    from ca_tuner.optim.methods import check_method, make_solver

    method = check_method(method)
    if kw.get('x0') is not None:
        msg = 'a warm start takes its first candidates from the incumbent, not from x0'
        raise TunerError(msg)
    kw.pop('x0', None)
    gen = to_rng(rng)
    region = TrustRegion(space, incumbent, radius=radius, widen=widen,
                         zero_fraction=zero_fraction)
    x_inc = region.incumbent[None, :]
    p = int(kw.get('population', 20))
    mapping: Mapping_ = 'clip'
    if method in ('ca', 'bo'):
        kw['x0'] = np.vstack([x_inc, region.sample(max(0, p - 1), gen)])
    elif method == 'de':
        from ca_tuner.optim.baselines import de_population_size

        n_pop = de_population_size(space, p)
        kw['x0'] = np.vstack([x_inc, region.sample(n_pop - 1, gen)])
    elif method == 'cmaes':
        kw['x0'] = x_inc
        kw['evaluate_x0'] = True
        if kw.get('sigma0') is None:
            ib = space.internal_bounds
            rb = region.internal_bounds()
            width = (rb[:, 1] - rb[:, 0]) / (ib[:, 1] - ib[:, 0])
            kw['sigma0'] = float(min(1.0, max(1e-6, 0.25 * float(np.mean(width)))))
    else:  # random: the box mapped onto the region, batch after batch
        mapping = 'map'
    inner = make_solver(method, space, rng=gen, **kw)
    return TrustRegionSolver(inner, region, mapping=mapping)
