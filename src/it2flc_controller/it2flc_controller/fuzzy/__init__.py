"""The interval type-2 fuzzy system of the controller (paper eqs 13-19, Table 2).

Layers, each importing only those above it: :mod:`.sets` (IT2 Gaussian membership functions),
:mod:`.switch` (the exact switch-point search, numpy), :mod:`.reduce` (type reducers over any
number of rules), :mod:`.rules` (Table 2, firing intervals, the general :class:`IT2FLS`),
:mod:`.compiled` (the controller's five-level fast path, scalar kernel and numpy batch).
"""
