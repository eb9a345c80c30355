"""The reproduction report: fitted models set beside the paper's Table 2 and Eq. 8.

Builds frames (rendered by :mod:`gtawid.report.tables`) from a :class:`gtawid.core.model.ModelSet`
(``models.json``) and the paper's data (:mod:`gtawid.io.paper`): one Table 2 per subsystem
(depression, width) with the fitted structure, b0, static gains and sigma next to the
printed values and their differences, and the general model written out as Eq. 8.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gtawid.errors import AnalysisError
from gtawid.io.files import check_writable, write_each, write_text
from gtawid.core.model import GENERAL, MAModel, ModelSet, OutputModel
from gtawid.io.paper import Paper
from gtawid.report.tables import format_value, render

if TYPE_CHECKING:  # pandas is imported where a frame is built: quick start-up
    import pandas as pd

SYMBOLS = {"depression": "h", "width": "b", "current": "i", "arc_length": "l"}
"""The paper's one-letter names of the outputs and inputs."""


def table2_frame(models: ModelSet, paper: Paper, output: str) -> pd.DataFrame:
    """Table 2 of one subsystem: fitted values beside the printed ones.

    One row per experiment of the paper that ``models`` has. Columns per input ``x``:
    ``d_x``, ``d_x_paper``, ``M_x``, ``M_x_paper``, ``phi_x``, ``phi_x_paper``,
    ``phi_x_diff`` (fit - printed, output unit per input unit), then ``b0``, ``b0_paper``,
    ``sigma``, ``sigma_paper``, and the coefficients ``c_x`` / ``c_x_paper`` (model units:
    pixel per A or per mm; the paper prints b11 in units of 1e-2).
    """
    rows = []
    for r in paper.table2:
        if r.output != output or r.experiment not in models.models:
            continue
        om = models.models[r.experiment].outputs.get(output)
        if om is None:
            continue
        ref = r.output_model(corrected=True)
        rec: dict = {"experiment": r.experiment}
        for x in om.channels:
            ch, pc = om.channels[x], ref.channels[x]
            rec.update({f"d_{x}": ch.delay, f"d_{x}_paper": pc.delay,
                        f"M_{x}": ch.order, f"M_{x}_paper": pc.order,
                        f"phi_{x}": om.gain(x),
                        f"phi_{x}_paper": r.printed_static_gain[x],
                        f"phi_{x}_diff": om.gain(x) - r.printed_static_gain[x]})
        rec.update(b0=om.intercept_for(None), b0_paper=r.intercept,
                   sigma=om.sigma, sigma_paper=r.sigma)
        for x in om.channels:
            rec[f"c_{x}"] = tuple(np.round(om.channels[x].coefficients, 4))
            rec[f"c_{x}_paper"] = tuple(np.round(ref.channels[x].coefficients, 4))
        rows.append(rec)
    if not rows:
        raise AnalysisError(f"no fitted model of output {output!r} matches an experiment "
                            f"of Table 2 (names 1..6)")
    import pandas as pd

    return pd.DataFrame(rows)


def equation(model: OutputModel, output: str, digits: int = 4) -> str:
    """An output model written out as the paper writes Eq. 8.

    Examples
    --------
    >>> from gtawid.core.model import Channel, OutputModel
    >>> m = OutputModel({"current": Channel(9, 2, (0.0364, 0.0107)),
    ...                  "arc_length": Channel(16, 1, (-0.3845,))})
    >>> equation(m, "depression")
    "h'(k) = 0.0364 i(k-9-1) + 0.0107 i(k-9-2) - 0.3845 l(k-16-1) + e(k)"
    """
    terms = []
    for x, ch in model.channels.items():
        for j, c in enumerate(ch.coefficients, 1):
            terms.append((c, f"{SYMBOLS.get(x, x)}(k-{ch.delay}-{j})"))
    text = f"{SYMBOLS.get(output, output)}'(k) = "
    for n, (c, t) in enumerate(terms):
        mag = format_value(abs(c), digits)
        sign = ("-" if c < 0 else "") if n == 0 else (" - " if c < 0 else " + ")
        text += f"{sign}{mag} {t}"
    return text + " + e(k)"


