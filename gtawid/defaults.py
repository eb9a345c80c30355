"""Every default that the library and the command line share, written once.

The library's dataclass fields and keyword defaults and the CLI's ``click`` options
(``default=``, and the ``--help`` texts that state a default) read their values here. Pure
Python constants: the command modules import this module at start-up without numpy.

Three forgetting factors, three settings, because three things differ in what they are
for: an estimator built alone (:mod:`gtawid.online.estimators`) keeps every sample unless
asked (plain RLS is least squares), the on-line identification (``gtawid online``) forgets
at the factor ``results/online.md`` chose, and the adaptive controllers (``gtawid
control``) at the one chosen by simulation on the six individual plants (Sec. 8.2).
"""

from __future__ import annotations

# --- recursive estimators built alone (gtawid.online.estimators) -------------------------
RLS_FORGETTING = 1.0
""":class:`~gtawid.online.estimators.RLS`'s forgetting factor when none is given: none."""
DIRECTIONAL_FORGETTING = 0.98
""":class:`~gtawid.online.estimators.DirectionalRLS`'s when none is given."""

# --- the on-line identification (gtawid online, OnlineSettings) --------------------------
ONLINE_ESTIMATOR = "directional"
"""The real-time model's estimator (``--estimator``)."""
ONLINE_FORGETTING: dict[str, float] = {"rls": 0.98, "directional": 0.98, "full": 1.0}
"""Forgetting factor per method when none is given (chosen by ``results/online.md``)."""
ONLINE_WINDOW = 40
"""Window length (samples) of the ``window`` estimator when none is given."""
ONLINE_HORIZON = 15
"""Largest prediction horizon K (samples)."""
ONLINE_P0 = 0.01
"""Prior sigma-free covariance ``P0 = p0 * I``."""
GATE_SIGMAS = 5.0
"""The innovation gate's threshold, in robust sigmas."""
ONLINE_P_MAX = 1e4
"""The largest eigenvalue of P, as a multiple of ``p0``, when none is given."""
ONLINE_PRIOR = "own"
"""Where the prior offset comes from (``--prior``)."""

# --- the adaptive controllers (gtawid control, gtawid.control.controllers.Settings) -------
CONTROL_ESTIMATOR = "directional"
"""On-line estimator of the adaptive controllers."""
CONTROL_FORGETTING = 0.95
"""Its forgetting factor (chosen by simulation on the six individual plants)."""
CONTROL_WINDOW = 40
"""Samples of the controllers' ``window`` estimator."""
CONTROL_HORIZON = 2
"""``Nu``: moves per input."""
CONTROL_ITERATIONS = 2
"""Gauss-Seidel sweeps of the decoupled loops per sample."""
CONTROL_T_FILTER = 0.9
"""``c`` of the fixed controller's T-filter ``C = 1 - c q^-1``."""
CONTROL_CONSTRAINT = "qp"
"""How the permitted ranges are imposed."""
CONTROL_LOOP_COST = "paired"
"""Outputs in a decoupled loop's cost."""
CONTROL_OBJECTIVE = "heights"
"""What one closed-loop run holds (``--objective``): the paper's setpoints h*, b*."""
BB_FORGETTING = 0.8
"""Of the back-width loop's scalar RLS on c0, per measurement
(:class:`gtawid.control.penetration.BackWidthLoop`)."""

# --- the choice lists the library checks and the CLI offers ------------------------------
CRITERIA: tuple[str, ...] = ("bic", "aic", "ftest")
"""The criteria that choose a structure (``--criterion``, :mod:`gtawid.ident.criteria`)."""
MODEL_CLASSES: tuple[str, ...] = ("ma", "arx", "fir-kernel", "oe", "subspace")
"""The model classes ``gtawid fit --model-class`` identifies
(:data:`gtawid.core.model.MODEL_CLASSES`)."""
KERNELS: tuple[str, ...] = ("tc", "dc", "ss")
"""The kernels of the kernel-regularized FIR (:mod:`gtawid.ident.kernel`)."""
FIT_ESTIMATORS: tuple[str, ...] = ("ls",) + KERNELS
"""The estimators of ``gtawid fit --estimator``: least squares or a kernel."""
EXECUTORS: tuple[str, ...] = ("processes", "dask")
"""Where a batch's work runs (``--executor``, :mod:`gtawid.ident.executor`)."""
CONTROLLERS: tuple[str, ...] = ("adaptive-decoupling", "adaptive-mimo", "fixed", "full-rls",
                                "pi")
