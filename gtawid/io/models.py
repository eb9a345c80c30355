"""``models.json`` (format ``gtawid.models/1``): the one reader and the one writer.

:func:`write_models` writes a models document (from :meth:`gtawid.core.model.ModelSet.to_dict`
or :meth:`gtawid.ident.identify.Identification.to_dict`) atomically; :func:`read_models`
reads and validates a file once and returns a :class:`ModelsFile`: the models
(:class:`~gtawid.core.model.ModelSet`), each output's parameter names and covariance, the
longest lag of the search that scored it, the held-out validation fraction and the
static-gain intervals ``gtawid fit`` recorded (``gain_intervals``), and each model's
class (``model_class``, read with the models; a ``fir-kernel`` model's outputs also carry
their ``kernel``: :func:`kernel_entries`). The dict
layer (``to_dict``/``from_dict``) stays with the types in :mod:`gtawid.core.model`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gtawid import defaults
from gtawid.core.model import GENERAL, MODELS_FORMAT, MAModel, ModelSet
from gtawid.core.process import Process, ProcessError, check_same_process
from gtawid.io.process import default_process_for, process_entry
from gtawid.errors import DataFileError
from gtawid.io.batch import BatchResults, is_batch_file
from gtawid.io.files import existing_file, write_json

Covariances = dict[str, dict[str, tuple[tuple[str, ...], np.ndarray]]]
"""``{model: {output: (parameter names, covariance (p, p))}}``."""


@dataclass(frozen=True, eq=False)
class ModelsFile:
    """What a ``models.json`` holds, read and checked.

    Attributes
    ----------
    path : str
        The file read.
    models : ModelSet
        The models and the operating point.
    covariances : dict
        ``{model: {output: (parameter names, covariance)}}`` for the outputs that carry
        ``parameters`` and ``covariance`` (a fitted models file does; a hand-written or
        paper models file may not).
    max_lags : dict
        ``{model: {output: L}}``: the longest lag of the grid whose common sample the
        output was fitted on (``search.max_lag``; for files written before it was stored,
        ``settings.max_delay + settings.max_order``). Outputs without either are left out.
    validate : float or None
        ``settings.validate``: the held-out end fraction of ``gtawid fit --validate``.
    process : Process or None
        The process the models were identified under: the ``process`` key (whose
        operating point the models' must be), else the paper's when the models have its
        channels and operating point, else None (unknown).
    gain_intervals : dict
        ``{model: {output: entry}}``: the static-gain intervals ``gtawid fit`` recorded
        under each output's ``gain_intervals`` key (:func:`recorded_intervals`); outputs
        without the key (files written before it, hand-made ones) are left out.
    """

    path: str
    models: ModelSet
    covariances: Covariances = field(default_factory=dict)
    max_lags: dict[str, dict[str, int]] = field(default_factory=dict)
    validate: float | None = None
    process: Process | None = None
    gain_intervals: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    orders_at_edge: dict[str, dict[str, set[str]]] = field(default_factory=dict)
    """``{model: {output: {input, ...}}}``: the channels whose order ``gtawid fit`` chose
    at the grid's largest (``at_edge`` holds ``order``): their responses may be cut off
    by the grid. Models and outputs without one are left out."""
    kernels: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    """``{model: {output: kernel entry}}`` of the fir-kernel models (:func:`kernel_entries`)."""

    @property
    def model_classes(self) -> dict[str, str]:
        """``{model: class}`` (:data:`gtawid.core.model.MODEL_CLASSES`; ``ma`` where the
        file has no ``model_class``)."""
        return {name: m.model_class for name, m in self.models.models.items()}

    def check_process(self, given: Process | None, given_from: str) -> Process | None:
        """The process of these models, checked against ``given`` (``--process``): a
        :class:`~gtawid.core.process.ProcessError` naming both when they differ."""
        if given is None:
            return self.process
        if self.process is None:
            name, model = next(iter(self.models.models.items()), (None, None))
            if model is not None:
                given.check_channels(model.inputs, model.output_names,
                                     f"{self.path}: the model {name!r}", given_from)
            check_operating_point(self.models, given, self.path)
            return given
        check_same_process(self.process, given, self.path, given_from)
        return given


def check_operating_point(models: ModelSet, process: Process, where: str) -> None:
    """The models' ``operating_point`` (the values their input deviations are taken
    from) must be the process's, where the models give one."""
    if not _at_operating_point(models, process):
        raise ProcessError(f"{where}: operating_point {dict(models.operating_point)} is "
                           f"not that of process {process.describe()}, "
                           f"{dict(process.operating_point)}")


