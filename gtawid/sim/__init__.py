"""Simulation: excitation design and its persistence of excitation, and the plants
(the paper's MA models; the physics plant and the closed loop join here).
"""
