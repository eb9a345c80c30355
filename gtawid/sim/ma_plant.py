"""Emulated welds: the paper's six experiments as plants driven by an excitation (Sec. 8.2).

if TYPE_CHECKING:  # pandas is imported where a frame is built: quick start-up
    import pandas as pd

The plant of experiment k is its Table 2 individual model (both outputs, corrections
applied; ``plant="individual"``) or the general model of Eq. 8 with experiment k's own
intercepts b10, b20 from Table 2 (``plant="general"``). It is driven by the input
deviations from the operating point (zero before the first sample), white Gaussian noise
with the Table 2 sigma of the experiment is added, and outputs before
``paper.unmeasured_start`` (the laser stripe is 20 mm behind the electrode, plus the bead
formation delay) are NaN and marked not measured.

Along the seam (``seam=True``), experiments 4 (varying argon flow, Fig. 6) and 5 (disturbed
heat transfer) follow the profiles of ``[seam]`` in the paper's TOML. ASSUMPTIONS, not the
paper's numbers: the profile value v is piecewise linear in the electrode's travel distance
x = torch_speed * t (mm), and with dv = v(x) - reference each output is::

    y(k) = b0 + sensitivity.intercept * dv(k) + (1 + sensitivity.gain * dv(k)) * y_ma(k)

with ``y_ma`` the moving-average part (intercept excluded). Section 8.3 gives only the
directions, which the TOML's sensitivities follow: less argon, smaller depression and a
slightly wider bead; less heat lost to the fixture, a larger depression and width. With
``seam=False`` (or at the reference) the plant is exactly the stored ``true_model``.

Each experiment's noise comes from its own branch of the seed tree,
:func:`gtawid.core.seeds.noise_stream` ``(seed, index)`` with ``index`` its 1-based position
in Table 1, so its data do not depend on which others are simulated, and never share a
stream with an excitation draw.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from gtawid import INPUTS, OUTPUTS, defaults
from gtawid.errors import GtawidWarning, PlantError
from gtawid.core.model import MAModel
from gtawid.io.paper import Paper, SeamProfile
from gtawid.core.experiment import Experiment
from gtawid.core.process import Process
from gtawid.core.seeds import noise_stream
from gtawid.core.validate import check_choice, check_int

PLANTS: tuple[str, ...] = defaults.PLANTS
"""The plants: each experiment's Table 2 model, or Eq. 8 with its Table 2 intercepts."""


@dataclass(frozen=True, eq=False)
class SeamEffect:
    """What a seam profile does over one record (ASSUMPTION, see the module docstring).

    Attributes
    ----------
    profile : SeamProfile
        The profile and sensitivities from the paper's TOML.
    distance : ndarray, shape (n,)
        Travel distance of the electrode, torch_speed * t (mm).
    value : ndarray, shape (n,)
        The seam variable at each sample (``profile.unit``).
    intercept_shift : ndarray, shape (n_outputs, n)
        Added to b0 (output units).
    gain_scale : ndarray, shape (n_outputs, n)
        Multiplies the moving-average part (1 at the reference).
    """

    profile: SeamProfile
    distance: np.ndarray
    value: np.ndarray
    intercept_shift: np.ndarray
    gain_scale: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """The profile and the per-sample value, shift and scale, as JSON-able lists."""
        return {"profile": self.profile.to_dict(), "value": self.value.tolist(),
                "intercept_shift": dict(zip(OUTPUTS, self.intercept_shift.tolist())),
                "gain_scale": dict(zip(OUTPUTS, self.gain_scale.tolist()))}


