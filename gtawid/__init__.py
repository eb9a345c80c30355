"""gtawid: dynamic identification of the gas tungsten arc welding (GTAW) process.

A library and command-line tool that reproduces and extends Zhang, Kovacevic and Wu
(1996): excitation design, an HDF5 experiment store, multi-input moving-average models
with per-channel delays, an exhaustive structure search, and the process analysis
(static gains, relative gains, zeros, inertia, delays).
"""

__version__ = "0.1.0"

INPUTS: tuple[str, ...] = ("current", "arc_length")
"""Canonical input names: welding current (A) and arc length (mm)."""

OUTPUTS: tuple[str, ...] = ("depression", "width")
"""Canonical output names: weld depression h (pixel_y) and top-side width b (pixel_x)."""

CSV_COLUMNS: tuple[str, ...] = ("t",) + INPUTS + OUTPUTS
"""The columns of the paper's CSV log, in the order ``gtawid export`` writes them
(:data:`gtawid.io.logs.CSV_COLUMNS`)."""

UNITS: dict[str, str] = {"t": "s", "current": "A", "arc_length": "mm",
                         "depression": "pixel_y", "width": "pixel_x"}
"""Units of the time axis and of every canonical channel."""
