"""The controllers built on the fuzzy system (paper 2.2, Fig. 4, eq 19) and their baselines.

Layers, each importing only those above it: :mod:`.config` (``ControllerConfig``, ranges,
choices, default gains), :mod:`.controller` (the scalar ``Controller`` the node steps),
:mod:`.batch` (``BatchController``, ``B`` members on arrays, numpy reference engine),
:mod:`.fast` (its compiled numba engine, loaded only when numba imports), :mod:`.surface`
(static control surfaces for plots).
"""
