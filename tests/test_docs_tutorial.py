"""docs/tutorial.md prints what the commands print.

Every ``$ gtawid ...`` line inside a fenced block of the tutorial is run, in the order
of the page, in one temporary folder (so a command finds the files the earlier ones
wrote), through :class:`click.testing.CliRunner` in this process (the commands' imports
are paid once). The lines after a command, up to the next ``$`` line or the end of the
block, are what it prints on stdout and stderr together, as a terminal shows them. The
oracle is the command itself: the tutorial's text is compared with what it prints now.

The rule for comparing (:func:`matches`), also said at the top of the tutorial:

- a line that is only ``...`` (or ``…``) stands for any run of lines, none included;
- the time a command measured, ``in 0.42 s``, matches any time;
- a number may differ by one unit in its last printed digit (of the finer of the two, so
  ``0.232`` matches ``0.2321`` but not ``0.2322``), as another CPU's last bits may print
  it (README, "Reproducible"); runs of spaces compare as one space, so a
  number one character wider may shift a table's columns. On the machine that wrote the
  tutorial the numbers are the same digits;
- trailing blank lines are ignored;
- a command whose shown output ends in an ``Error: ...`` line must exit with code 2,
  every other one with 0.

A block right after a line ``<!-- not run: REASON -->`` is not run (its commands need
data that are not in the repository, or are slow). A ``$`` line of another program than
gtawid is not allowed in a block that is run: its files would be missing.
"""

from __future__ import annotations

import glob
import re
import shlex
from functools import lru_cache
from pathlib import Path

import pytest
from click.testing import CliRunner

from gtawid.cli import main

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "docs" / "tutorial.md"
NOT_RUN = re.compile(r"^<!-- not run: (.+) -->$")


def commands(text: str) -> tuple[list[tuple[int, str, list[str]]], list[str]]:
    """The ``$ gtawid`` commands of the page in order, as (line number, command line,
    shown output lines), and the reasons of the blocks marked not run."""
    out, skipped = [], []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        if not lines[i].startswith("```"):
            i += 1
            continue
        reason = next((NOT_RUN.match(lines[k]).group(1) for k in (i - 1, i - 2)
                       if k >= 0 and NOT_RUN.match(lines[k])), None)
        end = next(k for k in range(i + 1, len(lines)) if lines[k].startswith("```"))
        block = lines[i + 1:end]
        if reason is not None:
            skipped.append(reason)
        else:
            for n, line in enumerate(block):
                if not line.startswith("$ "):
                    continue
                assert line.startswith("$ gtawid "), \
                    f"tutorial.md:{i + 2 + n}: a block that is run has {line!r}"
                shown = []
                for following in block[n + 1:]:
                    if following.startswith("$ "):
                        break
                    shown.append(following)
                out.append((i + 2 + n, line[2:], shown))
        i = end + 1
    return out, skipped


NUMBER = re.compile(r"-?\d+(?:,\d{3})*(?:\.\d+)?(?:e[-+]?\d+)?")
TIME = re.compile(r"\bin \d+(?:\.\d+)? s\b")


def _parts(line: str) -> tuple[list[str], list[str]]:
    line = TIME.sub("in <time> s", line)
    texts = [re.sub(r"\s+", " ", t) for t in NUMBER.split(line)]
    return texts, NUMBER.findall(line)


def _unit(printed: str) -> float:
    """One unit of the last printed digit of a number as printed (``0.2322``: 1e-4)."""
    mantissa, _, exponent = printed.lower().replace(",", "").partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 10.0 ** (int(exponent or 0) - decimals)


def line_matches(shown: str, printed: str) -> bool:
    """One shown line against one printed line (the rule of the module docstring)."""
    if shown == printed:
        return True
    (texts_a, nums_a), (texts_b, nums_b) = _parts(shown), _parts(printed)
    if texts_a != texts_b or len(nums_a) != len(nums_b):
        return False
    return all(abs(float(a.replace(",", "")) - float(b.replace(",", "")))
               <= min(_unit(a), _unit(b)) * 1.000001 for a, b in zip(nums_a, nums_b))


def matches(shown: list[str], printed: list[str]) -> bool:
    """The shown lines against the printed ones, ``...`` lines standing for any run."""
    def trim(lines):
        lines = [line.rstrip() for line in lines]
        while lines and not lines[-1]:
            lines.pop()
        return lines

    shown, printed = trim(shown), trim(printed)

    @lru_cache(maxsize=None)
    def from_(i: int, j: int) -> bool:
        if i == len(shown):
            return j == len(printed)
        if shown[i].strip() in ("...", "…"):
            return any(from_(i + 1, k) for k in range(j, len(printed) + 1))
        return j < len(printed) and line_matches(shown[i], printed[j]) and from_(i + 1, j + 1)

    return from_(0, 0)


def test_the_comparison_rule():
    printed = ["a  0.2322  x", "b", "c", "scored in 0.42 s -> m.json"]
    assert matches(["a  0.2322  x", "...", "scored in 0.81 s -> m.json", ""], printed)
    assert matches(["a  0.2323  x", "…", "c", "...", "scored in 9 s -> m.json"], printed)
    assert not matches(["a  0.2324  x", "...", "scored in 0.81 s -> m.json"], printed)
    assert not matches(["a  0.23  x", "...", "scored in 0.81 s -> m.json"], printed)
    assert not matches(["a  0.2322  x", "b", "scored in 0.42 s -> m.json"], printed)
    assert matches(["a  0.2322  x", "..."], printed)
    assert not matches(["a  0.2322  x"], printed)
    assert matches(["2,129,400 structures"], ["2,129,401 structures"])
    assert not matches(["2,129,400 structures"], ["2,129,402 structures"])
    assert matches(["x 1.773e-11"], ["x 1.774e-11"])
    assert matches(["0.232"], ["0.2321"]) and not matches(["0.232"], ["0.2322"])
    assert not matches(["x 1.773e-11"], ["x 1.773e-10"])
    assert not matches(["depression  0.254"], ["width  0.254"])


def test_the_tutorials_commands_are_found():
    found, skipped = commands(TUTORIAL.read_text())
    names = [command.split()[1] for _, command, _ in found]
    assert names[:4] == ["excite", "simulate", "info", "fit"]
    assert {"rga", "export", "load"} <= set(names)
    assert len(found) >= 12 and skipped


def _argv(command: str, cwd: Path) -> list[str]:
    words = shlex.split(command, comments=True)[1:]          # without "gtawid"
    out = []
    for word in words:
        hits = sorted(glob.glob(word, root_dir=cwd)) if any(c in word for c in "*?[") else []
        out.extend(hits or [word])
    return out


def test_every_command_prints_what_the_tutorial_shows(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    found, _ = commands(TUTORIAL.read_text())
    runner = CliRunner()
    for line_no, command, shown in found:
        r = runner.invoke(main, _argv(command, tmp_path), catch_exceptions=False)
        printed = r.output.splitlines()
        fails = [line for line in shown if line.strip()][-1:] != [] and \
            [line for line in shown if line.strip()][-1].startswith("Error: ")
        assert r.exit_code == (2 if fails else 0), \
            f"tutorial.md:{line_no}: `{command}` exited {r.exit_code}:\n{r.output}"
        assert matches(shown, printed), (
            f"tutorial.md:{line_no}: `{command}` now prints:\n{r.output}\n"
            f"the tutorial shows:\n" + "\n".join(shown))
