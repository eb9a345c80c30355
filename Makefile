# gtawid: on a fresh machine `make reproduce` and `make test` are the only commands needed;
# both create .venv and install the package (with its test and plot extras) first.
SHELL := bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help
MAKEFLAGS += --no-builtin-rules

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
GTAWID := $(BIN)/gtawid
STAMP := $(VENV)/.installed
R := results
SEED ?= 0
SEEDS ?= 20

.PHONY: help install test reproduce bench clean FORCE

help:
	@echo "make reproduce  run the paper end to end into $(R)/ (installs first)"
	@echo "make test       run the test suite (installs first)"
	@echo "make bench      speed and recovery benchmarks -> $(R)/bench.md"
	@echo "make install    create $(VENV) and install gtawid[test,plot] (editable)"
	@echo "make clean      remove $(VENV) and caches (results/ is kept: it is committed)"

$(STAMP): pyproject.toml
	@echo "== installing gtawid into $(VENV)"
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -e '.[test,plot]'
	@touch $@

install: $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest --doctest-modules gtawid tests

# ---------------------------------------------------------------- the paper, end to end
# every run of `make reproduce` regenerates all of results/ (FORCE), in dependency order
FORCE:

$(R)/excitation.csv: $(STAMP) FORCE
	@echo "== [1/7] excitation design (Fig. 5)"
	$(GTAWID) excite --seed $(SEED) --csv $@ --plot $(R)/fig5_excitation.png \
	  --xcorr $(R)/excitation_xcorr.csv --force \
	  | tee $(R)/excitation.txt

$(R)/store.h5: $(R)/excitation.csv
	@echo "== [2/7] simulate the six experiments of Table 1"
	$(GTAWID) simulate --excitation $< --seed $(SEED) --out $@ --force

$(R)/models.json: $(R)/store.h5
	@echo "== [3/7] structure search and fits (individual + general)"
	$(GTAWID) fit $< --out $@ --report $(R)/diagnostics.md --force > $(R)/fit.txt

$(R)/reproduction.md: $(R)/models.json
	@echo "== [4/7] Table 2 and Eq. 8 beside the paper"
	$(GTAWID) report $< --out-dir $(R) --force > /dev/null

$(R)/rga.md: $(R)/models.json $(R)/store.h5
	@echo "== [5/7] static gains, relative gains, pairing"
	$(GTAWID) rga $< --model all --format md --store $(R)/store.h5 --bootstrap 200 --seed $(SEED) \
	  --out $@ --force

$(R)/analysis.md: $(R)/models.json $(R)/store.h5
	@echo "== [6/7] process characteristics (Section 7)"
	$(GTAWID) analyze $< --store $(R)/store.h5 --format md --plot $(R)/figures \
	  --out $@ --force

$(R)/recovery.md: $(STAMP) FORCE
	@echo "== [7/7] structure recovery benchmark ($(SEEDS) seeds)"
	$(GTAWID) recovery --seeds $(SEEDS) --out $@ --force

reproduce: $(R)/reproduction.md $(R)/rga.md $(R)/analysis.md $(R)/recovery.md $(R)/physics.md \
  $(R)/control.md
	@echo "== done: results in $(R)/"

# ---------------------------------------------------------------- the physics plant
# six Table 1 conditions welded on the physics plant, fitted, set beside the paper
$(R)/physics.md: $(STAMP) FORCE
	@echo "== physics plant: simulate, fit, beside the paper and on held-out welds"
	$(GTAWID) simulate --plant physics --seed $(SEED) --out $(R)/physics_store.h5 --force \
	  > /dev/null
	$(GTAWID) fit $(R)/physics_store.h5 --out $(R)/physics_models.json --top 3 --force \
	  > $(R)/physics_fit.txt
	$(GTAWID) physics $(R)/physics_store.h5 --models $(R)/physics_models.json --out $@ \
	  --plot $(R)/figures/physics.png --force > /dev/null

bench: $(STAMP)
	$(BIN)/python benchmarks/bench.py --out $(R)/bench.md

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .hypothesis
	find . -name __pycache__ -type d -prune -exec rm -rf {} +

# ---------------------------------------------------------------- closed-loop control (Sec. 8)
# every controller on the six individual plants without disturbance (Figs. 10-11), then
# every scenario on CONTROL_PLANT (Figs. 13-19); 10 noise replicates; figures in $(R)/control/
CONTROL_PLANT ?= individual:3
$(R)/control.md: $(STAMP) FORCE
	@echo "== control: every controller on the paper's cells (10 seeds)"
	$(GTAWID) control --all --paper-set --plant $(CONTROL_PLANT) --seeds 10 --seed $(SEED) \
	  --jobs 2 --format md --plot $(R)/control --out $@ --force
