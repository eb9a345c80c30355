"""A same-sample (lag 0) input term for the searched classes: ``fit --min-lag 0``.

gtawid's channels act from lag ``d + 1`` (:mod:`gtawid.core.model`); ``min_lag = 0`` lets
the first lag that acts be 0 (a channel delay of -1, MATLAB's ``nk = 0``: direct
feedthrough, the ``D`` matrix of a state-space model). The structure search kernel
(:mod:`gtawid.ident.search`) is not changed: a lag-0 term of ``u`` is a lag-1 term of ``u``
advanced by one sample, ``u'(k) = u(k + 1)``. So the search and fit run, as for
``min_lag = 1``, on the experiments with their inputs advanced (:func:`advance`; the
outputs keep their sample indices, the last sample is dropped) on a grid of one delay more
(:func:`search_settings`: delays 0 .. max_delay + 1 there are -1 .. max_delay here), and
the fit is moved back (:func:`from_advanced`: every channel's delay one less). The
search record of ``models.json`` is said in the delays of the model
(:func:`search_record`).

This module owns that mapping; :func:`gtawid.ident.identify.identify` calls it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from gtawid.core.experiment import Experiment
from gtawid.ident.fit import OutputFit

MIN_LAGS = (0, 1)
"""The first lags a fit may allow (``--min-lag``, ``[process.search] min_lag``): 1 (the
paper's, every default) or 0 (a same-sample term)."""


def advance(exp: Experiment) -> Experiment:
    """``exp`` with its inputs advanced by one sample: ``u'(k) = u(k + 1)`` beside
    ``y(k)``, ``k = 0 .. n-2`` (the last sample dropped), so that lag ``m`` of ``u'`` is
    lag ``m - 1`` of ``u``."""
    return dataclasses.replace(exp, inputs=exp.inputs[:, 1:], outputs=exp.outputs[:, :-1],
                               measured=exp.measured[:, :-1], t=exp.t[:-1])


def search_settings(settings: Any) -> Any:
    """The :class:`~gtawid.ident.identify.Settings` the search runs with on advanced
    experiments: ``min_lag`` 1 and one delay more (``max_delay + 1``), so that the delays
    ``-1 .. max_delay`` are searched."""
    from gtawid.ident.search import Grid

    grid = Grid(settings.grid.max_delay + 1, settings.grid.max_order)
    return dataclasses.replace(settings, grid=grid, min_lag=1)


def from_advanced(fit: OutputFit) -> OutputFit:
    """A fit made on advanced experiments (:func:`advance`) as a model of the experiments
    themselves: every channel's delay one less (the structure and the model); the rows,
    residuals and parameters are the same."""
    structure = {u: (d - 1, m) for u, (d, m) in fit.structure.items()}
    chans = {u: dataclasses.replace(c, delay=c.delay - 1)
             for u, c in fit.model.channels.items()}
    return dataclasses.replace(fit, structure=structure,
                               model=dataclasses.replace(fit.model, channels=chans))


def kernel_record(kernel: Mapping | None) -> dict | None:
    """A fir-kernel's ``kernel`` entry made on advanced experiments, its ``delays`` one
    less."""
    if kernel is None:
        return None
    return {**kernel, "delays": {u: d - 1 for u, d in kernel["delays"].items()}}


def search_record(d: Mapping) -> dict:
    """The ``search`` entry of ``models.json`` (``SearchResult.to_dict``) of a search on
    advanced experiments, in the delays of the model: ``max_delay``, ``max_lag``, the
    structure and the ``d_<input>`` of the top rows one less, and ``min_lag: 0``."""
    out = dict(d)
    out["max_delay"], out["max_lag"] = d["max_delay"] - 1, d["max_lag"] - 1
    out["min_lag"] = 0
    out["structure"] = {u: {**s, "delay": s["delay"] - 1} for u, s in d["structure"].items()}
    out["top"] = [{k: v - 1 if k.startswith("d_") else v for k, v in row.items()}
                  for row in d["top"]]
    out["tests"] = [{**t, **{k: _earlier(t[k]) for k in ("from", "to") if k in t}}
                    for t in d.get("tests", [])]
    return out


def _earlier(flat: list) -> list:
    """A flat structure ``[d1, M1, d2, M2, ..]`` (an ARX one ``[na, d1, M1, ..]``) with
    every delay one less."""
    first = len(flat) % 2
    return [v - 1 if j >= first and (j - first) % 2 == 0 else v
            for j, v in enumerate(flat)]
