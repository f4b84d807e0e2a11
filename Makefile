# Two commands do all the set-up on a fresh Debian machine:
#   make run   [PORT=8000]  -> venv, install, start the console at http://127.0.0.1:$(PORT)
#   make test               -> venv, test extras, Debian chromium, ruff, the test suite
PYTHON ?= python3
PORT ?= 8000
HOST ?= 127.0.0.1
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip

.PHONY: run test lint fuzz soak install install-test web chromium postgresql kill-test experiments bench clean

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -e .
	$(PY) -m sim.warm
	touch $@

$(VENV)/.installed-test: $(VENV)/.installed pyproject.toml
	$(PIP) install -q -e '.[test]'
	touch $@

install: $(VENV)/.installed web

install-test: $(VENV)/.installed-test web chromium postgresql

# Third-party browser code comes from npm, pinned by web/package-lock.json, served locally.
web:
	@if [ -f web/package.json ]; then \
	  if [ ! -d web/node_modules ] || [ web/package-lock.json -nt web/node_modules/.package-lock.json ]; then \
	    cd web && npm ci --no-audit --no-fund --loglevel=error; \
	  fi; \
	fi

chromium:
	@command -v chromium >/dev/null 2>&1 || { \
	  echo "installing Debian chromium for the browser tests"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; }

# Debian's PostgreSQL server binaries: tests/test_recording.py runs on PostgreSQL too (a throw-away server in a
# tmp dir, started by the test; no service is set up).
postgresql:
	@test -x /usr/lib/postgresql/15/bin/initdb || { \
	  echo "installing Debian postgresql-15 for the recording tests"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql-15 >/dev/null; }

# The recording database's kill test at full length: 20 SIGKILLs mid-burst (2 in `make test`).
kill-test: install-test
	DP_KILL_RUNS=20 $(PY) -m pytest tests/test_recording_kill.py -s -o timeout=1200

run: install
	$(PY) -m server --host $(HOST) --port $(PORT)

# The simulation tests and three loosely timed server tests on both cores (a file per worker), then the other
# server and browser tests one at a time (tests/conftest.py PARALLEL_FILES). `$(PY) -m pytest` runs all serially.
test: install-test lint
	$(PY) -m pytest -m parallel -n 2 --dist loadfile
	$(PY) -m pytest -m "not parallel"

# schemathesis at length: 200 cases per operation (~50 000 in all), a random seed, the thesis run included.
fuzz: install-test
	DP_FUZZ_EXAMPLES=$${DP_FUZZ_EXAMPLES:-200} DP_FUZZ_SEED=$${DP_FUZZ_SEED:-$$(date +%s)} DP_FUZZ_ALL=1 \
	  $(PY) -m pytest tests/test_schemathesis.py -s -o timeout=7200

# The 20-minute soak (bench/soak.py --help for a shorter one); its figures go into docs/benchmarks.md.
soak: install-test
	$(PY) bench/soak.py

# ruff with the rule set of pyproject.toml ([tool.ruff]); `$(PY) -m ruff check --fix ...` sorts imports.
lint: install-test
	$(PY) -m ruff check sim server tests bench

experiments: install
	$(PY) -m sim.experiments.rudder_step --alpha-max 0 10 20 32 --json out/rudder_step.json --plot docs/img/rudder_step.png
	$(PY) -m sim.experiments.accel_feedback --seeds 1 2 3 --json out/accel_feedback.json --plot docs/img/accel_feedback.png
	$(PY) -m sim.experiments.wind_feedforward --seed 1 --json out/wind_feedforward.json
	$(PY) -m sim.experiments.operator_stress --scenarios calm current training --scripts 200 --seed 1 --json out/operator_stress.json
	$(PY) -m sim.experiments.unified_model --vessel s175 --duration 1800 --seed 1
	$(PY) -m sim.experiments.station_keeping --scenario supply-north-sea --minutes 30 --seeds 1 2 3 --json out/station_keeping.json
	$(PY) -m sim.experiments.operator_stress --scenarios supply-training --scripts 24 --seed 1 --json out/operator_stress_supply.json
	$(PY) -m sim.experiments.twin --scenario supply-calm --seed 1 --a pinv --b rudder:32 --json out/twin_supply.json

bench: install-test
	$(PY) bench/step.py
	@set -e; for b in bench/allocation.py bench/thesis_run.py bench/sessions.py; do if [ -f $$b ]; then $(PY) $$b; fi; done

clean:
	rm -rf $(VENV) web/node_modules