def _at_operating_point(models: ModelSet, process: Process) -> bool:
    """The models give no operating point, or the process's."""
    op = dict(models.operating_point)
    return not op or op == dict(process.operating_point)


def _process(doc: Mapping[str, Any], models: ModelSet, where: str) -> Process | None:
    """The ``process`` of a models document, or the default for its channels."""
    if "process" in doc:
        try:
            process = Process.from_dict(doc["process"], f"{where}: process")
        except ProcessError as e:
            raise DataFileError(str(e)) from None
        check_operating_point(models, process, where)
        return process
    model = next(iter(models.models.values()), None)
    process = None if model is None else default_process_for(model.inputs,
                                                             model.output_names)
    if process is not None and not _at_operating_point(models, process):
        return None             # the paper's channels about another operating point
    return process


def kernel_entries(doc: Any, where: str = "models.json") -> dict[str, dict[str, dict]]:
    """The ``kernel`` entry of every output of a models document that has one.

    Raises
    ------
    DataFileError
        ``kernel`` is not an object with ``name`` and ``taps``.
    """
    out: dict[str, dict[str, dict]] = {}
    for mname, oname, o in _outputs(doc):
        if "kernel" in o:
            k = o["kernel"]
            if not isinstance(k, dict) or not isinstance(k.get("name"), str) or isinstance(
                    k.get("taps"), bool) or not isinstance(k.get("taps"), int):
                raise DataFileError(f"{where}: models.{mname}.outputs.{oname}.kernel: "
                                    "expected an object with name and taps, got "
                                    f"{_describe(k)}")
            out.setdefault(mname, {})[oname] = k
    return out


def _read_json(path: str | os.PathLike) -> Any:
    p = existing_file(path)
    try:
        return json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DataFileError(f"{p}: not valid JSON ({e})") from None
    except OSError as e:
        raise DataFileError(f"{p}: cannot be read ({e.strerror})") from None


def _outputs(doc: Any):
    """``(model, output, entry)`` for every output entry that is an object."""
    models = doc.get("models") if isinstance(doc, dict) else None
    for mname, m in (models.items() if isinstance(models, dict) else ()):
        outputs = m.get("outputs") if isinstance(m, dict) else None
        for oname, o in (outputs.items() if isinstance(outputs, dict) else ()):
            if isinstance(o, dict):
                yield mname, oname, o


def parameter_covariances(doc: Any, where: str = "models.json") -> Covariances:
    """The ``parameters`` and ``covariance`` of every output of a models document.

    Outputs without both keys are left out; anything else malformed is left to
    :meth:`ModelSet.from_dict`.

    Raises
    ------
    DataFileError
        ``parameters`` is not a list of names, or ``covariance`` is not a square matrix
        of finite numbers matching them (the message names the key path).
    """
    out: Covariances = {}
    for mname, oname, o in _outputs(doc):
        if "parameters" in o and "covariance" in o:
            key = f"{where}: models.{mname}.outputs.{oname}"
            out.setdefault(mname, {})[oname] = _parameter_covariance(o, key)
    return out


def read_parameter_covariances(path: str | os.PathLike) -> Covariances:
    """:func:`parameter_covariances` of the file ``path``."""
    return parameter_covariances(_read_json(path), str(path))


def _parameter_covariance(entry: Mapping[str, Any], where: str
                          ) -> tuple[tuple[str, ...], np.ndarray]:
    """Check one output's raw ``parameters`` and ``covariance`` (JSON values)."""
    names = entry["parameters"]
    if not isinstance(names, list) or not all(isinstance(p, str) for p in names):
        raise DataFileError(f"{where}.parameters: expected a list of parameter names, "
                            f"got {_describe(names)}")
    p, rows = len(names), entry["covariance"]
    if (not isinstance(rows, list) or len(rows) != p
            or not all(isinstance(r, list) and len(r) == p for r in rows)):
        raise DataFileError(f"{where}.covariance: expected a {p}x{p} matrix (a list of {p}"
                            f" lists of {p} numbers) matching 'parameters', got "
                            f"{_describe(rows)}")
    for i, row in enumerate(rows):
        for j, v in enumerate(row):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise DataFileError(f"{where}.covariance[{i}][{j}]: expected a number, "
                                    f"got {_describe(v)}")
    cov = np.array(rows, dtype=float).reshape(p, p)
    bad = np.argwhere(~np.isfinite(cov))
    if bad.size:
        i, j = bad[0]
        raise DataFileError(f"{where}.covariance: values must be finite, got {cov[i, j]} "
                            f"at [{i}][{j}]")
    return tuple(names), cov


