"""Analysis of fitted models: static gains and the RGA, their uncertainty, and the
process dynamics (steps, zeros, inertia, delays; MA against ARX).
"""