def seam_effect(profile: SeamProfile, t: np.ndarray, torch_speed: float) -> SeamEffect:
    """Evaluate ``profile`` at times ``t`` (s) for a torch moving at ``torch_speed`` (mm/s).

    Examples
    --------
    >>> from gtawid.io.paper import load_paper
    >>> paper = load_paper()
    >>> eff = seam_effect(paper.seam["4"], np.array([0.0, 50.0]), paper.torch_speed)
    >>> eff.value.tolist(), eff.intercept_shift[0].tolist()
    ([15.0, 5.0], [0.0, -1.0])
    """
    distance = torch_speed * np.asarray(t, dtype=float)
    value = profile.at(distance)
    dv = value - profile.reference
    sens = [profile.sensitivity[o] for o in OUTPUTS]
    return SeamEffect(profile=profile, distance=distance, value=value,
                      intercept_shift=np.array([s.intercept * dv for s in sens]),
                      gain_scale=np.array([1.0 + s.gain * dv for s in sens]))


def plant_model(paper: Paper, experiment: str, plant: str = defaults.SIMULATE_PLANT) -> MAModel:
    """The model that generates experiment ``experiment``'s data (at the seam reference).

    ``"individual"``: its Table 2 model. ``"general"``: Eq. 8 with the experiment's Table 2
    intercepts and sigmas (the noise is the experiment's, not the pooled residual's).
    """
    own = paper.individual[experiment]
    if plant == "individual":
        return own
    return MAModel(outputs={o: replace(m, intercept=own.outputs[o].intercept_for(None),
                                       sigma=own.outputs[o].sigma)
                            for o, m in paper.general.outputs.items()},
                   experiments=(experiment,))


def check_inputs(inputs: Any, names: Sequence[str],
                 permitted_range: Mapping[str, Sequence[float]]) -> np.ndarray:
    """The inputs (absolute, one row per input ``names``) as a float array, checked: the
    shape, finite values; values outside ``permitted_range`` warn (:class:`GtawidWarning`).

    Raises
    ------
    PlantError
        Not numeric, of the wrong shape, or not finite (naming the input and sample).
    """
    names = tuple(names)
    try:
        u = np.array(inputs, dtype=float)
    except (TypeError, ValueError):
        raise PlantError(f"excitation_inputs must be a numeric array of shape "
                         f"({len(names)}, n), got {type(inputs).__name__}") from None
    if u.ndim != 2 or u.shape[0] != len(names) or u.shape[1] < 1:
        raise PlantError(f"excitation_inputs must have shape ({len(names)}, n) with "
                         f"n >= 1 ({', '.join(names)}, absolute); got {u.shape}")
    bad = np.argwhere(~np.isfinite(u))
    if bad.size:
        c, k = bad[0]
        raise PlantError(f"excitation_inputs: {names[c]} is not finite at sample {k} "
                         f"(0-based): {u[c, k]!r}")
    for name, row in zip(names, u):
        lo, hi = permitted_range[name]
        out = int(np.count_nonzero((row < lo) | (row > hi)))
        if out:
            warnings.warn(f"excitation {name} spans {row.min():g}..{row.max():g}, outside "
                          f"the permitted range [{lo:g}, {hi:g}] at {out} sample(s)",
                          GtawidWarning, stacklevel=3)
    return u


def _check_names(paper: Paper, experiments: Iterable[str | int] | None,
                 what: str = "experiments") -> list[str]:
    """The Table 1 names ``experiments`` (all if None); ``what`` names them in errors."""
    known = list(paper.conditions)
    if experiments is None:
        return known
    if isinstance(experiments, (str, int)):
        experiments = [experiments]
    names: list[str] = []
    for e in experiments:
        name = str(e).strip()
        if name not in known:
            raise PlantError(f"{what} must be names from {', '.join(known)}; "
                             f"got {e!r}")
        if name in names:
            raise PlantError(f"{what} must not repeat; {name!r} is given twice")
        names.append(name)
    if not names:
        raise PlantError(f"{what} must name at least one of {', '.join(known)}; "
                         f"got none")
    return names


