"""The progress bar of long commands (``fit`` of a batch, ``control --all``,
``penetration``): one ``progress(done, total)`` callback for every library function that
reports progress, drawn on stderr only when it is a terminal and ``-q`` is not given."""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable, Iterator, Sequence

import click

from gtawid.cli import quiet


@contextlib.contextmanager
def progress_bar(unit: str, labels: Sequence[str]) -> Iterator[Callable[[int, int], None] | None]:
    """A ``progress(done, total)`` callback drawing the items done, their rate (``unit``
    per second) and the time left; None (silent) off a terminal or with ``-q``.

    A ``total`` larger than the first one starts a second pass over the same items (the
    batch fit's general model): a new bar labelled ``labels[1]`` counts ``done - first``
    of ``total - first``, so that each bar counts items, not passes.
    """
    stream = sys.stderr
    if quiet() or not stream.isatty():
        yield None
        return
    state: dict = {"last": time.monotonic()}

    def progress(done: int, total: int) -> None:
        first = state.setdefault("first", total)
        offset = 0 if total == first else first
        if state.get("offset") != offset:
            if "bar" in state:
                state["bar"].__exit__(None, None, None)
            label = labels[0] if offset == 0 else labels[min(1, len(labels) - 1)]
            state.update(offset=offset, t0=state["last"], bar=click.progressbar(
                length=total - offset, label=label, file=stream, show_pos=True,
                show_eta=True, item_show_func=lambda rate: rate))
            state["bar"].__enter__()
        bar, state["last"] = state["bar"], time.monotonic()
        rate = (done - offset) / max(state["last"] - state["t0"], 1e-9)
        bar.update(done - offset - bar.pos, f"{rate:.1f} {unit}/s")

    try:
        yield progress
    finally:
        if "bar" in state:
            state["bar"].__exit__(None, None, None)
