"""``gtawid online``: the real-time model of Eq. 10 identified on-line, in batch or live."""

from __future__ import annotations

import json
import math

import click
from click.core import ParameterSource

from gtawid import defaults
from gtawid.cli import (CliError, experiment_names, library_errors, main,
                        process_option, refuse_unused, status)


def _numbers(values) -> str:
    return ",".join(f"{v:.6g}" for v in values)


def _finite(x):
    """``x`` with every non-finite float (NaN, inf) as None: strict JSON has neither."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def _events(counts) -> str:
    """``gated 2, covariance bounded 0, resets 0`` of one output's event counts."""
    return ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in counts.items())


def _text_line(fs) -> str:
    step, parts = fs.step, [f"t={fs.t:g}"]
    for o, theta in step.params.items():
        d = step.exact[o]
        est = " ".join(f"{v:.6g}" for v in theta[:2]) + (" ..." if theta.size > 2 else "")
        pred = step.predictions[o]
        held = f" held={_numbers(pred[d:])}" if pred.size > d else ""
        mark = (" (not measured)" if not step.measured[o]
                else " (gated: not used)" if step.gated.get(o) else "")
        parts.append(f"{o}{mark}: theta={est} pred={_numbers(pred[:d])}{held}")
    return " | ".join(parts)


def _json_line(fs, process: dict) -> str:
    """One sample as one JSON object; ``process`` (:func:`gtawid.io.process.process_entry`) ends each."""
    step, names = fs.step, fs.step.param_names
    out = {"t": fs.t, "line": fs.line, "k": step.k}
    for o, theta in step.params.items():
        out[o] = {"measured": step.measured[o], "gated": bool(step.gated.get(o, False)),
                  "params": dict(zip(names[o], theta.tolist())),
                  "bse": dict(zip(names[o], step.bse[o].tolist())),
                  "predictions": step.predictions[o].tolist(), "exact": step.exact[o],
                  "events": dict(step.events.get(o, {}))}
    return json.dumps(_finite({**out, **process}), allow_nan=False)


def _follow(done, estimator: str, fmt: str) -> None:
    """The steps along a log (``workflows.run_online`` with ``follow``), a line each."""
    name = done.source
    process = done.process_entry
    first, fs = True, None
    for fs in done.result:
        if first:
            exact = ", ".join(f"{o} 1..{d}" if d >= 1 else f"{o} none (delay 0)"
                              for o, d in fs.step.exact.items())
            status(f"following {name} ({estimator}): exact horizons {exact}"
                   f"; beyond, the last input is held ('held=')")
            first = False
        if not any(fs.step.measured.values()):
            continue
        click.echo(_json_line(fs, process) if fmt == "json" else _text_line(fs))
    if fs is not None:
        status("; ".join(f"{o}: {_events(c)}" for o, c in fs.step.events.items()))


def _gate(text: str) -> float | None:
    if text.strip().lower() == "none":
        return None
    try:
        k = float(text)
    except ValueError:
        k = math.nan
    if not (math.isfinite(k) and k > 0):
        raise CliError(f"--gate must be a number > 0 (robust sigmas) or none, got {text!r}")
    return k


def _forgetting_defaults() -> str:
    """``0.98 (rls, directional), 1 (full)``: the methods of each default factor."""
    by_value: dict[float, list[str]] = {}
    for method, mu in defaults.ONLINE_FORGETTING.items():
        by_value.setdefault(mu, []).append(method)
    return ", ".join(f"{mu:g} ({', '.join(m)})" for mu, m in by_value.items())


@main.command()
@click.argument("store", required=False, type=click.Path(dir_okay=False))
@click.option("--models", required=True, type=click.Path(dir_okay=False),
              help="models.json (from `gtawid fit`) holding the off-line model, or a batch "
                   "results file (fit -o X.h5; only --model is read).")
@click.option("--model", default="general", show_default=True,
              help="The model of models.json whose dynamic part y' of each output (the "
                   "paper's h', b') is used.")
@click.option("--estimator", type=click.Choice(defaults.ONLINE_ESTIMATORS),
              default=defaults.ONLINE_ESTIMATOR, show_default=True,
              help="rls = exponential forgetting; directional = Kulhavy directional "
                   "forgetting; window = least squares on the last N samples; full = RLS "
                   "over every coefficient of the model's structure plus b0 (of an ARX "
                   "model also its output lags a[1..na]).")
@click.option("--forgetting", type=float, default=None, metavar="MU",
              help=f"Forgetting factor in (0, 1]. Default: {_forgetting_defaults()}.")
@click.option("--window", type=int, default=None, metavar="N",
              help="Window of the window estimator, samples: of --estimator window, and "
                   "in batch mode of the summary's window rows whatever the estimator. "
                   f"Default: {defaults.ONLINE_WINDOW}.")
@click.option("--horizon", type=int, default=defaults.ONLINE_HORIZON, show_default=True,
              metavar="K",
              help="Largest prediction horizon, samples (of the process's period; the "
                   "paper's 0.5 s). Horizons above the output's smallest delay hold the "
                   "last input.")
@click.option("--p0", type=float, default=defaults.ONLINE_P0, show_default=True,
              help="Prior covariance P0 = p0 * I (sigma-free; prior theta0 = (offset, 1)).")
@click.option("--gate", default=f"{defaults.GATE_SIGMAS:g}", show_default=True, metavar="K|none",
              help="Innovation gate: a sample whose normalised innovation exceeds K robust "
                   "sigmas (1.4826 x the median |innovation| of the last 50) does not "
                   "update the estimate; after 3 in a row the gate opens (a lasting "
                   "change). none: no gate. Counted in the output (docs/online.md).")