def measure(t: np.ndarray, y: np.ndarray, rng: np.random.Generator | None,
            sigma: np.ndarray, unmeasured_start: float, period: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """What the camera records of the noise-free outputs ``y`` (n_outputs, n) at times
    ``t`` (s): with ``rng``, plus white noise of ``sigma`` per output (output units); NaN
    and not measured before ``unmeasured_start`` (s). Returns the outputs and the mask."""
    if rng is not None:
        y = y + rng.standard_normal(y.shape) * np.asarray(sigma, dtype=float)[:, None]
    measured = np.broadcast_to(t >= unmeasured_start - 1e-9 * period, y.shape).copy()
    return np.where(measured, y, np.nan), measured


def simulate_experiment(paper: Paper, experiment: str, inputs: np.ndarray, *,
                        seed: int = 0, plant: str = defaults.SIMULATE_PLANT, seam: bool = True,
                        noise: bool = True) -> Experiment:
    """Emulate one experiment; see :func:`simulate_experiments` (checked arguments)."""
    n = inputs.shape[1]
    t = np.arange(n) * paper.period
    op = np.array([paper.operating_point[i] for i in INPUTS])
    u = inputs - op[:, None]
    model = plant_model(paper, experiment, plant)
    profile = paper.seam.get(experiment) if seam else None
    effect = None if profile is None else seam_effect(profile, t, paper.torch_speed)
    if effect is None:
        y = model.predict(u)
    else:  # the effect's rows follow OUTPUTS, the model's outputs their own order
        row = {o: OUTPUTS.index(o) for o in model.outputs}
        y = np.vstack([m.intercept_for(None) + effect.intercept_shift[row[o]]
                       + effect.gain_scale[row[o]] * m.predict(u, intercept=0.0)
                       for o, m in model.outputs.items()])
    sigma = np.array([m.sigma for m in model.outputs.values()])
    rng = (noise_stream(seed, list(paper.conditions).index(experiment) + 1) if noise
           else None)
    y, measured = measure(t, y, rng, sigma, paper.unmeasured_start, paper.period)
    attrs: dict[str, Any] = {"source": "gtawid.plant", "plant": plant, "seed": seed,
                             "noise": noise,
                             "noise_sigma": dict(zip(model.outputs, sigma.tolist())),
                             "seam": effect is not None,
                             "unmeasured_start": paper.unmeasured_start}
    if effect is not None:
        attrs["seam_profile"] = effect.to_dict()
    return Experiment(name=experiment, period=paper.period, inputs=inputs.copy(),
                      outputs=y, measured=measured, t=t, output_names=tuple(model.outputs),
                      condition=paper.conditions[experiment].to_dict(), true_model=model,
                      operating_point=dict(paper.operating_point), attrs=attrs,
                      process=paper.process)


def simulate_experiments(paper: Paper, excitation_inputs: np.ndarray | None = None, *,
                         seed: int = 0, experiments: Iterable[str | int] | None = None,
                         plant: str = defaults.SIMULATE_PLANT, seam: bool = True,
                         noise: bool = True) -> list[Experiment]:
    """Emulate the paper's experiments, all driven by the same excitation (Fig. 5).

    Parameters
    ----------
    paper : Paper
        From :func:`gtawid.io.paper.load_paper`.
    excitation_inputs : ndarray, shape (2, n), optional
        Current (A) and arc length (mm), absolute, sampled at ``paper.period``. Default:
        ``design_excitation(ExcitationSpec(seed=seed, samples=paper.samples,
        period=paper.period), paper)``. Values outside the permitted range warn.
    seed : int, default 0
        Seed (>= 0) of the noise (and of the default excitation).
    experiments : iterable of str, optional
        Names from Table 1 (``"1"``..``"6"``), all by default, in the order given.
    plant : {"individual", "general"}, default "individual"
        Table 2 models, or Eq. 8 with each experiment's Table 2 intercepts.
    seam : bool, default True
        Apply the seam profiles (experiments 4 and 5; ASSUMPTIONS, module docstring).
    noise : bool, default True
        Add white Gaussian noise with the experiment's Table 2 sigma (pixel_y, pixel_x).

    Returns
    -------
    list of Experiment
        ``t = k * period`` (s); outputs NaN and not measured for
        ``t < paper.unmeasured_start``; ``true_model`` the plant at the seam reference
        (``intercept`` b0, ``sigma`` the noise level); ``attrs`` hold ``plant``, ``seed``,
        ``noise``, ``noise_sigma``, ``seam`` and, where a profile acts,
        ``seam_profile`` (:meth:`SeamEffect.to_dict`).

    Raises
    ------
    PlantError
        Unknown or repeated experiment, unknown plant, bad seed, or excitation of the
        wrong shape or not finite.

    Examples
    --------
    >>> from gtawid.io.paper import load_paper
    >>> paper = load_paper()
    >>> u = np.tile([[120.0], [3.0]], 200)   # the operating point throughout
    >>> e, = simulate_experiments(paper, u, experiments=["1"], noise=False)
    >>> e.n, e.n_measured, float(e.outputs[0, -1])
    (200, 179, 8.0)
    """
    check_choice(plant, "plant", PLANTS, error=PlantError)
    names, u = checked_run(paper, excitation_inputs, seed, experiments, paper.period)
    return [simulate_experiment(paper, k, u, seed=int(seed), plant=plant, seam=bool(seam),
                                noise=bool(noise)) for k in names]


def checked_run(paper: Paper, excitation_inputs: Any, seed: Any,
                experiments: Iterable[str | int] | None, period: float,
                names_from: str = "experiments") -> tuple[list[str], np.ndarray]:
    """The checked Table 1 names and inputs (2, n) of a simulated run (any plant).

    ``excitation_inputs`` None: the designed excitation of ``seed`` sampled at ``period``;
    ``names_from`` names ``experiments`` in errors (an option, ``--condition``).

    Raises
    ------
    PlantError
        A bad seed, an unknown or repeated name, inputs of the wrong shape or not finite.
    """
    seed = check_int(seed, "seed", 0, error=PlantError)
    names = _check_names(paper, experiments, names_from)
    if excitation_inputs is None:
        from gtawid.sim.excitation import ExcitationSpec, design_excitation

        spec = ExcitationSpec(seed=int(seed), samples=paper.samples, period=period)
        excitation_inputs = design_excitation(spec, paper).inputs
    return names, check_inputs(excitation_inputs, INPUTS, paper.permitted_range)


def excitation_inputs(e: Experiment, source: Paper | Process, where: str = "excitation"
                      ) -> np.ndarray:
    """The inputs (n_inputs, n) of an excitation recording, checked for the plant.

    ``source`` is the paper (its inputs :data:`gtawid.INPUTS` and period) or a process.

    Raises
    ------
    PlantError
        Its period is not the paper's (the process's) or its inputs are not the paper's
        (the process's) inputs (``where`` names the source in the message).
    """
    if isinstance(source, Paper):
        period, names, whose = source.period, INPUTS, "the paper's period"
    else:
        period, names = source.period, source.input_names
        whose = f"the period of process {source.name!r},"
    if not math.isclose(e.period, period, rel_tol=1e-9):
        raise PlantError(f"{where}: experiment {e.name!r} is sampled every {e.period:g} s; "
                         f"the plant needs {whose} {period:g} s")
    if tuple(e.input_names) != tuple(names):
        raise PlantError(f"{where}: experiment {e.name!r} has inputs {list(e.input_names)}, "
                         f"expected {list(names)}")
    return e.inputs


def summary_frame(experiments: Sequence[Experiment]) -> pd.DataFrame:
    """One row per experiment: name, condition, samples, measured samples and, per
    output, the min and max of its measured values (output units)."""
    rows = []
    for e in experiments:
        row: dict[str, Any] = {
            "experiment": e.name,
            "condition": ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                                   for k, v in e.condition.items()) or "-",
            "samples": e.n, "measured": e.n_measured}
        for o, y, m in zip(e.output_names, e.outputs, e.measured):
            vals = y[m]
            row[f"{o}_min"] = float(vals.min()) if vals.size else math.nan
            row[f"{o}_max"] = float(vals.max()) if vals.size else math.nan
        rows.append(row)
    import pandas as pd

    return pd.DataFrame(rows)
