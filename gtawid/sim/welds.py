"""Simulated welds of any process: a true moving-average model driven by excitation.

The paper's six experiments have their own plant (:mod:`gtawid.sim.ma_plant`, Table 1 and
2); a process of other inputs and outputs (:class:`gtawid.core.process.Process`) is welded
here on a *true model*, an :class:`~gtawid.core.model.MAModel` in the process's channels
(one :class:`~gtawid.core.model.OutputModel` per output, one channel per input)::

    y_o(k) = b0_o + sum_c sum_{j=1..M_oc} c_oc[j-1] * (u_c(k - d_oc - j) - u0_c) + sigma_o e_o(k)

with ``u0`` the process's operating point (inputs before the first sample at it), ``e``
white standard normal noise and ``sigma_o`` the output's ``sigma`` in the model. Outputs
before the process's ``dead_time`` are NaN and not measured.

Welds are numbered ``k = first .. first + N - 1`` and named ``str(k)`` (``"1"`` ..
``"N"`` by default; appending to a store continues after its largest number,
:func:`next_weld`). Each is driven by the excitation given (the same for all), else by its
own design from the process's ``[process.excitation]`` defaults
(:func:`gtawid.sim.excitation.spec_for_process`), drawn from the seed tree's ``WELD``
branch (:func:`gtawid.core.seeds.weld_excitation_stream` ``(seed, k, d)``); weld ``k``'s
noise is :func:`gtawid.core.seeds.noise_stream` ``(seed, k)``. So a weld's data depend
on its number and the seed only, not on how many others are simulated or how it was
reached (weld 7 appended after 1..6 is weld 7 of one run of 12).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from gtawid.core.experiment import Experiment
from gtawid.core.model import MAModel
from gtawid.core.process import Process
from gtawid.core.seeds import noise_stream, weld_excitation_stream
from gtawid.core.validate import check_int
from gtawid.errors import PlantError
from gtawid.sim.excitation import ExcitationSpec, design_excitation, spec_for_process
from gtawid.sim.ma_plant import check_inputs, measure

WELDS: int = 6
"""Welds simulated by default (as many as the paper's Table 1)."""


def next_weld(names: Iterable[str]) -> int:
    """The number of the weld after ``names`` (a store's experiments): one more than the
    largest name that is a decimal integer, 1 when there is none.

    >>> next_weld(["1", "2", "6", "excitation"]), next_weld(["a"]), next_weld([])
    (7, 1, 1)
    """
    return 1 + max((int(n) for n in names if re.fullmatch("[0-9]+", n)), default=0)


def check_truth_model(model: MAModel, process: Process, where: str = "model",
                      noise: bool = True) -> None:
    """Refuse a true model that cannot weld ``process``.

    Its inputs and outputs must be the process's, in its order, and with ``noise``
    every output needs a ``sigma``.

    Raises
    ------
    PlantError
        Naming ``where`` (the file and model), the channels or the output.
    """
    process.check_channels(model.inputs, model.output_names, where, error=PlantError)
    if noise:
        missing = [o for o, m in model.outputs.items() if m.sigma is None]
        if missing:
            raise PlantError(f"{where}: output {missing[0]!r} has no sigma, the standard "
                             f"deviation of its noise ({process.unit(missing[0])}); add "
                             f"it or simulate without noise")


def weld_model(model: MAModel, name: str, where: str = "model") -> MAModel:
    """``model`` with each output's intercept for weld ``name``: a number stays, a
    per-experiment mapping (a pooled model's) gives the weld's own.

    Raises
    ------
    PlantError
        A mapping has no intercept for ``name``.
    """
    outputs = {}
    for o, m in model.outputs.items():
        if isinstance(m.intercept, Mapping):
            if name not in m.intercept:
                raise PlantError(f"{where}: output {o!r} has one intercept per experiment "
                                 f"({', '.join(sorted(m.intercept))}), none for weld "
                                 f"{name!r}; weld only the names it has (fewer welds, or a "
                                 f"new store instead of --append) or use a model with one "
                                 f"intercept")
            m = replace(m, intercept=float(m.intercept[name]))
        outputs[o] = m
    return MAModel(outputs=outputs, experiments=(name,))


def simulate_ma(process: Process, model: MAModel, inputs: Any, *, name: str = "1",
                rng: np.random.Generator | None = None,
                attrs: Mapping[str, Any] | None = None) -> Experiment:
    """One weld of ``process`` on the true model ``model`` (checked by
    :func:`check_truth_model`; intercepts numbers, see :func:`weld_model`).

    Parameters
    ----------
    process : Process
        Inputs, outputs, operating point, permitted range, period and dead time.
    model : MAModel
        The true model, in the process's channels; ``sigma`` of each output the noise.
    inputs : array_like, shape (n_inputs, n)
        The inputs, absolute (input units), sampled at ``process.period``; values outside
        the permitted range warn.
    name : str
        The weld's name.
    rng : numpy.random.Generator, optional
        The noise stream; None: no noise.
    attrs : mapping, optional
        Stored with the weld, besides ``noise`` and ``noise_sigma``.

    Returns
    -------
    Experiment
        ``t = k * period`` (s); outputs NaN and not measured for ``t < dead_time``;
        ``true_model`` the model, ``process`` the process.

    Examples
    --------
    >>> from gtawid.core.model import Channel, OutputModel
    >>> p = Process.from_table({"name": "one", "period": 1.0, "dead_time": 2.0,
    ...     "inputs": [{"name": "u", "symbol": "u", "unit": "V", "description": ""}],
    ...     "outputs": [{"name": "y", "symbol": "y", "unit": "mm", "description": ""}],
    ...     "operating_point": {"u": 2.0}, "permitted_range": {"u": [0.0, 5.0]}})
    >>> m = MAModel({"y": OutputModel({"u": Channel(0, 2, (1.0, 0.5))}, intercept=10.0)})
    >>> e = simulate_ma(p, m, [[2.0, 3.0, 3.0, 3.0, 3.0]])
    >>> e.outputs[0].tolist()[2:], e.n_measured
    ([11.0, 11.5, 11.5], 3)
    """
    check_truth_model(model, process, noise=rng is not None)
    u = check_inputs(inputs, process.input_names, process.permitted_range)
    return _weld(process, model, u, name, rng, attrs or {})


def _weld(process: Process, model: MAModel, u: np.ndarray, name: str,
          rng: np.random.Generator | None, attrs: Mapping[str, Any]) -> Experiment:
    """:func:`simulate_ma` on checked arguments."""
    t = np.arange(u.shape[1]) * process.period
    op = np.array([process.operating_point[c] for c in process.input_names])
    y = model.predict(u - op[:, None])
    sigma = {o: m.sigma for o, m in model.outputs.items()}
    y, measured = measure(t, y, rng, list(sigma.values()), process.dead_time,
                          process.period)
    if not measured.any():
        raise PlantError(f"weld {name!r}: process {process.name!r} measures nothing before "
                         f"its dead_time {process.dead_time:g} s, and the record is "
                         f"{u.shape[1]} samples of {process.period:g} s = "
                         f"{u.shape[1] * process.period:g} s: no output would be measured; "
                         f"give more samples")
    meta = {**attrs, "noise": rng is not None,     # the noise added: none when noiseless
            "noise_sigma": sigma if rng is not None else {o: 0.0 for o in sigma},
            "unmeasured_start": process.dead_time}
    return Experiment(name=name, period=process.period, inputs=u.copy(),
                      outputs=y, measured=measured, t=t,
                      input_names=process.input_names, output_names=process.output_names,
                      true_model=model, operating_point=dict(process.operating_point),
                      attrs=meta, process=process)


def simulate_welds(process: Process, model: MAModel, excitation: Any = None, *,
                   welds: int = WELDS, seed: int = 0, noise: bool = True,
                   spec: ExcitationSpec | None = None, where: str = "model",
                   model_name: str = "general", first: int = 1) -> list[Experiment]:
    """Weld ``welds`` welds ``first`` .. ``first + welds - 1`` (named ``str(k)``) of
    ``process`` on the true ``model``.

    Parameters
    ----------
    process, model
        As :func:`simulate_ma`; the model is checked first (:func:`check_truth_model`).
    excitation : array_like, shape (n_inputs, n), optional
        The inputs of every weld (absolute). Default: each weld its own design of
        ``spec`` (see the module docstring for the streams).
    welds : int, default :data:`WELDS`
        How many welds (>= 1).
    seed : int, default 0
        Seed (>= 0) of the noise and of the designs.
    noise : bool, default True
        Add white noise with each output's ``sigma``.
    spec : ExcitationSpec, optional
        The design; default :func:`~gtawid.sim.excitation.spec_for_process`
        ``(process, seed=seed)``.
    where, model_name : str
        How messages name the model (``"truth.json: model 'general'"``) and the name
        the welds record (``attrs["truth_model"]``).
    first : int, default 1
        The number of the first weld (>= 1): its name, and ``k`` of its streams.

    Returns
    -------
    list of Experiment
        ``attrs`` hold ``source``, ``plant`` (``"ma"``), ``truth_model``, ``seed``,
        ``weld`` (its number k), ``noise``, ``noise_sigma``, ``unmeasured_start`` and, for a
        designed excitation, ``excitation`` (the spec), ``draws`` and ``max_abs_xcorr``.

    Raises
    ------
    PlantError
        A model not of the process (or without sigma with noise), a bad seed, number of
        welds or first weld, excitation of the wrong shape or not finite.
    """
    seed = check_int(seed, "seed", 0, error=PlantError)
    welds = check_int(welds, "welds", 1, error=PlantError)
    first = check_int(first, "first", 1, error=PlantError)
    check_truth_model(model, process, where, noise)
    spec = spec or spec_for_process(process, seed=seed)
    if excitation is not None:
        excitation = check_inputs(excitation, process.input_names, process.permitted_range)
    elif not math.isclose(spec.period, process.period, rel_tol=1e-9):
        raise PlantError(f"spec.period {spec.period:g} s is not the period of process "
                         f"{process.name!r}, {process.period:g} s")
    out = []
    for k in range(first, first + welds):
        name = str(k)
        attrs: dict[str, Any] = {"source": "gtawid.plant", "plant": "ma",
                                 "truth_model": model_name, "seed": seed, "weld": k}
        inputs = excitation
        if inputs is None:
            exc = design_excitation(spec, process,
                                    streams=lambda d, k=k: weld_excitation_stream(seed, k, d))
            inputs = exc.inputs
            attrs.update(excitation=spec.to_dict(), draws=exc.draws,
                         max_abs_xcorr=exc.max_abs_xcorr)
        out.append(_weld(process, weld_model(model, name, where), inputs, name,
                         noise_stream(seed, k) if noise else None, attrs))
    return out
