"""The progress bar of long commands (gtawid/cli/progress.py): drawn on a terminal only,
not with -q, one bar per pass counting items, not passes."""

import io
import sys

import click

from gtawid.cli import main
from gtawid.cli.progress import progress_bar


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_drawn_on_a_terminal_only_and_not_with_quiet(monkeypatch):
    with progress_bar("runs", ("closed-loop runs",)) as cb:   # stderr is not a terminal
        assert cb is None
    tty = Terminal()
    monkeypatch.setattr(sys, "stderr", tty)
    with progress_bar("runs", ("closed-loop runs",)) as cb:
        cb(5, 10)
        cb(10, 10)
    assert "closed-loop runs" in tty.getvalue() and "10/10" in tty.getvalue()
    assert "runs/s" in tty.getvalue()
    with click.Context(main) as ctx:
        ctx.meta["gtawid.quiet"] = True      # what `gtawid -q` sets
        with progress_bar("welds", ("welds",)) as cb:
            assert cb is None


def test_a_second_pass_is_a_second_bar_counting_items(monkeypatch):
    from gtawid.cli.fit import WELD_PASSES

    tty = Terminal()
    monkeypatch.setattr(sys, "stderr", tty)
    with progress_bar("welds", WELD_PASSES) as progress:
        progress(4, 10)
        progress(10, 10)
        progress(14, 18)                  # the general model's 2nd pass over 8 welds
        progress(18, 18)
    text = tty.getvalue()
    assert "welds " in text and "10/10" in text and "welds/s" in text
    assert "general model, 2nd pass" in text and "4/8" in text and "8/8" in text
    assert "18/18" not in text            # DONE/TOTAL counts welds, not passes
