"""Interval type-2 fuzzy logic library (Gaussian IT2 sets, Karnik-Mendel type reduction, TSK) and
the PD-like IT2-FLC controller node.
"""
