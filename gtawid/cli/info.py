"""``gtawid info``: what an experiment store holds, and (``--verify``) whether it is intact."""

from __future__ import annotations

import click

from gtawid.cli import CliError, format_option, library_errors, main, print_table


@main.command()
@click.argument("store", type=click.Path(dir_okay=False))
@format_option()
@click.option("--verify", is_flag=True, default=False, show_default=True,
              help="Check every experiment's checksums (SHA-256, Fletcher-32) and schema "
                   "and print one line per experiment; exit 2 if any is damaged.")
def info(store: str, fmt: str, verify: bool) -> None:
    """List the experiments of STORE: one row per experiment.

    Columns: name, samples, period (s), measured (samples with every output measured),
    condition (key=value) and source (the CSV it came from, or "simulated"). For a
    store of a process other than the paper's, the text and md formats first name the
    process on a line of its own; the JSON has it as "process" (csv and latex hold the
    table only). With --verify: one line per experiment, "NAME: ok, sha256 ..." or
    "NAME: DAMAGED: <what is wrong>" (text); a table name, ok, message (md, csv, latex);
    or the JSON path, format, ok, experiments.

    \b
      gtawid info store.h5
      gtawid info store.h5 --verify
      gtawid info store.h5 --verify --format json
    """
    from gtawid import workflows

    if verify:
        with library_errors():
            checked = workflows.info(store, verify=True)
        if fmt == "text":
            click.echo(checked.summary(), nl=False)
        else:
            found = checked.to_dict()
            print_table(found["experiments"], fmt, as_json=found)
        if not checked.ok:
            bad = checked.damaged
            raise CliError(f"{store}: {len(bad)} of {len(checked.experiments)} damaged: "
                           f"experiment{'s' * (len(bad) > 1)} {', '.join(map(repr, bad))}")
        return
    with library_errors():
        result = workflows.info(store)
    heading = result.heading()
    if heading and fmt in ("text", "md"):
        click.echo(heading + "\n" * (fmt == "md"), nl=False)
    print_table(result.to_frame(), fmt, as_json=result.to_dict())
