# gtawid: on a fresh machine `make reproduce` and `make test` are the only commands needed;
# both create .venv and install the package (with its test, plot, dask and study extras) first.
SHELL := bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help
.DELETE_ON_ERROR:
MAKEFLAGS += --no-builtin-rules

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
GTAWID := $(BIN)/gtawid
STAMP := $(VENV)/.installed
R := results
SEED ?= 0
# Study sizes (docs/reproducibility.md, "Study sizes"): `make reproduce` is the fast check
# (the goal: under 60 s of CPU on 2 cores): the paper's chain, this store on-line
# (ONLINE_SEEDS = 0: no simulated study) and the penetration study's small design (the
# paper's question, does the controller hold bb?, experiments/penetration.toml [study]).
# The big studies are their own targets and `make studies` runs them all (many CPU
# minutes): physics (the physics plant), recovery (SEEDS seeds), online-full (the on-line
# study over SEEDS seeds), control (CONTROL_SEEDS replicates), penetration-full (the
# design's [full]) and travel-speed (the 3-input worked example, ~40 s of CPU, most of it
# its structure search).
# Give a size on the command line with -B (`make -B control CONTROL_SEEDS=3`).
SEEDS ?= 20
ONLINE_SEEDS ?= 0
CONTROL_SEEDS ?= 10

.PHONY: help install test reproduce reproduce-results bench clean constraints docs \
        studies physics recovery online-full control penetration penetration-full intervals \
        realdata travel-speed

help:
	@echo "make reproduce  run the paper end to end into $(R)/ with the penetration study"
	@echo "                (installs first); only what is out of date with the code, the"
	@echo "                data or its inputs is redone"
	@echo "make test       run the test suite (installs first)"
	@echo "make bench      speed, start-up and recovery benchmarks -> $(R)/bench.md"
	@echo "make studies    the big studies (many CPU minutes), each also its own target:"
	@echo "                physics, recovery ($(SEEDS) seeds), online-full (the on-line study, $(SEEDS)"
	@echo "                seeds), control ($(CONTROL_SEEDS) replicates), penetration-full (the"
	@echo "                design's [full]), travel-speed (the 3-input worked example);"
	@echo "                penetration (its small [study]) is also in reproduce"
	@echo "make realdata   fit --validate on public DaISy sets against ARX-by-BIC and N4SID"
	@echo "                -> $(R)/realdata.md (DAISY=DIR: a folder of the DaISy files you downloaded)"
	@echo "make intervals  coverage of the recorded gain intervals (3 excitations) -> $(R)/intervals.md"
	@echo "make install    create $(VENV) and install gtawid[test,plot,dask,study] (editable),"
	@echo "                every package at the version constraints.txt pins"
	@echo "make constraints  rewrite constraints.txt from the installed $(VENV)"
	@echo "make docs       regenerate docs/cli-reference.md from every command's --help,"
	@echo "                docs/results.md's table from $(R)/, docs/performance.md's from bench.md"
	@echo "make clean      remove $(VENV) and caches (results/ is kept: it is committed)"

# constraints.txt pins every package to the version that wrote results/ (README,
# "Reproducible"); `make constraints` rewrites it from the installed .venv.
$(STAMP): pyproject.toml constraints.txt
	@echo "== installing gtawid into $(VENV) (versions pinned by constraints.txt)"
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test,plot,dask,study]'
	@# an editable install compiles nothing: byte-compile the package once, so that a
	@# fresh process does not compile its ~60 modules from source at every start-up
	@# (with PYTHONDONTWRITEBYTECODE=1 it would never write them; docs/performance.md)
	$(BIN)/python -m compileall -q gtawid
	@touch $@

install: $(STAMP)

constraints: $(STAMP)
	$(BIN)/python -m pip freeze --exclude-editable | grep -v '^gtawid' > constraints.txt

# the machine a timing was measured on: CPU model, cores, architecture
MACHINE = $$( (grep -m1 'model name' /proc/cpuinfo 2>/dev/null | cut -d: -f2 | sed 's/^ *//') \
            || true ), $$(nproc 2>/dev/null || echo '?') cores, $$(uname -m)
TIMED = TIMEFORMAT="== $@ took %R s wall, %U s user + %S s system CPU on $(MACHINE)"; time

