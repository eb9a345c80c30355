"""The command line under any process: appending welds, the ``process`` key,
a closed pipe, the help of per-channel options.

- ``simulate --models --append`` numbers the new welds after the store's (weld k's data
  from ``(seed, k)`` alone, so appending in batches gives the bytes of one run);
- ``online`` and ``control --format json`` carry the key ``process`` (the definition, as
  ``models.json`` has it) for a process other than the paper's, and not for the paper's;
- a standard output closed early (``gtawid ... | head -1``) ends quietly, exit 141,
  nothing on standard error (real subprocesses and pipes);
- ``--help`` of the options that take any process speaks of the process, not the paper.

Oracles: a single ``simulate --welds N`` run (the bytes of the store), the models file's
own ``process`` key (read as JSON), the exit status and the bytes of standard error.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from gtawid.cli import main
from gtawid.io.store import read_experiments, write_experiments
from helpers import assert_user_error, run

ROOT = Path(__file__).resolve().parents[1]
THREE = ROOT / "experiments" / "travel_speed.toml"
TRUTH = ROOT / "experiments" / "travel_speed_truth.json"
STORE = ROOT / "results" / "store.h5"
MODELS = ROOT / "results" / "models.json"


def _weld(out: Path, *extra) -> None:
    res = run("-q", "simulate", "--process", THREE, "--models", TRUTH, "--out", out, *extra)
    assert res.exit_code == 0, res.output


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    """(store, models.json, its ``process`` key, a log CSV) of the worked example."""
    d = tmp_path_factory.mktemp("three")
    store, models, log = d / "s.h5", d / "m.json", d / "1.csv"
    _weld(store, "--welds", "2")
    res = run("-q", "fit", store, "-o", models, "--max-delay", "4", "--max-order", "2",
              "--jobs", "1")
    assert res.exit_code == 0, res.output
    read_experiments(store)[0].to_frame().to_csv(log, index=False, na_rep="")
    key = json.loads(models.read_text())["process"]
    assert key["name"] == "travel_speed"
    return store, models, key, log


# -------------------------------------------------------------- 1. simulate --append
def test_append_numbers_the_welds_after_the_store_and_gives_one_run_bytes(tmp_path):
    out, once = tmp_path / "a.h5", tmp_path / "once.h5"
    _weld(out, "--welds", "2")
    first = out.read_bytes()
    copy = tmp_path / "copy.h5"
    shutil.copyfile(out, copy)
    _weld(out, "--welds", "1", "--append")
    _weld(out, "--welds", "1", "--append")     # after an appended weld too
    exps = read_experiments(out)
    assert [e.name for e in exps] == ["1", "2", "3", "4"]
    assert [e.attrs["weld"] for e in exps] == list(range(1, 5))
    # weld k's data come from (seed, k) alone: batches 2 + 1 + 1 are one run of 4
    # (2 + 2 + 3 and 7 were twice the welds)
    _weld(once, "--welds", "4")
    assert out.read_bytes() == once.read_bytes()
    # the first welds are unchanged; the appended ones differ (their own streams)
    old = read_experiments(copy)
    for a, b in zip(old, exps[:2]):
        np.testing.assert_array_equal(a.inputs, b.inputs)
        np.testing.assert_array_equal(a.outputs, b.outputs)
    for a, b in zip(exps[:2], exps[2:4]):
        assert not np.array_equal(a.inputs, b.inputs)
        assert not np.allclose(a.outputs, b.outputs, equal_nan=True)
    # the same command on the same store gives the same bytes
    _weld(copy, "--welds", "2", "--append")
    again = tmp_path / "again.h5"
    again.write_bytes(first)
    _weld(again, "--welds", "2", "--append")
    assert copy.read_bytes() == again.read_bytes()


def test_append_with_force_replaces_welds_one_to_n_and_plain_runs_start_at_one(tmp_path):
    out = tmp_path / "a.h5"
    _weld(out, "--welds", "3")
    before = read_experiments(out)
    _weld(out, "--welds", "2", "--append", "--force", "--seed", "5")
    after = read_experiments(out)
    assert [e.name for e in after] == ["1", "2", "3"]
    assert [e.attrs["seed"] for e in after] == [5, 5, 0]
    assert not np.array_equal(before[0].inputs, after[0].inputs)
    np.testing.assert_array_equal(before[2].outputs, after[2].outputs)
    # without --append an existing store is still refused, and --force starts at 1 again
    assert_user_error(run("simulate", "--process", THREE, "--models", TRUTH, "--out", out),
                      "--force")
    _weld(out, "--welds", "1", "--force")
    assert [e.name for e in read_experiments(out)] == ["1"]


def test_append_after_names_that_are_not_numbers(tmp_path):
    out = tmp_path / "a.h5"
    _weld(out, "--welds", "1")
    e, = read_experiments(out)
    write_experiments(out, [replace(e, name="x"), replace(e, name="09")], force=True)
    _weld(out, "--welds", "1", "--append")
    assert [e.name for e in read_experiments(out)] == ["x", "09", "10"]


def test_append_on_a_pooled_model_names_the_weld_it_has_no_intercept_for(three, tmp_path):
    store, models, _, _ = three          # fitted on welds 1, 2: an intercept for each
    out = tmp_path / "a.h5"
    shutil.copyfile(store, out)
    before = out.read_bytes()
    assert_user_error(run("simulate", "--models", models, "--out", out, "--welds", "1",
                          "--append"), "none for weld '3'", "--append")
    assert out.read_bytes() == before


# ------------------------------------------------- 2. the process in online/control JSON
def _json(*args):
    res = run(*args, "--format", "json")
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def _json_lines(*args):
    res = run(*args, "--format", "json")
    assert res.exit_code == 0, res.output
    lines = [json.loads(x) for x in res.stdout.splitlines()]
    assert len(lines) > 100             # one object per measured sample
    return lines


def test_online_and_control_json_carry_the_models_process(three, tmp_path):
    store, models, key, log = three
    # one weld of the two (the key does not depend on how many; ~1 s of CPU less)
    got = _json("online", store, "--models", models, "-o", tmp_path / "o.h5",
                "--experiments", "1")
    assert got["process"] == key and {"model", "settings", "rms"} <= set(got)
    assert {r["experiment"] for r in got["rms"]} == {"1"}
    res = run("online", "--models", models, "--follow", log, "--format", "json")
    assert res.exit_code == 0, res.output
    lines = [json.loads(x) for x in res.stdout.splitlines()]
    assert len(lines) > 100             # one object per measured sample
    for line in lines:
        assert line["process"] == key and "back_width" in line
    # the status line (of the same run): horizons 1..d exact, d an output's smallest
    # delay; none for d = 0
    general = json.loads(models.read_text())["models"]["general"]["outputs"]
    want = ", ".join(f"{o} 1..{d}" if d else f"{o} none (delay 0)"
                     for o, d in ((o, min(c["delay"] for c in v["channels"].values()))
                                  for o, v in general.items()))
    assert f"exact horizons {want};" in res.stderr, res.stderr
    got = _json("control", "--models", models, "--plant", "general", "--noiseless")
    assert got["process"] == key and "iae_bb" in got["metrics"]
    got = _json("control", "--models", models, "--all", "--seeds", "1", "--plants",
                "general", "--controllers", "fixed")
    assert got["process"] == key and got["summary"]


def test_the_paper_json_has_no_process_key(tmp_path):
    got = _json("online", STORE, "--models", MODELS, "-o", tmp_path / "o.h5",
                "--experiments", "1")
    assert "process" not in got and "rms" in got
    log = tmp_path / "1.csv"
    read_experiments(STORE, ["1"])[0].to_frame().to_csv(log, index=False, na_rep="")
    assert all("process" not in line
               for line in _json_lines("online", "--models", MODELS, "--follow", log))
    got = _json("control", "--noiseless")
    assert "process" not in got and "metrics" in got
    got = _json("control", "--models", MODELS, "--noiseless", "--process",
                ROOT / "experiments" / "paper1996.toml")
    assert "process" not in got


# ------------------------------------------------------- 3. a closed standard output
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(
    [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
GTAWID = [sys.executable, "-m", "gtawid"]


def _into_closed_pipe(*args):
    """Run gtawid with a standard output whose reader closed before the first write."""
    r, w = os.pipe()
    os.close(r)
    try:
        return subprocess.run([*GTAWID, *map(str, args)], stdout=w, stderr=subprocess.PIPE,
                              env=ENV, timeout=120)
    finally:
        os.close(w)


@pytest.mark.parametrize("args", [("-q", "process", "show", "--format", "json"),
                                  ("--help",), ("process", "show", "--help")])
def test_a_closed_stdout_ends_quietly_with_141(args):
    done = _into_closed_pipe(*args)
    assert (done.returncode, done.stderr) == (141, b"")


def test_follow_piped_into_head_ends_quietly(three):
    """``tail -f log.csv | gtawid online --follow - | head -1``: the reader goes after the
    first line, and the next line the command writes ends it."""
    _, models, _, log = three
    rows = log.read_text().splitlines(keepends=True)
    proc = subprocess.Popen([*GTAWID, "-q", "online", "--models", str(models), "--follow",
                             "-", "--format", "json"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV)
    try:
        proc.stdin.write("".join(rows[:30]).encode())     # the first measured at row 22
        proc.stdin.flush()
        assert json.loads(proc.stdout.readline())["process"]["name"] == "travel_speed"
        proc.stdout.close()                               # head -1 has its line
        proc.stdin.write("".join(rows[30:]).encode())
        proc.stdin.close()
        assert proc.wait(timeout=120) == 141
        assert proc.stderr.read() == b""
    finally:
        proc.kill()
        proc.wait()


def test_a_broken_pipe_that_is_not_stdout_stays_an_os_error():
    """A broken pipe with standard output open (an output on a FIFO whose reader went)
    is an OS error like any other: one ``Error:`` line, exit 2."""
    script = ("import sys, gtawid.io.process as p\n"
              "def broken(*a, **k):\n"
              "    raise BrokenPipeError(32, 'Broken pipe', 'fifo.json')\n"
              "p.read_process = broken\n"
              "from gtawid.cli import main\n"
              "main(['process', 'show', sys.argv[1]], prog_name='gtawid')\n")
    done = subprocess.run([sys.executable, "-c", script, str(THREE)], env=ENV,
                          capture_output=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr == b"Error: fifo.json: [Errno 32] Broken pipe\n"
    assert done.stdout == b""


# ------------------------------------------------------- 4. help of any process's options
PAPER_METAVARS = ("H,B", "N2H,N2B", "N1H,N1B", "AH,AB", "LI,LL", "A,MM")


@pytest.mark.parametrize("name, per", [("setpoint", "output"), ("horizon", "output"),
                                       ("first", "output"), ("alpha", "output"),
                                       ("weights", "input"), ("rate", "input")])
def test_control_per_channel_options_speak_of_the_process(name, per):
    param = next(p for p in main.get_command(None, "control").params if p.name == name)
    # the paper's two channels (h, b; current, arc length) were the metavars before
    assert param.metavar.endswith(",...") and param.metavar not in PAPER_METAVARS
    assert f"one per {per}" in param.help, param.help
    help_text = " ".join(CliRunner().invoke(main, ["control", "--help"]).stdout.split())
    assert f"--{name} {param.metavar}" in help_text


def test_help_keeps_the_paper_as_the_example_in_words():
    control = " ".join(run("control", "--help").stdout.split())
    for text in ("(the paper's: h* in pixel_y, b* in pixel_x)", "(the paper's: A, mm)",
                 "(the paper's: per A^2, per mm^2;", "(the paper's: 105-135 A, 1-5 mm)"):
        assert text in control, text
    online = " ".join(run("online", "--help").stdout.split())
    for text in ("(the paper's h', b')", "(the paper's b10, b20)", "the paper's 0.5 s"):
        assert text in online, text
    assert "(A, mm)" not in online and "(pixel)" not in online