def recorded_intervals(doc: Any, where: str = "models.json"
                       ) -> dict[str, dict[str, dict[str, Any]]]:
    """The ``gain_intervals`` entry of every output of a models document, checked.

    An entry (written by :func:`gtawid.analysis.intervals.record`) holds ``method``
    (str), ``level`` (in (0, 1)), ``static_gain``, ``static_gain_low`` and
    ``static_gain_high`` (``{input: number}`` over the model's inputs), ``covariance``
    (a square matrix in the order of ``static_gain``) and ``info`` (an object).

    Returns
    -------
    dict
        ``{model: {output: {"output", "method", "level", "inputs", "static_gain",
        "covariance", "low", "high", "info"}}}`` with float arrays in ``inputs`` order.

    Raises
    ------
    DataFileError
        A malformed entry (the message names the key path).
    """
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for mname, oname, o in _outputs(doc):
        if "gain_intervals" not in o:
            continue
        key = f"{where}: models.{mname}.outputs.{oname}.gain_intervals"
        e = o["gain_intervals"]
        if not isinstance(e, dict):
            raise DataFileError(f"{key}: expected an object, got {_describe(e)}")
        method, level = e.get("method"), e.get("level")
        if not isinstance(method, str):
            raise DataFileError(f"{key}.method: expected a method name, got "
                                f"{_describe(method)}")
        if (isinstance(level, bool) or not isinstance(level, (int, float))
                or not 0 < level < 1):
            raise DataFileError(f"{key}.level: expected a number in (0, 1), got "
                                f"{_describe(level)}")
        gains = e.get("static_gain")
        if not isinstance(gains, dict) or not gains:
            raise DataFileError(f"{key}.static_gain: expected an object of input: gain, "
                                f"got {_describe(gains)}")
        inputs = list(gains)
        arrays = {}
        for field_name, short in (("static_gain", "static_gain"), ("static_gain_low", "low"),
                                  ("static_gain_high", "high")):
            v = e.get(field_name)
            if not isinstance(v, dict) or list(v) != inputs or not all(
                    _finite(x) for x in v.values()):
                raise DataFileError(f"{key}.{field_name}: expected a finite number for each "
                                    f"of {', '.join(inputs)}, got {_describe(v)}")
            arrays[short] = np.array([float(v[i]) for i in inputs])
        cov = e.get("covariance")
        p = len(inputs)
        if (not isinstance(cov, list) or len(cov) != p
                or not all(isinstance(r, list) and len(r) == p and all(_finite(x) for x in r)
                           for r in cov)):
            raise DataFileError(f"{key}.covariance: expected a {p}x{p} matrix of finite "
                                f"numbers, got {_describe(cov)}")
        info = e.get("info", {})
        if not isinstance(info, dict):
            raise DataFileError(f"{key}.info: expected an object, got {_describe(info)}")
        out.setdefault(mname, {})[oname] = {
            "output": oname, "method": method, "level": float(level), "inputs": inputs,
            **arrays, "covariance": np.array(cov, dtype=float), "info": info}
    return out


def _finite(value: Any) -> bool:
    return (not isinstance(value, bool) and isinstance(value, (int, float))
            and bool(np.isfinite(value)))