# -n 2: two pytest-xdist workers (the 90 s budget is for 2 cores); --dist loadscope keeps
# a module's tests on one worker, so a module-scoped fixture is computed once.
test: $(STAMP)
	@$(TIMED) $(BIN)/python -m pytest -n 2 --dist loadscope --doctest-modules gtawid tests

# ---------------------------------------------------------------- the paper, end to end
# Every result is a file that depends on the code, the data and its inputs, so `make
# reproduce` redoes only what is out of date: nothing after no change, everything after
# a change of the code or of experiments/*.toml (or a fresh install: the stamp is new),
# the downstream files after a change of an input (results/models.json -> rga.md, ...).
# `make -B reproduce` redoes all; `make reproduce SEEDS=5` needs -B to take effect.
CODE := $(wildcard gtawid/*.py gtawid/*/*.py gtawid/*/*/*.py)
DATA := $(wildcard experiments/*.toml experiments/*.json)
DEPS := $(STAMP) $(CODE) $(DATA)

EXCITATION := $(addprefix $(R)/,excitation.csv excitation.txt excitation_xcorr.csv \
                fig5_excitation.png)
STORE := $(R)/store.h5
MODELS := $(R)/models.json
FIT := $(MODELS) $(R)/diagnostics.md $(R)/fit.txt
TABLE2 := $(foreach o,depression width,$(foreach x,csv md tex,$(R)/table2_$(o).$(x))) \
          $(R)/reproduction.md
RGA := $(R)/rga.md
ANALYSIS := $(R)/analysis.md $(addprefix $(R)/figures/,step_responses.png zeros.png \
              prediction_error.png)
RECOVERY := $(R)/recovery.md

$(R):
	mkdir -p $@

$(EXCITATION) &: $(DEPS) | $(R)
	@echo "== [1/6] excitation design (Fig. 5)"
	$(GTAWID) excite --seed $(SEED) --csv $(R)/excitation.csv --plot $(R)/fig5_excitation.png \
	  --xcorr $(R)/excitation_xcorr.csv --force \
	  | tee $(R)/excitation.txt

$(STORE): $(R)/excitation.csv $(DEPS) | $(R)
	@echo "== [2/6] simulate the six experiments of Table 1"
	$(GTAWID) simulate --excitation $< --seed $(SEED) --out $@ --force

$(FIT) &: $(STORE) $(DEPS)
	@echo "== [3/6] structure search and fits (individual + general)"
	$(GTAWID) fit $< --out $(MODELS) --report $(R)/diagnostics.md --force > $(R)/fit.txt

# What reads the fitted models, Table 2, the RGA, the process analysis (Section 7) and the
# on-line identification (Section 6: online.h5, Figs. 8-9, this store's errors; the study
# over ONLINE_SEEDS seeds: none), is one target run in one process (gtawid.cli.chain):
# the four as four gtawid processes imported numpy, pandas, scipy, h5py and matplotlib
# four times (~3-4 s of CPU of the ~13 s of the four). Any of them out of date redoes all
# four (they all depend on the models, which a change of the code or the data redoes).
# `make online-full` is the on-line study over $(SEEDS) seeds.
ONLINE := $(addprefix $(R)/,online.md online.h5 online.txt)
CHAIN := $(BIN)/python -m gtawid.cli.chain

$(TABLE2) $(RGA) $(ANALYSIS) $(ONLINE) &: $(MODELS) $(STORE) $(DEPS)
	@echo "== [4/6] Table 2 and Eq. 8 beside the paper, [5/6] static gains, relative gains,"
	@echo "   pairing, [6/6] process characteristics (Section 7), and on-line identification:"
	@echo "   the real-time model of Eq. 10 ($(ONLINE_SEEDS) seeds); one process"
	$(CHAIN) --stdout /dev/null -q report $(MODELS) --out $(R) --force \
	  ::: rga $(MODELS) $(STORE) --model all --format md --bootstrap 200 --seed $(SEED) \
	      --out $(RGA) --force \
	  ::: analyze $(MODELS) $(STORE) --model all --format md --plot $(R)/figures \
	      --out $(R)/analysis.md --force \
	  ::: --stdout $(R)/online.txt online $(STORE) --models $(MODELS) --out $(R)/online.h5 \
	      --plot $(R)/figures --report $(R)/online.md --seeds $(ONLINE_SEEDS) --force

recovery: $(RECOVERY)

$(RECOVERY): $(DEPS) | $(R)
	@echo "== structure recovery benchmark ($(SEEDS) seeds; CPU minutes: make studies)"
	$(GTAWID) recovery --seeds $(SEEDS) --out $@ --force

# ---------------------------------------------------------------- beyond the paper's tables
# A new result is a file target like the ones above: its recipe, its inputs and $(DEPS),
# `| $(R)` if it is first in the chain, and its name added to RESULTS below.

# the physics plant: six Table 1 conditions welded on it, fitted, set beside the paper;
# a study of `make studies` (about 70 s of CPU), not of reproduce
PHYSICS := $(addprefix $(R)/,physics.md physics_store.h5 physics_models.json physics_fit.txt \
             figures/physics.png)

physics: $(PHYSICS)

$(PHYSICS) &: $(DEPS) | $(R)
	@echo "== physics plant: simulate, fit, beside the paper and on held-out welds"
	$(GTAWID) -q simulate --plant physics --seed $(SEED) --out $(R)/physics_store.h5 --force
	$(GTAWID) fit $(R)/physics_store.h5 --out $(R)/physics_models.json --top 3 --force \
	  > $(R)/physics_fit.txt
	$(GTAWID) -q physics $(R)/physics_store.h5 --models $(R)/physics_models.json \
	  --out $(R)/physics.md --plot $(R)/figures/physics.png --force > /dev/null

# the on-line study over $(SEEDS) seeds (this store on-line is in the target of the
# models' readers above)
online-full: $(STAMP) $(MODELS) $(STORE) | $(R)
	@echo "== on-line study, $(SEEDS) seeds (CPU minutes) -> $(R)/online_full.md"
	mkdir -p $(R)/online_full
	$(GTAWID) online $(STORE) --models $(MODELS) --out $(R)/online_full/online.h5 \
	  --report $(R)/online_full.md --seeds $(SEEDS) --force > /dev/null

# ---------------------------------------------------------------- closed-loop control (Sec. 8)
# every controller on the six individual plants without disturbance (Figs. 10-11), then
# every scenario on CONTROL_PLANT (Figs. 13-19); CONTROL_SEEDS noise replicates; figures in
# $(R)/control/; a study of `make studies` (17 s of CPU per replicate), not of reproduce
CONTROL_PLANT ?= individual:3
CONTROL := $(R)/control.md

control: $(CONTROL)

$(CONTROL): $(DEPS) | $(R)
	@echo "== control: every controller on the paper's cells ($(CONTROL_SEEDS) seeds); figures in $(R)/control/"
	$(GTAWID) control --all --paper-set --plant $(CONTROL_PLANT) --seeds $(CONTROL_SEEDS) \
	  --seed $(SEED) --jobs 2 --format md --plot $(R)/control --out $@ --force

# ---------------------------------------------------------------- holding full penetration
# the back-side width bb in the loop on the physics plant: the bb model from physics welds,
# every controller tuned by one grid procedure, the open loop, paired comparisons with Holm
# (experiments/penetration.toml; docs/penetration.md). `make reproduce` runs the design's
# small [study]: open loop, fixed, adaptive-decoupling and full-rls (the paper's two claims)
# on the two in-reach scenarios and two blended plants, 3 seeds: 54 closed-loop runs, 30 on
# the physics plant (31 s of CPU measured under load). `make penetration-full` is its
# [full] (pi and the back-width objective too, every scenario, 10 seeds), a study of
# `make studies`
PENETRATION := $(R)/penetration.md

penetration: $(PENETRATION)

$(PENETRATION): $(DEPS) | $(R)
	@echo "== penetration: does a controller hold bb? figures in $(R)/penetration/"
	$(GTAWID) penetration --jobs 2 --out $@ --plot $(R)/penetration --force

penetration-full: $(STAMP) | $(R)
	@echo "== penetration, the full design (minutes of CPU) -> $(R)/penetration_full.md"
	$(GTAWID) penetration --full --jobs 2 --out $(R)/penetration_full.md \
	  --plot $(R)/penetration_full --force

# ---------------------------------------------------------------- any process: the worked example
# a 3-input 3-output process (experiments/travel_speed.toml: current, arc length, travel
# speed -> depression, width, back-side width) welded on its assumed true model
# (experiments/travel_speed_truth.json), identified end to end, with its 3x3 RGA; a study
# of `make studies` (about 40 s of CPU, 35 of them `fit --top 3`'s structure search over
# three inputs), not of reproduce
S3 := $(R)/travel_speed
SPEED := $(addprefix $(S3)/,store.h5 models.json fit.txt rga.md analysis.md control.txt \
           control_run.h5)

travel-speed: $(SPEED)

$(SPEED) &: $(DEPS) | $(R)
	@echo "== any process: the 3-input worked example (experiments/travel_speed.toml)"
	mkdir -p $(S3)
	$(GTAWID) -q simulate --process travel_speed --models experiments/travel_speed_truth.json \
	  --seed $(SEED) --out $(S3)/store.h5 --force > /dev/null
	$(GTAWID) fit $(S3)/store.h5 --out $(S3)/models.json --top 3 --force > $(S3)/fit.txt
	$(GTAWID) rga $(S3)/models.json $(S3)/store.h5 --format md \
	  --out $(S3)/rga.md --force
	$(GTAWID) analyze $(S3)/models.json $(S3)/store.h5 --format md --plot $(S3)/figures \
	  --out $(S3)/analysis.md --force
	$(GTAWID) control --models $(S3)/models.json --plant general --setpoint 10,150,115 \
	  --seed $(SEED) --out $(S3)/control_run.h5 \
	  --plot $(S3)/figures --force > $(S3)/control.txt

# ---------------------------------------------------------------- real data (DaISy)
# public DaISy sets (KU Leuven; heating system 1x1, CD player arm 2x2, evaporator 3x3,
# glass furnace 3x6, industrial dryer 3x3, heat exchanger 1x1, hair dryer 1x1, ball and
# beam 1x1, thermic wall 2x1), first 70 % estimation, last 30 % validation: `fit
# --validate` of each model class beside ARX-by-BIC and N4SID (benchmarks/realdata.py;
# 1,399 s of CPU, about 23 minutes, measured on the shared 2-core machine: 9-10 of them
# the evaporator's, 6-7 the glass furnace's). Not in `make studies`: the data are not in
# this repository, so DAISY is the folder of the DaISy files as distributed (results/realdata.md gives their
# provenance and checksums)
DAISY ?= $(firstword $(wildcard ../shared/data/daisy ../../shared/data/daisy))
REALDATA := $(R)/realdata.md

realdata: $(REALDATA)

$(REALDATA): $(DEPS) benchmarks/realdata.py $(wildcard experiments/daisy_*.toml) | $(R)
	@test -n "$(DAISY)" || { echo "make realdata: no folder of DaISy files: give DAISY=DIR" >&2; exit 2; }
	@echo "== real data: DaISy sets from $(DAISY) -> $@"
	$(BIN)/python benchmarks/realdata.py --data $(DAISY) --out $@ > /dev/null

RESULTS := $(EXCITATION) $(STORE) $(FIT) $(TABLE2) $(RGA) $(ANALYSIS) $(ONLINE) $(PENETRATION)

reproduce: $(STAMP)
	@$(TIMED) $(MAKE) --no-print-directory reproduce-results

reproduce-results: $(RESULTS)
	@echo "== done: results in $(R)/"

# the big studies, each its own target (many CPU minutes in all)
studies: $(STAMP)
	@$(TIMED) $(MAKE) --no-print-directory $(PHYSICS) $(RECOVERY) online-full $(CONTROL) \
	  penetration-full $(SPEED)

bench: $(STAMP) | $(R)
	$(BIN)/python benchmarks/bench.py --out $(R)/bench.md

# the coverage study of the gain intervals fit records (docs/intervals.md): ~280 s CPU
intervals: $(STAMP) | $(R)
	$(BIN)/python benchmarks/intervals.py --seeds 77 --out $(R)/intervals.md

# the generated docs (tests/test_docs.py fails when one drifts): the CLI reference from
# --help; docs/results.md's table from results/, docs/performance.md's numbers from
# results/bench.md (gtawid.cli.docs_pages: only the blocks between their markers)
docs: $(STAMP)
	$(BIN)/python -c "from gtawid.cli.reference import cli_reference; \
	  print(cli_reference(), end='')" > docs/cli-reference.md.tmp
	mv docs/cli-reference.md.tmp docs/cli-reference.md
	$(BIN)/python -m gtawid.cli.docs_pages

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .hypothesis
	find . -name __pycache__ -type d -prune -exec rm -rf {} +

