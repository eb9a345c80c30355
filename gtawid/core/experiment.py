"""Signals of one weld: :class:`Experiment`, the recording every layer passes around.

Rows are channels and columns are time (inputs ``(n_inputs, n)``, outputs
``(n_outputs, n)``), the names travel with the data, and a mask says which output samples
were measured. No I/O: stores and CSV logs are read and written by :mod:`gtawid.io`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gtawid import INPUTS, OUTPUTS, UNITS as PAPER_UNITS
from gtawid.core.model import MAModel
from gtawid.core.process import Process
from gtawid.errors import GtawidError

WELD_UNITS: dict[str, str] = {**PAPER_UNITS, "back_width": "pixel_x"}
"""Units of a weld that records no process: the paper's channels, plus the back-side width
the physics plant measures (pixel_x, like the top-side width)."""


@dataclass(frozen=True, eq=False)
class Experiment:
    """One weld (a recording): inputs, outputs, the measured mask and its condition.

    Parameters
    ----------
    name : str
        Experiment name (a CSV's file stem, or ``"1"``..``"6"`` for the paper's).
    period : float
        Sampling period T in s.
    inputs : ndarray, shape (n_inputs, n)
        Absolute input values: current (A), arc length (mm).
    outputs : ndarray, shape (n_outputs, n)
        Absolute outputs: depression (pixel_y), width (pixel_x); NaN where not measured.
    measured : ndarray of bool, shape (n_outputs, n)
        True where the output sample is a measurement.
    t : ndarray, shape (n,)
        Time in s from arc start.
    input_names, output_names : tuple of str
        Channel names, default :data:`gtawid.INPUTS` and :data:`gtawid.OUTPUTS`.
    condition : mapping
        The welding condition (Table 1 fields: position, gap, argon_flow, ...).
    true_model : MAModel, optional
        For simulated data: the model that generated it (input deviations from
        ``operating_point``).
    operating_point : mapping of str to float
        Input values deviations refer to (A, mm).
    attrs : mapping
        Further metadata (seed, source file, ...).
    process : Process, optional
        The process definition the weld was made under (:mod:`gtawid.core.process`);
        stores record it (the paper's by its absence: the store's reader gives the paper's
        to a weld of its channels that records none). None: unknown (a weld of other
        channels that records none, such as the physics plant's; a CSV log read without
        a process).
    """

    name: str
    period: float
    inputs: np.ndarray
    outputs: np.ndarray
    measured: np.ndarray
    t: np.ndarray
    input_names: tuple[str, ...] = INPUTS
    output_names: tuple[str, ...] = OUTPUTS
    condition: Mapping[str, Any] = field(default_factory=dict)
    true_model: MAModel | None = None
    operating_point: Mapping[str, float] = field(default_factory=dict)
    attrs: Mapping[str, Any] = field(default_factory=dict)
    process: Process | None = None

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.shape[0])

    @property
    def n_measured(self) -> int:
        """Number of samples at which every output is measured."""
        return int(np.asarray(self.measured, dtype=bool).all(axis=0).sum())

    @property
    def units(self) -> dict[str, str]:
        """The unit of each column, by name: the process's, or for a weld that records
        none :data:`WELD_UNITS` (the paper's channels and the physics plant's back
        width)."""
        return self.process.units if self.process is not None else WELD_UNITS

    def input_deviations(self) -> np.ndarray:
        """Inputs minus the operating point, shape (n_inputs, n) (A, mm).

        Raises
        ------
        GtawidError
            The operating point has no value for an input (naming the experiment and
            the input): a missing value is not taken as 0.
        """
        missing = [k for k in self.input_names if k not in self.operating_point]
        if missing:
            raise GtawidError(f"experiment {self.name!r} has no operating point for input "
                              f"{missing[0]!r} (have {sorted(self.operating_point)}); the "
                              "input deviations need one for every input")
        op = np.array([float(self.operating_point[k]) for k in self.input_names])
        return self.inputs - op[:, None]

    def to_frame(self) -> pd.DataFrame:
        """The signals as a frame: columns ``t``, the inputs, the outputs (NaN if missing).

        Examples
        --------
        >>> import numpy as np
        >>> e = Experiment("a", 0.5, np.ones((2, 3)), np.zeros((2, 3)),
        ...                np.ones((2, 3), bool), np.arange(3) * 0.5)
        >>> list(e.to_frame().columns)
        ['t', 'current', 'arc_length', 'depression', 'width']
        """
        import pandas as pd

        outs = np.where(self.measured, self.outputs, np.nan)
        data = {"t": self.t}
        data.update(zip(self.input_names, self.inputs))
        data.update(zip(self.output_names, outs))
        return pd.DataFrame(data)


def check_outputs_measured(experiments, error: type[Exception] = GtawidError) -> None:
    """Refuse an experiment with an output that is never measured (a store of excitation
    designs holds inputs only): there is nothing to fit or estimate. ``error`` names the
    experiment and the output.

    >>> import numpy as np
    >>> e = Experiment("d", 0.5, np.zeros((2, 30)), np.full((2, 30), np.nan),
    ...                np.zeros((2, 30), bool), 0.5 * np.arange(30))
    >>> check_outputs_measured([e])
    Traceback (most recent call last):
    ...
    gtawid.errors.GtawidError: experiment 'd': output 'depression' is never measured (a store of excitation designs holds inputs only: simulate or load the welds first, or leave the experiment out with --experiments)
    """
    for e in experiments:
        for j, o in enumerate(e.output_names):
            if not e.measured[j].any():
                raise error(f"experiment {e.name!r}: output {o!r} is never measured (a "
                            f"store of excitation designs holds inputs only: simulate or "
                            f"load the welds first, or leave the experiment out with "
                            f"--experiments)")
