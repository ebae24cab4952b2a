# The two commands that do everything on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
BENCH_STAMP := $(VENV)/.installed-bench

.PHONY: all venv test demo bench bench-tcmpc-paper bench-pild-paper lint typecheck clean packaging-check

all: test

KERNEL_SOURCES := $(wildcard plant_sitl/physics/csrc/*.[ch] plant_sitl/onboard/csrc/*.[ch] plant_sitl/onboard/inner_loops/*.c)

$(STAMP): pyproject.toml $(KERNEL_SOURCES)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

$(BENCH_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,bench]'
	touch $(BENCH_STAMP)

venv: $(STAMP)

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy companion plant_sitl mavlink_bridge
	$(PY) -m pytest -q

# pip install . (not editable) into a fresh venv, then `companion demo` from outside the checkout (.ci/run runs it)
packaging-check:
	PYTHON=$(PYTHON) bash .ci/packaging_check.sh

demo: $(STAMP)
	$(VENV)/bin/companion demo --report runs/demo

bench: $(BENCH_STAMP)
	$(VENV)/bin/companion bench all

# seed 000 (issue 16): the acceptance run behind configs/results/bench_tcmpc_paper and the README table (~15-40 min)
bench-tcmpc-paper: $(BENCH_STAMP)
	nice -n 10 $(VENV)/bin/companion bench tcmpc_paper --seeds 10 --jobs 2 --report configs/results/bench_tcmpc_paper
	$(PY) -m companion.experiments.tcmpc_000.tcmpc_readme
# seed 001's four scenarios, 10 seeds x 3 controllers over UDP in lockstep (~12 min on 2 cores)
bench-pild-paper: $(BENCH_STAMP)
	$(VENV)/bin/companion bench pild_paper --seeds 10 --jobs 2 --report runs/bench_pild_paper

lint: $(STAMP)
	$(VENV)/bin/ruff check .

typecheck: $(STAMP)
	$(VENV)/bin/mypy companion plant_sitl mavlink_bridge

clean:
	rm -rf $(VENV) runs .pytest_cache .mypy_cache .ruff_cache