@click.option("--p-max", type=float, default=defaults.ONLINE_P_MAX, show_default=True,
              metavar="X",
              help="Covariance bound: the largest eigenvalue of P is kept at most "
                   "X * p0 (exponential forgetting winds P up where the input stops "
                   "moving); counted in the output. inf: no bound.")
@click.option("--prior", type=click.Choice(defaults.ONLINE_PRIORS), default=defaults.ONLINE_PRIOR,
              show_default=True,
              help="Prior offset b0 of each output (the paper's b10, b20): the "
                   "experiment's own offset in the model (where it has one: the condition "
                   "is known) or the mean of its offsets.")
@click.option("--experiments", default=None, metavar="A,B,...",
              help="Only these experiments of the store. Default: all.")
@click.option("--out", "-o", type=click.Path(dir_okay=False), default=None,
              help="online.h5 to write (format gtawid.online/1, docs/formats.md); required "
                   "with a STORE. Default: none.")
@click.option("--plot", type=click.Path(file_okay=False), default=None, metavar="DIR",
              help="Write Fig. 8 (estimates) and Fig. 9 (predictions) into DIR. "
                   "Default: no figures.")
@click.option("--report", type=click.Path(dir_okay=False), default=None,
              help="Also write the summary as Markdown here (results/online.md). "
                   "Default: none.")
@click.option("--seeds", type=click.IntRange(min=0), default=defaults.ONLINE_SEEDS,
              show_default=True,
              help="With --report: append the simulated study over this many seeds "
                   "(fits a general model per seed; ~3 s of CPU per seed). The paper's "
                   "process only.")
@click.option("--follow", "follow", default=None, metavar="LOG.csv|-",
              help="Live: read a CSV log in the `load` format (columns t, the process's "
                   "inputs and outputs) line by line (- for standard input) and print the "
                   "estimates and predictions of each measured sample as it arrives. No "
                   "STORE. Default: batch mode.")
@click.option("--format", "fmt", type=click.Choice(["text", "md", "json"]), default="text",
              show_default=True, help="How results are printed (--follow: text or JSON lines).")
@click.option("--force", is_flag=True, help="Overwrite existing output files.")
@process_option
def online(store, models, model, estimator, forgetting, window, horizon, p0, gate, p_max,
           prior, experiments,
           out, plot, report, seeds, follow, fmt, force, process_file) -> None:
    """Identify the real-time model y = b0 + lambda y' of each output (Eq. 10: the paper's
    h = b10 + lambda1 h', b = b20 + lambda2 b') on-line, sample by sample, and predict
    1..K samples ahead.

    y' (the paper's h', b') is the off-line model's dynamic part, driven by the measured
    deviations of all the process's inputs (in their units; the paper's A, mm). The
    summary compares the RMS prediction errors (in the output's unit; the paper's
    pixel) of the fixed general model (offsets known), the real-time model with each
    estimator, full-parameter RLS and the noise floor. The process is --process, or the
    one the store and models record; --seeds is the paper's study only.

    \b
      gtawid online store.h5 --models models.json --out online.h5 --plot figures
      tail -f weld.csv | gtawid online --models models.json --follow -
    """
    from gtawid import workflows

    with library_errors():
        if estimator == "window" and forgetting is not None:
            raise CliError(f"--forgetting {forgetting:g} does nothing with --estimator "
                           f"window (least squares on the last N samples); give --window N")
        if follow is not None and estimator != "window" and window is not None:
            raise CliError(f"--window {window} is for --estimator window, not {estimator} "
                           f"(--follow runs the chosen estimator alone)")
        settings = dict(estimator=estimator, forgetting=forgetting, window=window,
                        horizon=horizon, p0=p0, prior=prior, gate=_gate(gate),
                        p_max=None if p_max == math.inf else p_max)
        if follow is not None and fmt == "md":
            raise CliError("--follow prints one line per sample: --format text or json, "
                           "not md")
        if follow is not None:
            refuse_unused({k: "with --follow (one line per sample, nothing written)"
                           for k in ("plot", "report", "experiments", "seeds", "force")})
            typed = click.get_current_context().get_parameter_source("prior")
            if follow == "-" and prior == "own" and typed != ParameterSource.DEFAULT:
                raise CliError("--prior own does nothing with --follow - (standard input "
                               "names no experiment, so the prior is the mean offset); "
                               "give --prior mean, or follow a LOG.csv named after its "
                               "experiment")
            if store is not None or out is not None:
                raise CliError("--follow reads a log, not a STORE; give no STORE and no --out")
            _follow(workflows.run_online(None, models, None, follow=follow, model=model,
                                         settings=settings, process_file=process_file),
                    estimator, fmt)
            return
        if store is None or out is None:
            raise CliError("give a STORE and --out online.h5 (or --follow LOG.csv)")
        if report is None:
            refuse_unused({"seeds": "without --report (the study is part of the report)"})
        done = workflows.run_online(store, models, out, model=model, settings=settings,
                                    experiments=experiment_names(experiments), plot=plot,
                                    report=report, seeds=seeds, force=force,
                                    process_file=process_file)
    result = done.result
    if fmt == "json":
        click.echo(json.dumps({**result.to_dict(), **done.process_entry}, indent=1))
    else:
        from gtawid.report.tables import render

        table = render(result.to_frame(), fmt)
        click.echo(table, nl=not table.endswith("\n"))
    held = ", ".join(f"{o} beyond {d}" for o, d in result.exact.items())
    status(f"horizons that hold the last input: {held}")
    status(f"{estimator}, all welds: "
           + "; ".join(f"{o}: {_events(c)}" for o, c in result.events().items()))
    for f in done.files:
        status(f"wrote {f}")
