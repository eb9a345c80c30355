"""Closed-loop runs by name: plant, scenario and controller, and the table over seeds.

``plant`` names: ``individual:N`` (experiment N's model of the models file, or Table 2),
``general`` (the general model with the mean of its intercepts), ``general:N`` (with
experiment N's intercepts), ``physics`` or ``physics:N`` (the physics plant of
:mod:`gtawid.sim.physics` under welding condition N, default 1), ``blend:A>B@T1-T2``
(experiment A's individual model blended into B's between T1 and T2 s,
:mod:`gtawid.sim.blended`). The controller's a priori
model is always the general model (mean intercepts; sigma its residual sigma); the default
setpoints are its outputs at the operating point, and the a priori initial inputs those
its static gains say reach the setpoints (:func:`a_priori_inputs`; the operating point for
the default setpoints). Noise: replicate r of seed S draws from
``numpy.random.SeedSequence(S).spawn(r + 1)[r]``; every controller meets the same noise on
the same plant and scenario (common random numbers). The table may hold the open loop
(:data:`OPEN_LOOP`, the a priori inputs held) beside the controllers, and marks the cells
out of reach (:func:`reach`, the rule the penetration study applies too): there no best
controller is named (:func:`best_controllers`).

Any process (:class:`~gtawid.core.process.Process`, default the paper's): the loop
manipulates its inputs within their permitted ranges about its operating point and
controls its outputs (as many as it has inputs, for the a priori inputs and the pairing);
its period and dead time (the open-loop start) apply. The physics plant and the
disturbance scenarios are the paper's welds: with another process only the MA plants
(``individual:N``, ``general[:N]``) and scenario ``none`` run (:func:`check_loop_process`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pandas as pd

from gtawid import INPUTS, OUTPUTS, defaults
from gtawid.control.closed_loop import ClosedLoopRun, back_width_metrics, run_closed_loop
from gtawid.control.controllers import CONTROLLERS, Settings, default_horizons, make_controller
from gtawid.control.predictive import Constraints, FIRModel
from gtawid.core.model import MAModel, ModelSet
from gtawid.core.process import Process
from gtawid.errors import ControlError, GtawidError
from gtawid.io.paper import Paper
from gtawid.io.process import is_default_process, process_entry
from gtawid.sim.plants import MAPlant
from gtawid.sim.scenarios import (FaultySensor, Scenario, load_scenarios,
                                  scenario as get_scenario)


@dataclass(frozen=True, eq=False)
class Models:
    """The models a run uses: individual ones by experiment and the general model."""

    individual: Mapping[str, MAModel]
    general: MAModel
    source: str

    @classmethod
    def from_paper(cls, paper: Paper) -> "Models":
        """Table 2 and Eq. 8 (sigma: Eq. 8's root variances)."""
        gen = MAModel({o: replace(m, sigma=paper.general_sigma[o])
                       for o, m in paper.general.outputs.items()}, paper.general.experiments)
        return cls(dict(paper.individual), gen, "paper (Table 2, Eq. 8)")

    @classmethod
    def from_set(cls, models: ModelSet, source: str) -> "Models":
        if "general" not in models.models:
            raise ControlError(f"{source}: the models file has no 'general' model "
                               f"(write it with gtawid fit)")
        # an ARX model runs in its moving-average form (MAModel.as_fir: B/A until
        # settled, levels b0 / A(1)), so that plants, priors and intercepts are MA's
        ind = {k: v.as_fir() for k, v in models.models.items() if k != "general"}
        return cls(ind, models.models["general"].as_fir(), source)

    def intercepts(self) -> np.ndarray:
        """The a priori b0 per output: the mean of the general model's per-experiment
        intercepts; for a single intercept (Eq. 8 as printed: h' = h - b10, no b0 of
        its own), the mean of the listed experiments' individual intercepts when they
        are all known, else that intercept."""
        out = []
        for o in self.general.output_names:
            icpt = self.general.outputs[o].intercept
            exps = [e for e in self.general.experiments if e in self.individual]
            if isinstance(icpt, Mapping):
                out.append(float(np.mean(list(icpt.values()))))
            elif exps and len(exps) == len(self.general.experiments):
                out.append(float(np.mean([self.individual[e].outputs[o].intercept_for(None)
                                          for e in exps])))
            else:
                out.append(float(icpt))
        return np.array(out)

    def prior(self) -> tuple[FIRModel, np.ndarray]:
        """The a priori model (b0 of :meth:`intercepts`) and its residual sigma per output."""
        fir = replace(FIRModel.from_model(self.general), intercept=self.intercepts())
        sigma = np.array([self.general.outputs[o].sigma or 1.0
                          for o in self.general.output_names])
        return fir, sigma


PLANT_KINDS = ("individual", "general", "physics", "blend")


def plant_names(models: Models, physics: bool | None = None) -> list[str]:
    """Every plant of ``--all``: each individual model, the general model, and the physics
    plant when it is installed (``physics=None``) or asked for."""
    names = [f"individual:{k}" for k in models.individual] + ["general"]
    if physics is None:
        physics = physics_available()
    return names + (["physics"] if physics else [])


def physics_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("gtawid.sim.physics") is not None


def make_plant(name: str, models: Models, paper: Paper, scenario: Scenario, *, seed,
               n_samples: int, noise: bool = True, process: Process):
    """The stepping plant called ``name`` (module docstring) under ``scenario``; the MA
    plants step ``process``'s inputs (the paper's: ``paper.process``)."""
    kind, _, arg = str(name).partition(":")
    if kind not in PLANT_KINDS:
        raise ControlError(f"plant must be individual:N, general[:N], physics[:N] or "
                           f"blend:A>B@T1-T2; got {name!r}")
    if kind == "blend":
        from gtawid.sim.blended import BlendedPlant, parse_blend

        a, b, t1, t2 = parse_blend(arg)
        missing = [e for e in (a, b) if e not in models.individual]
        if missing:
            raise ControlError(f"plant {name!r}: no individual model {missing[0]!r} in "
                               f"{models.source} to blend (have "
                               f"{', '.join(models.individual) or 'none'})")
        ends = [make_plant(f"individual:{e}", models, paper, scenario, seed=None,
                           n_samples=n_samples, noise=False, process=process)
                for e in (a, b)]
        sigma = [[models.individual[e].outputs[o].sigma or 0.0
                  for o in models.individual[e].output_names] for e in (a, b)]
        return BlendedPlant(*ends, t1, t2, sigma=sigma, seed=seed, noise=noise)
    if kind == "individual":
        if arg not in models.individual:
            have = ", ".join(models.individual) or "none: it has only the general model"
            raise ControlError(f"plant {name!r}: no individual model {arg!r} in "
                               f"{models.source} (have {have})")
        return MAPlant(models.individual[arg], paper, scenario=scenario,
                       n_samples=n_samples, seed=seed, noise=noise, process=process)
    if kind == "general":
        icpt = models.intercepts()
        if arg:
            try:
                icpt = [models.general.outputs[o].intercept_for(arg) if isinstance(
                    models.general.outputs[o].intercept, Mapping)
                    else models.individual[arg].outputs[o].intercept_for(None)
                    for o in models.general.output_names]
            except (KeyError, GtawidError):     # no such weld, or no intercept for it
                raise ControlError(f"plant {name!r}: no intercepts of experiment {arg!r} "
                                   f"in {models.source}") from None
        return MAPlant(models.general, paper, intercept=icpt, scenario=scenario,
                       n_samples=n_samples, seed=seed, noise=noise, process=process)
    if not physics_available():
        raise ControlError("plant 'physics' needs gtawid.sim.physics, which this "
                           "installation does not have")
    from gtawid.sim.physics import PhysicsPlant

    return PhysicsPlant(condition=arg or "1",
                        disturbances=scenario.physics_disturbances(n_samples, paper.period),
                        n_samples=n_samples, seed=seed, noise=noise)


SETPOINT_REACH = 10.0
"""How far beyond the a priori reachable range a setpoint may lie, in spans of that range
(:func:`check_setpoint`): a plausibility guard (a typo, a wrong unit, 1e300), not a
statement of what the loop can reach; a setpoint the model cannot reach but within it
runs, with a warning (:func:`a_priori_inputs`), the inputs at their bounds."""


def check_setpoint(fir: FIRModel, setpoint: np.ndarray, op: np.ndarray, lo: np.ndarray,
                   hi: np.ndarray, manipulated: Sequence[int], process: Process) -> None:
    """Refuse an implausible setpoint: one farther than :data:`SETPOINT_REACH` spans
    beyond the range the a priori model's static gains reach with the manipulated inputs
    inside their permitted ranges ``[lo, hi]`` about ``op`` (the paper's: h 3.89..14.02
    pixel_y, b 112.6..172.6 pixel_x). Its errors would dwarf every metric, or overflow."""
    m = list(manipulated)
    phi = fir.static_gain()[:, m]
    ends = phi * (lo[m] - op[m]), phi * (hi[m] - op[m])
    low = fir.intercept + np.minimum(*ends).sum(axis=1)
    high = fir.intercept + np.maximum(*ends).sum(axis=1)
    span = high - low
    for o, v in enumerate(process.outputs):
        if not low[o] - SETPOINT_REACH * span[o] <= setpoint[o] \
                <= high[o] + SETPOINT_REACH * span[o]:
            raise ControlError(
                f"setpoint (--setpoint) {setpoint[o]:g} of {v.name} ({v.symbol}* {v.unit}) "
                f"is implausible: the a priori model reaches {low[o]:.4g}..{high[o]:.4g} "
                f"with the manipulated inputs in their permitted ranges; a setpoint more than "
                f"{SETPOINT_REACH:g} times that span ({span[o]:.4g}) beyond it is refused")


def a_priori_inputs(fir: FIRModel, setpoint: np.ndarray, op: np.ndarray, lo: np.ndarray,
                    hi: np.ndarray, manipulated: Sequence[int], pairing: Sequence[int]
                    ) -> np.ndarray:
    """The initial inputs (A, mm) the a priori model says reach the setpoints in steady
    state (the paper's "initial welding parameters"): ``Phi_p du = r_p - b0_p`` over the
    manipulated inputs and their paired outputs, clipped to the permitted range; the
    other inputs stay at the operating point."""
    phi = fir.static_gain()
    m = list(manipulated)
    rows = [pairing[c] for c in m]
    du = np.linalg.solve(phi[np.ix_(rows, m)], (setpoint - fir.intercept)[rows])
    u = op.astype(float).copy()
    u[m] = np.clip(op[m] + du, lo[m], hi[m])
    if not np.allclose(u[m], op[m] + du):
        import warnings

        from gtawid.errors import GtawidWarning

        warnings.warn(f"setpoint {setpoint.tolist()}: the a priori model reaches it only "
                      f"with inputs {(op[m] + du).round(4).tolist()}, outside the permitted "
                      f"range; the inputs start clipped to it, and the setpoint may not be "
                      f"reached", GtawidWarning, stacklevel=2)
    return u


def rga_pairing(model: MAModel) -> list[int]:
    """The output paired with each input by Bristol's rule on the model's static gains
    (i -> h, l -> b for the paper's general model)."""
    from gtawid.analysis.gains import pairing, relative_gain_array

    phi = model.static_gain()
    out = [0] * phi.shape[1]
    for o, c in pairing(relative_gain_array(phi), phi).assignment:
        out[c] = o
    return out


def replicate_seed(seed: int, replicate: int) -> np.random.SeedSequence:
    """Replicate ``replicate`` (0-based) of ``seed``: a spawned child of its SeedSequence."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ControlError(f"seed must be an int >= 0, got {seed!r}")
    return np.random.SeedSequence(int(seed)).spawn(replicate + 1)[replicate]


OPEN_LOOP = "open-loop"
"""The open loop as a controller name of :func:`control_run` and a row of
:func:`control_table`: the a priori inputs held over the whole seam
(:class:`~gtawid.control.penetration.OpenLoop` around ``fixed``, as in the penetration
study)."""


def control_run(plant: str, scenario: str, controller: str, *, paper: Paper,
                models: Models, settings: Settings = Settings(), seed: int = 0,
                replicate: int = 0, setpoint: Sequence[float] | None = None,
                noise: bool = True, scenarios: Mapping[str, Scenario] | None = None,
                process: Process, wrap=None, faults: Sequence[str] = (),
                bb: Mapping[str, float] | None = None) -> ClosedLoopRun:
    """One closed-loop run of ``controller`` on ``plant`` under ``scenario``.

    Parameters
    ----------
    plant, scenario, controller : str
        Names (module docstring; :data:`~gtawid.control.controllers.CONTROLLERS` or
        :data:`OPEN_LOOP`; ``experiments/scenarios.toml``).
    paper : Paper
        Period, operating point, permitted ranges, measurement start.
    models : Models
        Plants and the a priori general model.
    settings : Settings
        Of the predictive controllers.
    seed, replicate : int
        Noise of :func:`replicate_seed`.
    setpoint : sequence of float, optional
        h*, b* (pixel_y, pixel_x), one per output of the process; default the a priori
        model at the operating point.
    noise : bool, default True
        Measurement noise (the model's sigma).
    process : Process
        The inputs, outputs, operating point, permitted ranges, period and dead time
        (the paper's: ``paper.process``); ``models`` must be of it (the plants refuse
        others).
        Another process than the
        paper's runs the MA plants under scenario ``none`` only
        (:func:`check_loop_process`).
    wrap : callable, optional
        ``wrap(controller) -> controller``: an outer layer around the controller built
        (the back-width objective, the open loop, a tuning's gain scale:
        :mod:`gtawid.control.penetration`).
    faults : sequence of str, optional
        Camera faults of ``experiments/scenarios.toml`` (``[faults]``) added to the
        scenario (:class:`~gtawid.sim.scenarios.FaultySensor`); the paper's process only.
    bb : mapping, optional
        Keyword arguments of :func:`~gtawid.control.closed_loop.back_width_metrics`
        (``target`` pixel_x, ``pixel_x``, ``band``, ``start``): a run whose plant
        measures bb (the physics plant) then has its ``bb_rms_mm``, ``bb_within``,
        ``bb_full`` and ``bb_mean_mm`` in its metrics, after the others.

    Examples
    --------
    >>> from gtawid.io.paper import load_paper
    >>> paper = load_paper()
    >>> run = control_run("individual:1", "none", "adaptive-decoupling", paper=paper,
    ...                   process=paper.process, models=Models.from_paper(paper), noise=False)
    >>> run.close, float(run.t[run.close]), bool(abs(run.clean[0, -1] - run.setpoint[0]) < 0.01)
    (21, 10.5, True)
    """
    if controller not in CONTROLLERS + (OPEN_LOOP,):
        raise ControlError(f"controller must be one of {', '.join(CONTROLLERS)}, "
                           f"got {controller!r}")
    if controller == OPEN_LOOP:
        from gtawid.control.penetration import OpenLoop

        outer = wrap
        wrap = OpenLoop if outer is None else (lambda c: outer(OpenLoop(c)))
    sc = get_scenario(scenario, scenarios or load_scenarios())
    paper_like = is_default_process(process)
    if not paper_like:
        check_loop_process(process, plant, scenario)
        if faults:
            raise ControlError(f"faults ({', '.join(faults)}) corrupt the paper's camera "
                               f"measurements; process {process.describe()} runs none")
    if faults:
        sc = sc.with_faults(list(faults))
    inputs, outputs = process.input_names, process.output_names
    g = models.general
    if (tuple(g.inputs), tuple(g.output_names)) != (inputs, outputs):
        raise ControlError(f"{models.source}: the models' channels are not those of "
                           f"process {process.describe()}")
    n = paper.samples
    if process.dead_time >= (n - 1) * process.period:
        raise ControlError(f"process {process.name!r}: its dead_time "
                           f"{process.dead_time:g} s is not shorter than the run, {n} "
                           f"samples of {process.period:g} s: the loop would never close")
    fir, sigma = models.prior()
    sp = fir.intercept.copy() if setpoint is None else np.asarray(setpoint, float)
    if sp.shape != (len(outputs),) or not np.all(np.isfinite(sp)):
        which = ", ".join(f"{v.symbol}* {v.unit}" for v in process.outputs)
        raise ControlError(f"setpoint must be {len(outputs)} finite numbers ({which}), "
                           f"got {setpoint!r}")
    op = np.array([process.operating_point[i] for i in inputs])
    lo, hi = (np.array(b) for b in input_bounds(process))
    settings = resolved_settings(settings, process)
    rate = None if settings.rate is None else np.asarray(settings.rate, float)
    cons = Constraints(lo, hi, rate, settings.constraint)
    pairing = rga_pairing(models.general)
    manipulated = ([inputs.index(m) for m in sc.manipulated] if paper_like
                   else list(range(len(inputs))))
    check_setpoint(fir, sp, op, lo, hi, manipulated, process)
    u0 = a_priori_inputs(fir, sp, op, lo, hi, manipulated, pairing)
    ss = replicate_seed(seed, replicate)
    pl = make_plant(plant, models, paper, sc, seed=ss, n_samples=n, noise=noise,
                    process=process)
    ctrl = make_controller("fixed" if controller == OPEN_LOOP else controller, fir,
                           settings, sigma=sigma, period=process.period,
                           setpoint=sp, u0=u0, operating_point=op, constraints=cons,
                           manipulated=manipulated, pairing=pairing,
                           n_samples=n, names=inputs, output_names=outputs)
    if wrap is not None:
        ctrl = wrap(ctrl)
    hz = default_horizons(fir, settings)
    scenario_attrs = (sc.to_dict() if paper_like else     # the paper's figure, inputs
                      dict(sc.to_dict(), figure="", manipulated=list(inputs)))
    attrs = {"plant": plant, "scenario": scenario_attrs, "controller": controller,
             "seed": int(seed), "replicate": int(replicate), "noise": bool(noise),
             "settings": settings.to_dict(), "horizons": {
                 "first": list(hz.first), "last": list(hz.last), "control": hz.control},
             "models": models.source, "permitted_range": {i: list(process.permitted_range[i])
                                                         for i in inputs},
             **process_entry(process)}
    imposed = settings.constraint != "none"       # at_constraint counts what is imposed
    sensor = None
    if sc.faults:          # a spike's sigma: the plant's noise (MA plants), else Eq. 8's
        noise_sigma = np.asarray(getattr(pl, "sigma", sigma), float)
        noise_sigma = noise_sigma if np.all(noise_sigma > 0) else sigma
        names = tuple(getattr(pl, "measured_names", outputs))
        sensor = FaultySensor(sc.faults, process.period,
                              np.pad(noise_sigma, (0, len(names) - noise_sigma.size),
                                     constant_values=np.nan), names)
    run = run_closed_loop(pl, ctrl, n=n, setpoint=sp, events=sc.events,
                          bounds=(lo, hi) if imposed else None,
                          rate=rate if imposed else None, attrs=attrs, process=process,
                          sensor=sensor)
    extra = back_width_metrics(run, **bb) if bb else {}
    return replace(run, metrics={**run.metrics, **extra}) if extra else run


def input_bounds(process: Process) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The lower and the upper ends of the permitted ranges, in input order."""
    lower, upper = zip(*(process.permitted_range[i] for i in process.input_names))
    return lower, upper


def resolved_settings(settings: Settings, process: Process) -> Settings:
    """``settings`` with the defaults that depend on ``process`` filled in
    (:meth:`~gtawid.control.controllers.Settings.resolved`: input weights from its
    permitted ranges, one alpha per output)."""
    return settings.resolved(*input_bounds(process), len(process.outputs),
                             paper=is_default_process(process), names=process.input_names)


def check_loop_process(process: Process, plant: str, scenario: str) -> None:
    """Refuse what only the paper's process has: the physics plant (the paper's weld)
    and the disturbance scenarios (seam profiles acting on its outputs), and a process
    with more outputs than inputs (the a priori inputs and the pairing need one input
    per output)."""
    if str(plant).partition(":")[0] == "physics":
        raise ControlError(f"plant {plant!r} is the paper's weld (current, arc length -> "
                           f"depression, width); process {process.describe()} runs the MA "
                           f"plants individual:N and general[:N] only")
    if scenario != "none":
        raise ControlError(f"scenario {scenario!r} disturbs the paper's weld "
                           f"(experiments/scenarios.toml); process {process.describe()} "
                           f"runs scenario 'none' only")
    if len(process.outputs) != len(process.inputs):
        raise ControlError(f"process {process.describe()} has {len(process.outputs)} "
                           f"outputs and {len(process.inputs)} inputs; the loop pairs one "
                           f"input with each output (a square process)")


SCORE = "score"
"""Ranking metric: mean of rms_h / sigma_h and rms_b / sigma_b (a priori model sigma);
for another process the mean over its outputs of rms_<symbol> / sigma."""


def score(metrics: Mapping[str, float], sigma: Sequence[float],
          symbols: Sequence[str] = ("h", "b")) -> float:
    """:data:`SCORE` of one run's metrics: the mean of ``rms_<symbol> / sigma``."""
    return sum(metrics[f"rms_{s}"] / sg for s, sg in zip(symbols, sigma)) / len(symbols)


def control_table(*, paper: Paper, models: Models, plants: Sequence[str] | None = None,
                  scenarios: Sequence[str] | None = None,
                  controllers: Sequence[str] = CONTROLLERS,
                  seeds: int = defaults.CONTROL_SEEDS, seed: int = 0,
                  settings: Settings = Settings(), jobs: int = defaults.STUDY_JOBS,
                  cells: Sequence[tuple[str, str]] | None = None,
                  process: Process, faults: Sequence[str] = (),
                  progress: Callable[[int, int], None] | None = None,
                  bb: Mapping[str, float] | None = None,
                  open_loop: bool = False) -> pd.DataFrame:
    """Every controller on every plant and scenario, ``seeds`` replicates each; the
    (plant, scenario) cells in ``jobs`` forked processes. The same table for any ``jobs``.

    ``cells``, if given, lists the (plant, scenario) pairs instead of the product of
    ``plants`` and ``scenarios`` (:func:`paper_cells`). With a ``process`` other than the
    paper's the defaults are its MA plants under scenario ``none``. ``faults`` (names)
    are added to every scenario (:func:`control_run`); ``progress(done, total)`` is
    called after each cell, in the order the cells finish (runs done, of all); ``bb``
    scores bb on the physics plant (:func:`control_run`); ``open_loop`` adds the
    :data:`OPEN_LOOP` runs first in every cell (the same replicates).

    Returns
    -------
    DataFrame
        One row per run: plant, scenario, controller, replicate, the metrics and
        :data:`SCORE`.
    """
    all_sc = load_scenarios()
    cells = (table_cells(models, plants, scenarios, process=process) if cells is None
             else [(str(p), str(s)) for p, s in cells])
    if not cells:
        raise ControlError("no (plant, scenario) cell to run: the plants or the scenarios "
                           "are none")
    for _, s in cells:
        get_scenario(s, all_sc)
    if not controllers:
        raise ControlError("no controller to run: the controllers are none")
    for c in controllers:
        if c not in CONTROLLERS:
            raise ControlError(f"controller must be one of {', '.join(CONTROLLERS)}, "
                               f"got {c!r}")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ControlError(f"seeds must be an int >= 1, got {seeds!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ControlError(f"jobs must be an int >= 1, got {jobs!r}")
    from gtawid.ident.identify import run_jobs   # forked workers, warnings passed on

    global _CONTEXT
    for name in faults:                   # refused before any cell runs
        get_scenario(cells[0][1], all_sc).with_faults([name])
    controllers = ((OPEN_LOOP,) if open_loop else ()) + tuple(controllers)
    _CONTEXT = dict(paper=paper, models=models, controllers=controllers,
                    seeds=seeds, seed=seed, settings=settings, scenarios=all_sc,
                    process=process, faults=tuple(faults), bb=bb)
    per, total = len(controllers) * seeds, len(controllers) * seeds * len(cells)
    try:
        done = run_jobs(_cell, cells, jobs,
                    None if progress is None else lambda n: progress(n * per, total))
    finally:
        _CONTEXT = None
    return pd.DataFrame([row for cell in done for row in cell])


def table_cells(models: Models, plants: Sequence[str] | None = None,
                scenarios: Sequence[str] | None = None, *,
                process: Process) -> list[tuple[str, str]]:
    """The (plant, scenario) cells of :func:`control_table` without ``cells``: every one
    of ``plants`` (default :func:`plant_names`; with another process its MA plants)
    under every one of ``scenarios`` (default all; with another process ``none``)."""
    if plants is None:
        plants = plant_names(models, None if is_default_process(process) else False)
    if scenarios is None:
        scenarios = _default_scenarios(process)
    return [(str(p), str(s)) for p in plants for s in scenarios]


def _default_scenarios(process: Process) -> list[str]:
    """The scenarios a table runs by default: all for the paper's process, only
    ``none`` for another (:func:`check_loop_process`)."""
    return list(load_scenarios()) if is_default_process(process) else ["none"]


def paper_cells(models: Models, plant: str, scenarios: Sequence[str] | None = None, *,
                process: Process) -> list[tuple[str, str]]:
    """The paper's comparison: every individual plant without disturbance (Figs. 10-11),
    then every scenario on ``plant`` (Figs. 13-19; ``none`` only with another process
    than the paper's)."""
    scenarios = _default_scenarios(process) if scenarios is None else list(scenarios)
    cells = [(f"individual:{k}", "none") for k in models.individual]
    return cells + [(plant, s) for s in scenarios if (plant, s) not in cells]


_CONTEXT: dict | None = None
"""What every cell of :func:`control_table` shares (read by forked workers)."""


def _cell(plant: str, scenario: str) -> list[dict[str, Any]]:
    ctx = _CONTEXT
    _, sigma = ctx["models"].prior()
    proc = ctx["process"]
    symbols = [v.symbol for v in proc.outputs]
    rows = []
    for c in ctx["controllers"]:
        for r in range(ctx["seeds"]):
            run = control_run(plant, scenario, c, paper=ctx["paper"], models=ctx["models"],
                              settings=ctx["settings"], seed=ctx["seed"], replicate=r,
                              scenarios=ctx["scenarios"], process=proc,
                              faults=ctx["faults"], bb=ctx["bb"])
            m = run.metrics
            rows.append({"plant": plant, "scenario": scenario, "controller": c,
                         "replicate": r, **m, SCORE: score(m, sigma, symbols),
                         "at_bound": at_bound(run)})
    return rows


REACH = 0.1
"""The reach rule's limit (``experiments/penetration.toml`` [study] ``reach``:
10 %): a cell is out of reach when every closed-loop controller spends more than this
share of its closed-loop samples at an input bound (:func:`reach`)."""

SHARE_TOLERANCE = 1e-9
"""How far above the limit a mean share may sit and still count as at it: a mean of
shares is a sum of count / n that floating point rounds (three runs at 19 of 190
samples average 0.10000000000000002, not 0.1); far below one sample in a billion."""

OUT_OF_REACH = "out of reach"
"""What :func:`best_controllers` names instead of a best controller in a cell out of
reach."""


def reach(runs: pd.DataFrame, limit: float = REACH,
          by: Sequence[str] = ("scenario",)) -> pd.DataFrame:
    """Per cell (the columns ``by``): the least (over the closed-loop controllers, every
    one but ``open-loop``) mean share of samples at an input bound (column ``at_bound``),
    the controller with it, and whether the cell is within reach (that share <=
    ``limit``): the setpoint then needs inputs beyond the permitted range for at most
    ``limit`` of the samples with the best-placed controller.

    Returns
    -------
    DataFrame
        Columns ``by``, ``least_at_bound``, ``controller``, ``within_reach``; one row
        per cell, in the order of ``runs``.
    """
    keys = list(by)
    closed = runs[runs.controller != OPEN_LOOP]
    share = closed.groupby(keys + ["controller"], sort=False).at_bound.mean()
    level = list(range(len(keys)))
    least = share.groupby(level=level, sort=False).min()
    who = share.groupby(level=level, sort=False).idxmin().map(lambda k: k[-1])
    out = least.index.to_frame(index=False)
    out["least_at_bound"] = least.values
    out["controller"] = who.values
    out["within_reach"] = (least <= limit + SHARE_TOLERANCE).values
    return out


def saturation(runs: pd.DataFrame, limit: float = REACH,
               by: Sequence[str] = ("scenario",)) -> pd.DataFrame:
    """Per cell (the columns ``by``) and controller, the open loop included: the mean
    share of its closed-loop samples at an input bound (column ``at_bound``) and whether
    it exceeds ``limit`` (``saturated``). :func:`reach` keeps a cell in which one
    controller stays within the bounds; a controller scored there that itself sits at a
    bound on more than ``limit`` of its samples is marked by this, not dropped.

    Returns
    -------
    DataFrame
        Columns ``by``, ``controller``, ``at_bound``, ``saturated``; one row per cell and
        controller, in the order of ``runs``.
    """
    keys = list(by) + ["controller"]
    out = runs.groupby(keys, sort=False).at_bound.mean().reset_index()
    out["saturated"] = out.at_bound > limit + SHARE_TOLERANCE
    return out


def at_bound(run: ClosedLoopRun) -> float:
    """The share of a run's closed-loop samples (from the loop closing on) at an input
    bound (its ``at_constraint`` count over them)."""
    return run.metrics["at_constraint"] / max(run.t.size - run.close, 1)


def best_controllers(table: pd.DataFrame, within: pd.Series | None = None) -> pd.DataFrame:
    """Per plant and scenario: the controller with the lowest mean score, the runner-up,
    the margin (runner-up minus best, in % of the best) and a paired t statistic of the
    per-replicate score differences (common random numbers); the :data:`OPEN_LOOP` rows
    are no candidate.

    ``within``, if given, says per (plant, scenario) whether the cell is within reach
    (:func:`reach`): a cell out of reach names no best (``best`` :data:`OUT_OF_REACH`,
    the rest empty) and every row gains ``reach`` ("in reach" or "out of reach")."""
    out = []
    for (p, s), g in table.groupby(["plant", "scenario"], sort=False):
        ok = True if within is None else bool(within[(p, s)])
        if not ok:
            out.append({"plant": p, "scenario": s, "best": OUT_OF_REACH,
                        "score": float("nan"), "runner_up": None,
                        "margin_pct": float("nan"), "t": float("nan"),
                        "reach": OUT_OF_REACH})
            continue
        g = g[g.controller != OPEN_LOOP]
        mean = g.groupby("controller", sort=False)[SCORE].mean().sort_values()
        best, second = mean.index[0], mean.index[1] if len(mean) > 1 else None
        row: dict[str, Any] = {"plant": p, "scenario": s, "best": best,
                               "score": float(mean.iloc[0])}
        if second is not None:
            a = g[g.controller == best].set_index("replicate")[SCORE]
            b = g[g.controller == second].set_index("replicate")[SCORE]
            d = (b - a).dropna()
            se = float(d.std(ddof=1) / math.sqrt(len(d))) if len(d) > 1 else float("nan")
            row.update(runner_up=second, margin_pct=100 * float(mean.iloc[1] / mean.iloc[0] - 1),
                       t=float(d.mean() / se) if se and se > 0 else float("nan"))
        if within is not None:
            row["reach"] = "in reach"
        out.append(row)
    return pd.DataFrame(out)


SUMMARY_METRICS = ("score", "at_constraint", "sweep_fallbacks", "stale_frames")
"""The metrics the summary tables average over replicates, besides every metric that
starts with one of :data:`SUMMARY_PREFIXES` (``rms_h``, ``tv_current``, ... for the paper;
the process's symbols and inputs name them)."""

SUMMARY_PREFIXES = ("rms_", "iae_", "t10_", "settle_", "recovery_", "tv_", "bb_", "gated_",
                    "fault_")


@dataclass(frozen=True, eq=False)
class ControlTable:
    """Every controller on every plant and scenario over replicates (``--all``).

    Attributes
    ----------
    runs : DataFrame
        One row per run (:func:`control_table`).
    seeds, seed : int
        Replicates per cell and the base seed.
    settings : Settings
    models : str
        Where the plants and the a priori model came from.
    process : Process
        The process controlled.
    samples : int
        Samples per run.
    reach_limit : float
        The reach rule's limit (:data:`REACH`; :meth:`reach`).
    """

    runs: pd.DataFrame
    seeds: int
    seed: int
    settings: Settings
    models: str
    process: Process
    samples: int = 200
    reach_limit: float = REACH

    def to_frame(self) -> pd.DataFrame:
        """Mean of :data:`SUMMARY_METRICS` (and the event times) per plant, scenario and
        controller, in the order run."""
        cols = [c for c in self.runs.columns
                if c in SUMMARY_METRICS or c.startswith(SUMMARY_PREFIXES)]
        keys = ["plant", "scenario", "controller"]
        return self.runs.groupby(keys, sort=False)[cols].mean().reset_index()

    def reach(self) -> pd.DataFrame:
        """:func:`reach` per plant and scenario (``reach_limit``)."""
        return reach(self.runs, self.reach_limit, by=("plant", "scenario"))

    def saturation(self) -> pd.DataFrame:
        """:func:`saturation` per plant, scenario and controller (``reach_limit``)."""
        return saturation(self.runs, self.reach_limit, by=("plant", "scenario"))

    def out_of_reach(self) -> list[tuple[str, str]]:
        """The (plant, scenario) cells out of reach, in the order run."""
        r = self.reach()
        return [(p, s) for p, s, ok in zip(r.plant, r.scenario, r.within_reach) if not ok]

    def best(self) -> pd.DataFrame:
        """:func:`best_controllers` of the runs, no best named in a cell out of reach."""
        r = self.reach()
        return best_controllers(self.runs, pd.Series(
            r.within_reach.values, index=pd.MultiIndex.from_frame(r[["plant", "scenario"]])))

    def to_dict(self) -> dict[str, Any]:
        def rows(frame: pd.DataFrame) -> list[dict[str, Any]]:   # NaN and inf as None
            return [{k: None if isinstance(v, float) and not math.isfinite(v) else v
                     for k, v in r.items()} for r in frame.to_dict("records")]

        return {"seeds": self.seeds, "seed": self.seed, "models": self.models,
                "settings": self.settings.to_dict(), "summary": rows(self.to_frame()),
                "best": rows(self.best()), "reach_limit": self.reach_limit,
                "reach": rows(self.reach()), "saturation": rows(self.saturation())}


def run_table(*, paper: Paper, models: Models, plants: Sequence[str] | None = None,
              scenarios: Sequence[str] | None = None,
              controllers: Sequence[str] = CONTROLLERS,
              seeds: int = defaults.CONTROL_SEEDS, seed: int = 0,
              settings: Settings = Settings(), jobs: int = defaults.STUDY_JOBS,
              cells: Sequence[tuple[str, str]] | None = None,
              process: Process, faults: Sequence[str] = (),
              progress: Callable[[int, int], None] | None = None,
              bb: Mapping[str, float] | None = None, reach: float = REACH,
              open_loop: bool = False) -> ControlTable:
    """:func:`control_table` as a :class:`ControlTable` (its settings those the runs used,
    :func:`resolved_settings`; ``reach`` its ``reach_limit``)."""
    settings = resolved_settings(settings, process)
    runs = control_table(paper=paper, models=models, plants=plants, scenarios=scenarios,
                         controllers=controllers, seeds=seeds, seed=seed, settings=settings,
                         jobs=jobs, cells=cells, process=process, faults=faults,
                         progress=progress, bb=bb, open_loop=open_loop)
    return ControlTable(runs, seeds, seed, settings, models.source, process, paper.samples,
                        reach)