"""The controllers, in the order of the results tables
(:data:`gtawid.control.controllers.CONTROLLERS`)."""
PLANTS: tuple[str, ...] = ("individual", "general")
"""The moving-average plants ``gtawid simulate --plant`` simulates
(:data:`gtawid.sim.ma_plant.PLANTS`)."""
EXCITATION_KINDS: tuple[str, ...] = ("multilevel", "prbs", "gbn")
"""The kinds of excitation sequence (``gtawid excite --kind``, a process's
``[process.excitation] kind``, :data:`gtawid.sim.excitation.KINDS`)."""
ESTIMATOR_KINDS: tuple[str, ...] = ("rls", "directional", "window")
"""The recursive estimators :func:`gtawid.online.estimators.make_estimator` builds
(:data:`gtawid.online.estimators.KINDS`)."""
ONLINE_ESTIMATORS: tuple[str, ...] = ESTIMATOR_KINDS + ("full",)
"""The estimators of the on-line identification (``gtawid online --estimator``,
:data:`gtawid.online.realtime.ESTIMATORS`): a real-time model's or full-parameter RLS."""
RENDER_FORMATS: tuple[str, ...] = ("text", "md", "csv", "latex")
"""The renderings of a table (``--format``, :data:`gtawid.report.tables.FORMATS`)."""
GRID_MODES: tuple[str, ...] = ("auto", "fixed")
"""How ``gtawid fit --grid`` treats the search grid: extended until every choice is
inside it, or searched as given (:mod:`gtawid.ident.autogrid`)."""
OFFSET_MODES: tuple[str, ...] = ("joint", "individual")
"""How the general model's offsets are fitted (``gtawid fit --offsets``)."""
INITIAL_STATES: tuple[str, ...] = ("offset", "estimate")
"""How a held-out free run starts (``gtawid fit --initial-state``,
:mod:`gtawid.ident.validation`)."""
FILLS: tuple[str, ...] = ("hold",)
"""How ``gtawid load --fill`` fills a missing row (:func:`gtawid.io.logs.read_csv`)."""
ONLINE_PRIORS: tuple[str, ...] = ("own", "mean")
"""Where the on-line models' prior offset comes from (``gtawid online --prior``)."""
CONSTRAINT_MODES: tuple[str, ...] = ("qp", "clip", "none")
"""How a controller imposes the permitted ranges (``gtawid control --constraint``,
:mod:`gtawid.control.predictive`)."""
LOOP_COSTS: tuple[str, ...] = ("paired", "all")
"""Outputs in a decoupled loop's cost (``gtawid control --loop-cost``)."""
OBJECTIVES: tuple[str, ...] = ("heights", "back-width")
"""What one closed-loop run holds (``gtawid control --objective``): the setpoints h*, b*,
or the back-side width bb."""
INTERVAL_METHODS: tuple[str, ...] = (
    "delta", "window-pad", "average", "average-aic", "average-hq", "average-aicc",
    "average-aic-mixture", "average-hq-mixture", "average-aicc-mixture", "posterior",
    "bootstrap")
"""The gain interval methods (``gtawid rga --intervals``,
:data:`gtawid.analysis.intervals.METHODS`; the averages are those of
:data:`gtawid.ident.average.AVERAGES`)."""

