# Each target creates .venv when missing and installs the package with all its extras.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-slow bench lint clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,notebooks,peers,control-suite]'
	@# gaitkit (the recorded walks) compiles a C extension: without a compiler its
	@# tests and notebook section say so and skip.
	$(BIN)/python -m pip install -q -e '.[recordings]' \
	  || echo "gaitkit did not install: the recorded-walk tests will be skipped"
	@# MJX's Warp implementation: wheels for common platforms only.
	$(BIN)/python -m pip install -q -e '.[warp]' \
	  || echo "warp-lang did not install: the Warp test will be skipped"
	@# Offscreen rendering of the biped needs EGL or OSMesa; install OSMesa if neither.
	@$(BIN)/python -c "import ctypes.util as u, sys; sys.exit(not (u.find_library('EGL') or u.find_library('OSMesa')))" \
	  || (command -v apt-get >/dev/null && apt-get install -y -q libosmesa6 >/dev/null) \
	  || echo "no EGL or OSMesa: the rendering test will be skipped"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/onn-jax train --out demo/train
	@echo "demo outputs: demo/train/ (metrics.json, params.npz, history.csv, checkpoint.npz, fit.png, learning_curve.png)"

# Two workers (pytest-xdist): much of the suite is XLA compiles, which use one core,
# so two at once use both cores of the CI machine. Modules marked xdist_group stay on
# one worker, which computes their expensive fixtures once. `make test` leaves out the
# few end-to-end checks marked slow (notebooks, several processes, Warp on a CPU);
# `make test-slow` runs them, and CI runs both. One BLAS thread a worker: OpenBLAS's
# threads spin while they wait, and two workers' spinning threads on two cores slowed
# NumPy's and SciPy's small products a hundredfold.
TEST_ENV := OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
test: $(STAMP)
	$(TEST_ENV) $(BIN)/python -m pytest -q -n 2 --dist loadgroup -m "not slow"

test-slow: $(STAMP)
	$(TEST_ENV) $(BIN)/python -m pytest -q -n 2 --dist loadgroup -m slow

# The CPU suite at sizes that finish in under 10 minutes on 2 cores, into bench/ (the
# committed figures in benchmarks/results/ come from the larger runs of benchmarks/README.md).
BENCH_OUT ?= bench
bench: $(STAMP)
	$(BIN)/python benchmarks/bench_simulate.py --sizes 256 4096 --out $(BENCH_OUT)
	$(BIN)/python benchmarks/bench_generation.py --sizes 4096 --samples 32 --repeats 1 \
	  --out $(BENCH_OUT)
	$(BIN)/python benchmarks/bench_natural_gradient.py --sizes 1 1024 --repeats 1 \
	  --max-size exact_dense=1024 enac_M64=1 enac_M630=1 --out $(BENCH_OUT)
	$(BIN)/python benchmarks/bench_scaling.py --particles 64 1024 4096 1048576 \
	  --run-max 4096 --fixed 1024 --repeats 1 --ng-size 64 --out $(BENCH_OUT)
	$(BIN)/python benchmarks/plot_scaling.py --results $(BENCH_OUT)
	$(BIN)/python benchmarks/bench_time_to_target.py --sizes 256 \
	  --skip numpy_algorithm1 --out $(BENCH_OUT)
	$(BIN)/python benchmarks/bench_mjx.py --sizes 64 --out $(BENCH_OUT)

lint: $(STAMP)
	$(BIN)/ruff format --check .
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) demo bench .pytest_cache
