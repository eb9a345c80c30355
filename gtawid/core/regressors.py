"""Lagged regressors, built per experiment and stacked (no lag crosses a recording).

For an output of experiment ``e`` the scored samples are the ``k`` at which the longest lag
of the grid exists (``k >= max_lag``) and the output is measured. At each such ``k`` the
regressor row holds, for every input channel ``c`` and lag ``m = 1..max_lag``::

    lags[row, c, m-1] = u_c(k - m)            (u in deviation from the operating point)

Rows of several experiments are stacked; ``group[row]`` says which experiment a row is
from, so that pooled models can carry one intercept per experiment. A structure
``(delay d, order M)`` of channel ``c`` selects the contiguous columns ``m = d+1 .. d+M``.
Built with ``first_lag=0`` the lags are ``m = 0 .. max_lag`` (``lags[row, c, m]``), so that
a same-sample channel (delay -1, :data:`gtawid.core.model.FEEDTHROUGH_DELAY`) can be fitted.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gtawid.errors import SearchError
from gtawid.core.experiment import Experiment


def lag_matrix(x: np.ndarray, lags: Sequence[int], rows: np.ndarray) -> np.ndarray:
    """Lagged copies of one signal: ``out[r, j] = x[rows[r] - lags[j]]``.

    Parameters
    ----------
    x : ndarray, shape (n,)
        One signal of one experiment.
    lags : sequence of int
        Lags in samples (>= 0).
    rows : ndarray of int
        Sample indices ``k``; every ``k - lag`` must be >= 0.

    Examples
    --------
    >>> lag_matrix(np.arange(5.0), [1, 2], np.array([2, 4]))
    array([[1., 0.],
           [3., 2.]])
    """
    rows = np.asarray(rows, dtype=int)
    idx = rows[:, None] - np.asarray(lags, dtype=int)[None, :]
    if idx.size and idx.min() < 0:
        raise ValueError("a lag reaches before the first sample")
    return np.asarray(x, dtype=float)[idx]


def scored_rows(exp: Experiment, output: str, max_lag: int) -> np.ndarray:
    """The samples ``k`` of ``exp`` scored for ``output``: ``k >= max_lag`` and measured."""
    j = exp.output_names.index(output)
    k = np.arange(max_lag, exp.n)
    ok = exp.measured[j, max_lag:] & np.isfinite(exp.outputs[j, max_lag:])
    return k[ok]


@dataclass(frozen=True, eq=False)
class LaggedData:
    """Stacked lagged regressors of one output over one or more experiments.

    Attributes
    ----------
    output : str
        Output name.
    inputs : tuple of str
        Input channel names.
    experiments : tuple of str
        Experiment names, indexed by ``group``.
    y : ndarray, shape (N,)
        Output at the scored samples (output units).
    lags : ndarray, shape (N, n_inputs, max_lag)
        ``lags[r, c, m-1] = u_c(k_r - m)``, input deviations (A, mm).
    group : ndarray of int, shape (N,)
        Experiment index of each row.
    rows : ndarray of int, shape (N,)
        Sample index ``k`` of each row within its experiment.
    max_lag : int
        Longest lag available (samples).
    measured : tuple of ndarray of int
        Per experiment, every sample ``k`` at which the output is measured (whatever the
        lag), to count the samples a smaller grid would score.
    first_lag : int
        The lag of column 0 of ``lags``: 1, or 0 (then ``lags[r, c, m] = u_c(k_r - m)``,
        ``max_lag + 1`` columns).
    """

    output: str
    inputs: tuple[str, ...]
    experiments: tuple[str, ...]
    y: np.ndarray
    lags: np.ndarray
    group: np.ndarray
    rows: np.ndarray
    max_lag: int
    measured: tuple[np.ndarray, ...] = ()
    first_lag: int = 1

    def scored_count(self, max_lag: int) -> int:
        """Samples a grid whose longest lag is ``max_lag`` would score."""
        return int(sum(np.count_nonzero(k >= max_lag) for k in self.measured))

    @property
    def n(self) -> int:
        return int(self.y.shape[0])

    def columns(self, structure: Mapping[str, tuple[int, int]]) -> np.ndarray:
        """The regressor columns of a structure ``{input: (delay, order)}``, in input order."""
        blocks = []
        for c, name in enumerate(self.inputs):
            d, m = structure[name]
            if d + m > self.max_lag:
                raise SearchError(f"{name}: delay {d} + order {m} exceeds the "
                                  f"longest lag built, {self.max_lag}")
            start = d + 1 - self.first_lag
            if start < 0:
                raise SearchError(f"{name}: delay {d} acts from lag {d + 1}, before the "
                                  f"first lag built, {self.first_lag}")
            blocks.append(self.lags[:, c, start:start + m])
        return np.hstack(blocks)

    def offset_matrix(self) -> np.ndarray:
        """One-hot experiment indicator columns, shape (N, n_experiments)."""
        z = np.zeros((self.n, len(self.experiments)))
        z[np.arange(self.n), self.group] = 1.0
        return z


def stack(experiments: Sequence[Experiment], output: str, max_lag: int,
          first_lag: int = 1) -> LaggedData:
    """Build :class:`LaggedData` for ``output`` over ``experiments`` (rows stacked), the
    lags ``first_lag .. max_lag`` (``first_lag`` 1, or 0 for a same-sample channel).

    Raises
    ------
    SearchError
        No experiments, the output is missing, or inputs differ between experiments.
    """
    if not experiments:
        raise SearchError("no experiments to fit")
    inputs = experiments[0].input_names
    ys, ls, gs, rs, ms = [], [], [], [], []
    for g, exp in enumerate(experiments):
        if exp.input_names != inputs:
            raise SearchError(f"experiment {exp.name!r} has inputs {list(exp.input_names)}, "
                              f"expected {list(inputs)}")
        if output not in exp.output_names:
            raise SearchError(f"experiment {exp.name!r} has no output {output!r}")
        k = scored_rows(exp, output, max_lag)
        ms.append(scored_rows(exp, output, 0))
        u = exp.input_deviations()
        if not np.all(np.isfinite(u)):
            raise SearchError(f"experiment {exp.name!r}: inputs contain NaN")
        lag_idx = np.arange(first_lag, max_lag + 1)
        ls.append(np.stack([lag_matrix(u[c], lag_idx, k) for c in range(len(inputs))],
                           axis=1) if k.size else np.zeros((0, len(inputs), lag_idx.size)))
        ys.append(exp.outputs[exp.output_names.index(output), k])
        gs.append(np.full(k.size, g))
        rs.append(k)
    return LaggedData(output=output, inputs=tuple(inputs),
                      experiments=tuple(e.name for e in experiments),
                      y=np.concatenate(ys), lags=np.concatenate(ls),
                      group=np.concatenate(gs).astype(int),
                      rows=np.concatenate(rs).astype(int), max_lag=max_lag,
                      measured=tuple(ms), first_lag=first_lag)
