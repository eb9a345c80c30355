"""``gtawid process show|check``: print or validate a process definition."""

from __future__ import annotations

import click

from gtawid.cli import CliError, REPORT_FORMATS, format_option, main, to_json


@main.group()
def process() -> None:
    """Process definitions: the inputs, outputs, units, operating point and ranges.

    A process file (TOML, format gtawid.process/1; docs/formats.md, "Process
    definitions") tells every command what the channels of a weld are. The default is the paper's, the
    [process] table of experiments/paper1996.toml.

    A shipped process is found by its name from any folder: paper1996, travel_speed.

    \b
      gtawid process show                      the paper's process
      gtawid process show travel_speed --format json
      gtawid process check my_process.toml     one line per problem, exit 2 if any
    """


@process.command()
@click.argument("file", required=False, type=click.Path(dir_okay=False))
@format_option(REPORT_FORMATS)
def show(file: str | None, fmt: str) -> None:
    """Print the process definition of FILE, or of a shipped process by name (default:
    the paper's)."""
    from gtawid import workflows
    done = workflows.run_process_show(file, fmt)
    click.echo(to_json(done.result.to_dict()) if fmt == "json" else done.text, nl=False)


@process.command()
@click.argument("file", type=click.Path(dir_okay=False))
def check(file: str) -> None:
    """Validate the process file FILE: one line per problem on standard error, exit 2
    if there is any; else one line saying it is valid."""
    from gtawid import workflows

    problems, proc = workflows.process_check(file)
    if problems:
        for line in problems[:-1]:
            click.echo(f"Error: {line}", err=True)
        raise CliError(problems[-1])
    click.echo(f"{file}: valid process {proc.describe()}: {len(proc.inputs)} input(s) "
               f"{', '.join(proc.input_names)}; {len(proc.outputs)} output(s) "
               f"{', '.join(proc.output_names)}")
