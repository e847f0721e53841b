# Each target creates .venv when missing and installs the package with all its extras.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench lint clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,notebooks,peers]'
	@# Offscreen rendering of the biped needs EGL or OSMesa; install OSMesa if neither.
	@$(BIN)/python -c "import ctypes.util as u, sys; sys.exit(not (u.find_library('EGL') or u.find_library('OSMesa')))" \
	  || (command -v apt-get >/dev/null && apt-get install -y -q libosmesa6 >/dev/null) \
	  || echo "no EGL or OSMesa: the rendering test will be skipped"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/onn-jax train --out demo/train
	@echo "demo outputs: demo/train/ (metrics.json, params.npz, history.csv, fit.png, learning_curve.png)"

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_simulate.py

lint: $(STAMP)
	$(BIN)/ruff format --check .
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) demo .pytest_cache
