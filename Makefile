# graspfactory — the two commands a fresh machine needs are `make demo` and `make test`.
SHELL := /bin/bash
export MUJOCO_GL ?= egl
export RAY_USAGE_STATS_ENABLED := 0
PY := .venv/bin/python
GF := .venv/bin/graspfactory

.PHONY: setup demo test test-all lint bench lock clean

setup:                     ## install Debian packages + .venv from requirements.lock (idempotent)
	@bash scripts/install.sh

lock:                      ## refresh requirements.lock to the newest versions pyproject.toml allows
	@bash scripts/lock.sh

demo: setup                ## generate the quickstart dataset into ./out and print what was made
	@$(GF) generate scene_specs/quickstart.yaml --out out/quickstart.zarr --overwrite \
	  || { $(GF) inspect out/quickstart.zarr; echo "make demo: generate failed (see above)" >&2; exit 1; }
	$(GF) inspect out/quickstart.zarr

test: setup                ## the default test suite (what CI runs)
	$(PY) -m pytest -q

test-all: setup            ## every test, slow ones included
	$(PY) -m pytest -q -m ""

lint: setup
	$(PY) -m ruff check factory labelers models benchmarks reports tests

bench: setup               ## performance scripts (print figures; see docs/PERFORMANCE.md)
	$(PY) -m graspfactory.benchmarks.perf.factory_throughput
	$(PY) -m graspfactory.benchmarks.perf.labelers_throughput
	$(PY) -m graspfactory.benchmarks.perf.models_latency
	$(PY) -m graspfactory.benchmarks.perf.convert_throughput

clean:
	rm -rf out .pytest_cache