def _describe(value: Any) -> str:
    """A short text of a JSON value for an error message."""
    if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
        lengths = ", ".join(map(str, sorted({len(r) for r in value})))
        return f"{len(value)} rows of length {lengths}"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _lag(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise DataFileError(f"{where}: expected an int >= 0, got {value!r}")
    return value


def _max_lags(doc: Mapping[str, Any], where: str) -> dict[str, dict[str, int]]:
    settings = doc.get("settings") if isinstance(doc, Mapping) else None
    settings = settings if isinstance(settings, Mapping) else {}
    grid = None
    if "max_lag" in settings:
        grid = _lag(settings["max_lag"], f"{where}: settings.max_lag")
    elif {"max_delay", "max_order"} <= set(settings):       # written before max_lag was
        grid = (_lag(settings["max_delay"], f"{where}: settings.max_delay")
                + _lag(settings["max_order"], f"{where}: settings.max_order"))
    out: dict[str, dict[str, int]] = {}
    for mname, oname, o in _outputs(doc):
        search, kernel = o.get("search"), o.get("kernel")
        if isinstance(search, Mapping) and "max_lag" in search:
            lag = _lag(search["max_lag"],
                       f"{where}: models.{mname}.outputs.{oname}.search.max_lag")
        elif isinstance(kernel, Mapping) and "taps" in kernel:   # fir-kernel: no search
            lag = _lag(kernel["taps"], f"{where}: models.{mname}.outputs.{oname}.kernel.taps")
        elif grid is not None:
            lag = grid
        else:
            continue
        out.setdefault(mname, {})[oname] = lag
    return out


def validate_fraction(doc: Mapping[str, Any], where: str | os.PathLike) -> float | None:
    """The held-out fraction ``settings.validate`` of ``gtawid fit --validate`` (or None).

    Raises
    ------
    DataFileError
        It is neither null nor a number in (0, 1).
    """
    settings = doc.get("settings")
    value = settings.get("validate") if isinstance(settings, Mapping) else None
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < 1:
        raise DataFileError(f"{where}: settings.validate: expected null or a fraction in "
                            f"(0, 1), got {value!r}")
    return float(value)


def models_document(path: str | os.PathLike, names: Sequence[str] | None = None) -> dict:
    """The ``models.json`` document of a models file or of selected models of a batch file.

    A batch file is read model by model: with ``names`` only those are read (``None``
    reads them all). A ``models.json`` is parsed whole, then cut to ``names``. Not
    validated: :func:`read_models` validates it (the one reader of both files), and
    :func:`iter_models` reads the models one at a time, validated too.

    Raises
    ------
    DataFileError
        A missing file or model, or a file of neither format.
    """
    p = existing_file(path)
    if is_batch_file(p):
        with BatchResults(p) as r:
            return r.document(r.names() if names is None else names)
    doc = _read_json(p)
    if names is not None and isinstance(doc, dict) and isinstance(doc.get("models"), dict):
        missing = [n for n in names if n not in doc["models"]]
        if missing:
            raise DataFileError(f"{p}: no model {', '.join(map(repr, missing))}; have "
                                f"{', '.join(doc['models'])}")
        doc = {**doc, "models": {n: doc["models"][n] for n in names}}
    return doc


def iter_models(path: str | os.PathLike
                ) -> Iterator[tuple[str, MAModel, dict[str, float]]]:
    """``(name, model, Ljung-Box p-value per output)`` of every model of a batch file
    (read and validated one at a time) or of a ``models.json`` (read and validated whole,
    as :func:`read_models` reads it), in file order. The p-value is NaN where the output
    records none (``diagnostics.ljung_box.pvalue``).

    Raises
    ------
    DataFileError
        The file is missing, of neither format, or a model's entry is malformed (the
        message names the file and the key path, as :func:`read_models`'s do).
    """
    where = str(path)
    if is_batch_file(path):
        with BatchResults(path) as r:
            for name, entry in r.iter_entries():
                key = f"{where}: models.{name}"
                yield name, MAModel.from_dict(entry, key), _ljung_box(entry, key)
        return
    doc = _read_json(path)
    models = ModelSet.from_dict(doc, where=where)
    for name, model in models.models.items():
        yield name, model, _ljung_box(doc["models"][name], f"{where}: models.{name}")


def _ljung_box(entry: Mapping[str, Any], where: str) -> dict[str, float]:
    """The ``diagnostics.ljung_box.pvalue`` of each output of a model's entry (a model's
    entry already read by :meth:`MAModel.from_dict`), NaN where there is none (no such
    object: the diagnostics are notes).

    Raises
    ------
    DataFileError
        A p-value that is not null or a number in [0, 1].
    """
    out = {}
    for oname, o in entry["outputs"].items():
        diagnostics = o.get("diagnostics")
        test = diagnostics.get("ljung_box") if isinstance(diagnostics, Mapping) else None
        lb = test.get("pvalue") if isinstance(test, Mapping) else None
        if lb is not None and (isinstance(lb, bool) or not isinstance(lb, (int, float))
                               or not 0 <= lb <= 1):
            raise DataFileError(f"{where}.outputs.{oname}.diagnostics.ljung_box.pvalue: "
                                f"expected null or a number in [0, 1], got {lb!r}")
        out[oname] = math.nan if lb is None else float(lb)
    return out


def read_models(path: str | os.PathLike, names: Sequence[str] | None = None) -> ModelsFile:
    """Read and validate a ``models.json``, or the models ``names`` of a batch results file
    (``gtawid fit -o X.h5``: read model by model, the others are not read); errors name the
    file and the key path.

    Raises
    ------
    DataFileError
        The file is missing, not JSON, of another format, or a key is malformed.
    """
    doc = models_document(path, names) if is_batch_file(path) else _read_json(path)
    where = str(path)
    models = ModelSet.from_dict(doc, where=where)
    return ModelsFile(path=where, models=models, covariances=parameter_covariances(doc, where),
                      max_lags=_max_lags(doc, where), validate=validate_fraction(doc, where),
                      process=_process(doc, models, where),
                      gain_intervals=recorded_intervals(doc, where),
                      orders_at_edge=orders_at_edge(doc),
                      kernels=kernel_entries(doc, where))


def orders_at_edge(doc: Any) -> dict[str, dict[str, set[str]]]:
    """:attr:`ModelsFile.orders_at_edge` of a models document (a malformed or missing
    ``at_edge`` counts as none: it is a note, not a parameter)."""
    out: dict[str, dict[str, set[str]]] = {}
    for mname, oname, o in _outputs(doc):
        chans = o.get("channels")
        for u, ch in (chans.items() if isinstance(chans, dict) else ()):
            edge = ch.get("at_edge") if isinstance(ch, dict) else None
            if isinstance(edge, list) and "order" in edge:
                out.setdefault(mname, {}).setdefault(oname, set()).add(u)
    return out


DEFAULT_MODEL_RULE = defaults.MODEL_RULE
"""The model a command takes when no ``--model`` is given (:func:`default_model`), in
words for ``--help`` and the documentation (docs/models-json.md)."""


def default_model(names: Sequence[str]) -> str:
    """The model a command takes from a models file whose models are ``names`` when none
    is asked for: :data:`DEFAULT_MODEL_RULE`.

    Examples
    --------
    >>> [default_model(n) for n in (["1", "2", "general"], ["hand"], ["1", "2"])]
    ['general', 'hand', 'all']
    """
    names = list(names)
    if GENERAL in names:
        return GENERAL
    return names[0] if len(names) == 1 else "all"


def read_chosen(path: str | os.PathLike, model: str | None = None
                ) -> tuple[ModelsFile, str]:
    """:func:`read_models` of what ``--model model`` selects, and the model's name:
    ``model`` (an experiment's name, ``general`` or ``all``), or for None the
    :func:`default_model` of the file. A batch results file is read model by model: only
    its index and the model chosen (every model for ``all``)."""
    if model is None and is_batch_file(path):
        with BatchResults(path) as r:
            model = default_model(r.names())
    if model is None:
        mfile = read_models(path)
        return mfile, default_model(list(mfile.models.models))
    return read_models(path, None if model == "all" else [model]), model


def load_models(path: str | os.PathLike) -> ModelSet:
    """Only the :class:`ModelSet` of :func:`read_models`."""
    return read_models(path).models


def write_models(path: str | os.PathLike, document: Mapping[str, Any],
                 force: bool = False, process: Process | None = None) -> Path:
    """Write a models document atomically (refuses to overwrite without ``force``).

    ``document`` is what ``to_dict()`` of a :class:`ModelSet` or an
    :class:`~gtawid.ident.identify.Identification` gives; ``process``, when it is not the
    paper's (the default, recorded by its absence), is added as the key ``process``.
    """
    if document.get("format") != MODELS_FORMAT:    # a bug in the caller, not user input
        raise ValueError(f"not a {MODELS_FORMAT} document: format {document.get('format')!r}")
    document = {**document, **process_entry(process)}
    return write_json(path, document, force)
