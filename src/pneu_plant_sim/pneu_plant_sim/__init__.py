"""Nonlinear pneumatic servo actuator model (paper eqs 1-6), its linearization (eqs 7-12), and the
plant_sim node.
"""
