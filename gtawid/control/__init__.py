"""Predictive control of the process (Section 8): GPC and DMC, decoupling, the closed loop."""
