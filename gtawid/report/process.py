"""The text and Markdown of a process definition (``gtawid process show``)."""

from __future__ import annotations

from gtawid.core.process import Process
from gtawid.report.tables import render


def process_rows(process: Process) -> list[dict]:
    """One row per input and output: role, name, symbol, unit, operating point, permitted
    range (inputs only) and description."""
    rows = []
    for role, variables in (("input", process.inputs), ("output", process.outputs)):
        for v in variables:
            lo, hi = process.permitted_range.get(v.name, (None, None))
            rows.append({"role": role, "name": v.name, "symbol": v.symbol, "unit": v.unit,
                         "operating_point": process.operating_point.get(v.name),
                         "low": lo, "high": hi, "description": v.description})
    return rows


def process_text(process: Process, markdown: bool = False) -> str:
    """The definition as text (aligned columns) or Markdown."""
    head = (f"process {process.name} ({process.digest}): {process.description}".rstrip(": ")
            if not markdown else f"# Process `{process.name}` ({process.digest})\n\n"
            f"{process.description}".rstrip())
    lines = [head, "",
             f"period T = {process.period:g} s; dead time before the first measurement "
             f"{process.dead_time:g} s", ""]
    lines.append(render(process_rows(process), "md" if markdown else "text").rstrip("\n"))
    for key, title in (("excitation", "excitation defaults"), ("search", "search grid")):
        table = getattr(process, key)
        if table:
            values = ", ".join(f"{k} = {list(v) if isinstance(v, tuple) else v}"
                               for k, v in table.items())
            lines += ["", f"{title}: {values}"]
    return "\n".join(lines) + "\n"
