# Two entry points for a fresh machine; both create and fill .venv themselves.
#   make demo   the whole mission in the PyBullet twin on the default task: twin and runtime as separate processes
#               on loopback Zenoh; candidates -> ONNX CE ranking -> Drake planner in rank order -> Ruckig timing ->
#               approach, grasp, lift, transport, place, release; report, paths.png and run.gif in $(OUT)
#   make test   the default test suite (tests marked slow are left out; make test-all runs them)
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# learn: torch and onnx, for the CE model tests (parity, training, export)
EXTRAS ?= runtime,sim,dev,learn
OUT ?= out/demo

.PHONY: venv demo test test-all lint figures clean

$(BIN)/.installed-$(subst ,,$(EXTRAS)): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[$(EXTRAS)]"
	touch $@

venv: $(BIN)/.installed-$(subst ,,$(EXTRAS))

# the whole mission in the twin: twin and runtime as separate processes on loopback, report in $(OUT)
demo: venv
	$(BIN)/cograsp demo configs/tasks/default.yaml --out $(OUT)

test: venv
	$(BIN)/python -m pytest -q -m "not slow"

test-all: venv
	$(BIN)/python -m pytest -q

lint: venv
	$(BIN)/ruff check cograsp runtime drivers export sim_twin learning tests bench setup.py

# the pictures in docs/scenes.md
figures: venv
	$(BIN)/python docs/make_scene_figures.py

clean:
	rm -rf $(VENV) out .pytest_cache