def general_frame(models: ModelSet, paper: Paper) -> pd.DataFrame:
    """The general model's structure, static gains and sigma beside Eq. 8's."""
    if GENERAL not in models.models:
        raise AnalysisError("models.json has no general model (fit with --general)")
    fit, ref = models.models[GENERAL], paper.general
    rows = []
    for out, om in fit.outputs.items():
        pm = ref.outputs[out]
        for x, ch in om.channels.items():
            pc = pm.channels[x]
            rows.append({"output": out, "input": x, "d": ch.delay, "d_paper": pc.delay,
                         "M": ch.order, "M_paper": pc.order, "phi": om.gain(x),
                         "phi_paper": pc.static_gain,
                         "sigma": om.sigma, "sigma_paper": paper.general_sigma[out]})
    import pandas as pd

    return pd.DataFrame(rows)


@dataclass(frozen=True)
class ReproductionReport:
    """Table 2 (both subsystems) and Eq. 8, fitted beside printed."""

    table2: dict[str, pd.DataFrame]
    general: pd.DataFrame | None
    equations: dict[str, str]
    paper_equations: dict[str, str]

    def to_markdown(self) -> str:
        out = ["# Table 2 and Eq. 8 reproduced", "",
               "Fitted values beside the paper's printed ones (`_paper`), with the "
               "corrections of TRANSCRIPTION.md applied to the printed coefficients. "
               "Units: phi in pixel/A and pixel/mm, b0 and sigma in pixel.", ""]
        for out_name, df in self.table2.items():
            cols = [c for c in df.columns if not c.startswith("c_")]
            out += [f"## Table 2, {out_name} subsystem", "", render(df[cols], "md")]
        if self.general is not None:
            out += ["## Eq. 8, the general model", "", render(self.general, "md"),
                    "Fitted:", ""]
            out += [f"    {e}" for e in self.equations.values()]
            out += ["", "Printed (Eq. 8, illegible digits filled as flagged in the data "
                    "file):", ""]
            out += [f"    {e}" for e in self.paper_equations.values()]
            out.append("")
        return "\n".join(out) + "\n"

    def write(self, directory: str | os.PathLike, force: bool = False) -> list[Path]:
        """Write ``table2_<output>.{csv,md,tex}`` and ``reproduction.md`` into ``directory``."""
        d = Path(directory)
        files = {}
        for out_name, df in self.table2.items():
            for ext, fmt in (("csv", "csv"), ("md", "md"), ("tex", "latex")):
                files[d / f"table2_{out_name}.{ext}"] = render(df, fmt)
        files[d / "reproduction.md"] = self.to_markdown()
        for p in files:
            check_writable(p, force)
        return write_each(lambda p=p, text=text: write_text(p, text, force)
                          for p, text in files.items())


def check_paper_channels(models: ModelSet, paper: Paper) -> None:
    """Refuse models with an output or an input that Table 2 does not have (the physics
    plant's back_width): an :class:`AnalysisError` naming the model and the channel."""
    ref = paper.general.outputs
    inputs = list(dict.fromkeys(x for om in ref.values() for x in om.channels))
    for name, model in models.models.items():
        for kind, have, known in (("output", model.output_names, list(ref)),
                                  ("input", model.inputs, inputs)):
            other = [c for c in have if c not in known]
            if other:
                raise AnalysisError(f"model {name!r} has {kind} {other[0]!r}, which Table 2 "
                                    f"does not have (its {kind}s: {', '.join(known)}); "
                                    f"physics-plant models are set beside the paper by "
                                    f"gtawid physics")


def reproduction_report(models: ModelSet, paper: Paper) -> ReproductionReport:
    """Build the :class:`ReproductionReport` of a models file against the paper (its
    channels must be the paper's, :func:`check_paper_channels`)."""
    check_paper_channels(models, paper)
    outputs = next(iter(models.models.values())).output_names
    table2 = {o: table2_frame(models, paper, o) for o in outputs}
    gen = models.models.get(GENERAL)
    return ReproductionReport(
        table2=table2,
        general=general_frame(models, paper) if gen is not None else None,
        equations={o: equation(m, o) for o, m in gen.outputs.items()} if gen else {},
        paper_equations={o: equation(m, o) for o, m in paper.general.outputs.items()})
