# radarnav — two set-up commands on a fresh machine: `make demo` and `make test`.
PY      ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
OUT     ?= runs/demo
TEST_WORKERS ?= 4

.PHONY: demo test lint bench clean venv

venv: $(STAMP)

# Installing prints to stderr only, so `make bench` keeps a clean JSON stdout even on a first run.
$(STAMP): pyproject.toml
	@echo "installing radarnav into $(VENV) ..." >&2
	@test -x $(BIN)/python || $(PY) -m venv $(VENV) >&2
	@$(BIN)/python -m pip install --quiet --upgrade pip >&2
	@$(BIN)/python -m pip install --quiet -e '.[dev]' >&2
	@touch $(STAMP)

# The main job: the daemon flies the default paper mission against the bundled simulated vehicle
# (MAVLink over UDP, radar over Zenoh, all on loopback) and writes its report; then the paper's
# Fig. 4 (mapping along T1) and Fig. 5 (detector ROC) next to it.
demo: $(STAMP)
	rm -rf $(OUT)
	$(BIN)/radarnav replay missions/default.yaml --seed 0 --out $(OUT)/replay
	$(BIN)/radarnav map --world missions/worlds/paper-room.yaml --array 10x10 --trajectory T1 --out $(OUT)/map
	$(BIN)/radarnav roc --out $(OUT)/roc --quiet
	@echo "report: $(OUT)/replay/summary.json, trajectory.png, curves.png, map.pgm; figures in $(OUT)/map, $(OUT)/roc"

lint: $(STAMP)
	$(BIN)/ruff check planner sim radarnav tests
	$(BIN)/ruff format --check planner sim radarnav tests
	$(BIN)/mypy

# The suite on TEST_WORKERS processes (pytest-xdist); tests that share an expensive module fixture
# are one xdist_group and run on one worker (--dist loadgroup), in the order of tests/conftest.py.
# Four workers on two cores: about half of the suite's time is waiting on simulated flights, which
# the other workers fill (docs/testing.md, "Suite time").
test: $(STAMP) lint
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup --no-loadscope-reorder

bench: $(STAMP)
	@$(BIN)/python -m tests.bench

# Mutation testing (mutmut) of the safety-critical modules, one module at a time with only the tests
# that cover it (the table is tests/mutation.py; docs/testing.md records the last result). Not part of
# `make test`. MODULES= picks some (e.g. MODULES=planner/safety.py); JSON in runs/mutation/summary.json.
.PHONY: mutation
mutation: $(STAMP)
	$(BIN)/python -m tests.mutation $(MODULES)

clean:
	rm -rf $(VENV) runs .pytest_cache .mypy_cache .ruff_cache
