"""Belief space of the cultural algorithm (paper 2.2.2, steps C, D and H).

*Situational knowledge*: the best individual seen so far ``s`` and its cost. *Normative
knowledge*: per variable j an interval ``[l_j, u_j]`` with the costs ``L_j``, ``U_j`` of the
individuals that set its bounds, starting as the box with ``L = U = +inf``. The accepted
individuals update it in order of increasing cost ``f`` by the Chung-Reynolds rules::

    if x_j <= l_j or f < L_j:  l_j, L_j = x_j, f
    if x_j >= u_j or f < U_j:  u_j, U_j = x_j, f

Its influence (step D) moves each parent by ``z = alpha * size_j * N(0, 1)``, ``size_j =
u_j - l_j``: with probability ``beta`` towards ``s`` (situational), otherwise into the interval
(normative). All values are internal coordinates of the search space (the module docstring of
:mod:`ca_tuner.optim.ca` states the full rules).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ca_tuner.optim.checkpoint import dec, enc

__all__ = ['BeliefSpace']


class BeliefSpace:
    """Situational and normative knowledge over a box ``[lo, hi]`` (internal coordinates).

    Attributes
    ----------
    s_x, s_f : ndarray (n,), float
        Best individual so far (NaN before the first update) and its cost.
    l, u : ndarray (n,)
        Normative interval per variable.
    L, U : ndarray (n,)
        Costs of the individuals that set ``l`` and ``u`` (+inf initially).
    """

    def __init__(self, lo: NDArray[np.float64], hi: NDArray[np.float64]) -> None:
        n = lo.shape[0]
        self.s_x = np.full(n, math.nan)
        self.s_f = math.inf
        self.l = lo.copy()
        self.u = hi.copy()
        self.L = np.full(n, math.inf)
        self.U = np.full(n, math.inf)

    def update(self, pop: NDArray[np.float64], cost: NDArray[np.float64],
               n_accept: int) -> None:
        """Step H: situational and normative knowledge from the ``n_accept`` best of ``pop``."""
        order = np.argsort(cost, kind='stable')[:n_accept]
        best = order[0]
        if cost[best] < self.s_f or not np.all(np.isfinite(self.s_x)):
            self.s_x = pop[best].copy()
            self.s_f = float(cost[best])
        for i in order:
            x, f = pop[i], cost[i]
            low = (x <= self.l) | (f < self.L)
            self.l = np.where(low, x, self.l)
            self.L = np.where(low, f, self.L)
            up = (x >= self.u) | (f < self.U)
            self.u = np.where(up, x, self.u)
            self.U = np.where(up, f, self.U)

    def influence(self, pop: NDArray[np.float64], rng: np.random.Generator, alpha: float,
                  beta: float, min_width: NDArray[np.float64]) -> NDArray[np.float64]:
        """Step D: one offspring per parent (rows of ``pop``), before the bounds are applied.

        Draws ``standard_normal((p, n))`` then ``random((p, n))`` from ``rng``.
        """
        p, n = pop.shape
        size = np.maximum(self.u - self.l, min_width)
        z = alpha * size * rng.standard_normal((p, n))
        situational = rng.random((p, n)) < beta
        x = pop
        direction = np.where(
            situational,
            np.sign(self.s_x - x),
            np.where(x < self.l, 1.0, np.where(x > self.u, -1.0, 0.0)),
        )
        return x + np.where(direction == 0.0, z, direction * np.abs(z))

    def snapshot(self) -> dict[str, NDArray[np.float64] | float]:
        """Copy: ``situational_x``, ``situational_cost``, ``lower``, ``upper``, ``lower_cost``,
        ``upper_cost``."""
        return {'situational_x': self.s_x.copy(), 'situational_cost': self.s_f,
                'lower': self.l.copy(), 'upper': self.u.copy(),
                'lower_cost': self.L.copy(), 'upper_cost': self.U.copy()}

    def state(self) -> dict[str, Any]:
        """The checkpoint entry ``belief`` (strict JSON: +inf and NaN as None)."""
        return {
            'situational_x': [None if math.isnan(v) else float(v) for v in self.s_x],
            'situational_cost': enc(self.s_f),
            'lower': self.l.tolist(), 'upper': self.u.tolist(),
            'lower_cost': [enc(v) for v in self.L],
            'upper_cost': [enc(v) for v in self.U],
        }

    def load_state(self, belief: Mapping[str, Any]) -> None:
        """Set the knowledge from a :meth:`state` entry (KeyError/TypeError/ValueError if bad)."""
        self.s_x = np.array([math.nan if v is None else v
                             for v in belief['situational_x']], dtype=float)
        self.s_f = dec(belief['situational_cost'])
        self.l = np.array(belief['lower'], dtype=float)
        self.u = np.array(belief['upper'], dtype=float)
        self.L = np.array([dec(v) for v in belief['lower_cost']], dtype=float)
        self.U = np.array([dec(v) for v in belief['upper_cost']], dtype=float)
