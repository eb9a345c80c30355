"""Simulation: excitation design and its persistence of excitation, and the plants
(the paper's MA models; welds of any process on a true MA model, :mod:`gtawid.sim.welds`;
the physics plant and the closed loop join here).
"""