# --- identification (gtawid fit, gtawid.ident.identify.Settings) -------------------------
MAX_DELAY = 25
"""The search grid's largest delay d per input channel, samples (``--max-delay``; a
process's ``[process.search]`` may set its own)."""
MAX_ORDER = 15
"""The search grid's largest order M per input channel, samples (``--max-order``)."""
FTEST_ALPHA = 0.05
"""Significance level of the F-tests of the ``ftest`` criterion (``--alpha``)."""
FIT_CRITERION = "bic"
"""The criterion that chooses each output's structure (``--criterion``)."""
FIT_OFFSETS = "joint"
"""How the offsets of several experiments are fitted (``--offsets``)."""
FIT_TOP = 10
"""Structures per output kept in the search table (``--top``)."""
FIT_JOBS = 2
"""Worker processes of ``fit`` (``--jobs``)."""
FIT_ESTIMATOR = "ls"
"""The estimator of the coefficients (``--estimator``): least squares."""
EXECUTOR = "processes"
"""Where a batch's work runs (``--executor``): a process pool."""
INITIAL_STATE = "estimate"
"""How the free run on held-out welds starts (``--initial-state``): a model with output
lags from an initial state fitted with the offset, as MATLAB's ``compare`` does by
default (``offset``: from the operating point, the offset alone)."""
ARX_MAX_NA = 4
"""Largest number of output lags ``na`` of the ``arx`` search (``--max-na``; a process's
``[process.search] max_na`` may set its own): one or two poles per channel."""
FIR_TAPS = 200
"""Taps per channel of a ``fir-kernel`` model (``--taps``): 4 time constants of a
50-sample first-order response (1.8 % of its gain beyond the last tap)."""

# --- the gain analysis (gtawid rga, gtawid.analysis.rga) ---------------------------------
GAIN_LEVEL = 0.95
"""Confidence level of the gain and relative gain intervals (``--level``)."""
BOOTSTRAP = 0
"""Residual-bootstrap replicates of ``gtawid rga`` (``--bootstrap``): none."""
INTERVAL_BOOTSTRAP = 200
"""Replicates of ``--intervals bootstrap`` when ``--bootstrap N`` gives none."""
INTERVAL_PAD = 3
"""Lags added on each side of the chosen structure by ``--intervals window-pad``
(``--pad``; chosen by the interval study, docs/intervals.md)."""
INTERVAL_METHOD = "average-aicc"
"""The selection-aware gain intervals ``gtawid fit`` records and ``rga`` refits
(:data:`gtawid.ident.average.DEFAULT_METHOD`): the small-sample Akaike average."""

# --- the models file (gtawid analyze, rga, export: gtawid.io.models.default_model) -------
MODEL_RULE = "the general model if the file has one, else its only model, else all"
"""The model a command takes when no ``--model`` is given, in words for ``--help`` and the
documentation (docs/models-json.md)."""

# --- the population report (gtawid batch-report, gtawid.report.batch) --------------------
BATCH_FENCE = 3.0
"""Robust range factor k of ``[Q1 - k IQR, Q3 + k IQR]`` (``--fence``)."""
BATCH_ALPHA = 0.05
"""Whiteness test level over the population (``--alpha``)."""

# --- the closed loop and the control study (gtawid control, gtawid.control.study) --------
CONTROLLER = "adaptive-decoupling"
"""The controller of one closed-loop run (``--controller``)."""
PLANT = "individual:3"
"""The plant of one closed-loop run (``--plant``): experiment 3's model."""
CONTROL_SEEDS = 10
"""Replicates (noise seeds) per cell of the control table (``--seeds``)."""
STUDY_JOBS = 1
"""Worker processes of the studies (``control --all``, ``penetration``; ``--jobs``)."""

# --- the other commands ------------------------------------------------------------------
SIMULATE_PLANT = "individual"
"""The plant ``gtawid simulate`` welds on (``--plant``): each experiment's Table 2 model."""
LOAD_TOLERANCE = 0.01
"""The sampling intervals of a CSV log may differ from their median by this much, relative
(``gtawid load --tolerance``; a log followed live, :mod:`gtawid.online.follow`)."""
LOAD_MIN_SAMPLES = 20
"""Samples a CSV log needs at least (``gtawid load --min-samples``)."""
RECOVERY_SEEDS = 20
"""Seeds of the recovery benchmark (``gtawid recovery --seeds``)."""
PHYSICS_SEEDS = 5
"""Seeds the Table 2 check of ``gtawid physics`` runs on (``--seeds``): the store's and
the next four."""
ONLINE_SEEDS = 0
"""Seeds of the simulated study of ``gtawid online --report`` (``--seeds``): none."""
