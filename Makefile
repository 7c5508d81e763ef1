# rdja workspace: set-up, build, tests, demo and benchmarks.
# Every target keeps DDS on loopback unless the caller says otherwise.
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help

VENV    := .venv
PY      := $(VENV)/bin/python
PKGS    := rdja_msgs_py rdja_description rdja_control rdja_drivers
SRC     := $(shell find src -type f -not -path '*/__pycache__/*' -not -name '*.pyc' 2>/dev/null)
SETUPS  := $(foreach p,$(PKGS),src/$(p)/setup.py src/$(p)/setup.cfg src/$(p)/package.xml)

export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp
export PYTHONUNBUFFERED := 1
# The unit tests (no ROS graph, no wall-clock timing) run on this many pytest-xdist workers; the system
# tests, which run real-time graphs, one at a time, with the ones marked ``background`` (lockstep graphs and
# offline fits, no deadline) beside them on a second worker at nice 10 (tests/conftest.py).
UNIT_WORKERS ?= 2

# Activate the venv and the colcon overlay (ament index, PYTHONPATH) for a recipe line (colcon's setup.bash
# reads unset variables such as COLCON_TRACE, so -u is off while it is sourced).
RUN := set +u && source $(VENV)/bin/activate && source install/setup.bash && set -u &&
# The two test commands of make test (make unit and make system run one each).
UNIT_TESTS   := python -m pytest -n $(UNIT_WORKERS) src/*/test
SYSTEM_TESTS := python -m pytest -n 2 --dist loadgroup tests

.PHONY: help setup build test test-stress unit system lint demo demo-full demo-arm measure-arm bench faults docs clean distclean

help:
	@echo "make setup   - .venv on Python 3.12, pinned dependencies, colcon build into install/ (idempotent)"
	@echo "make test    - set up if needed, then lint (ruff, mypy) and the whole test suite"
	@echo "make test-stress - make test 3 times, each in a fresh clone of HEAD, with one core hogged (STRESS_RUNS=n)"
	@echo "make demo    - set up if needed, then the simulated RDJ-DA joint, sweep, bag and validation report in out/demo/"
	@echo "make bench   - benchmarks (not part of make test); a dated page of their figures in out/bench/"
	@echo "make faults  - the wall-clock fault campaign, its figures as one table (not part of make test), in out/faults/"
	@echo "make docs    - regenerate docs/reference/parameters.md, options.md and the generated blocks of diagnostics.md from the code"
	@echo "make demo-arm    - the 1m2b arm demo, then the paper's claims measured on both arms at two poses"
	@echo "make measure-arm - the paper's claims measured on the 1m2b and 4m arms: 12 poses, Fig. 2-5, Table II"

$(VENV)/.installed: requirements.txt constraints.txt $(SETUPS)
	@py312=$$(scripts/find-python312) || exit 1; \
	if [ ! -x $(PY) ] || ! $(PY) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))'; then \
	  rm -rf $(VENV); echo "creating $(VENV) with $$py312"; \
	  $$py312 -m venv $(VENV) || { echo "error: could not create $(VENV) with $$py312 (Ubuntu: sudo apt install python3.12-venv)" >&2; exit 1; }; \
	fi
	@$(PY) -m pip install --quiet --upgrade-strategy only-if-needed -r requirements.txt -c constraints.txt \
	  || { echo "error: installing the pinned dependencies failed (see above). Check network access to PyPI, then run 'make setup' again." >&2; exit 1; }
	@$(PY) -m pip install --quiet --no-deps --no-build-isolation $(foreach p,$(PKGS),-e src/$(p)) \
	  || { echo "error: installing the rdja packages into $(VENV) failed (see above)." >&2; exit 1; }
	@touch $@

install/.built: $(VENV)/.installed $(SRC)
	@source $(VENV)/bin/activate && colcon --log-base build/log build --symlink-install --base-paths src --build-base build --install-base install \
	  --event-handlers console_cohesion- console_stderr- summary+ status- \
	  || { echo "error: colcon build failed (logs in build/log)." >&2; exit 1; }
	@touch $@

setup: install/.built

build: install/.built

lint: install/.built
	@$(RUN) ruff check src tests benchmarks
	@$(RUN) mypy
	@$(RUN) lint-imports --no-cache

unit: install/.built
	@$(RUN) $(UNIT_TESTS)

system: install/.built
	@$(RUN) $(SYSTEM_TESTS)

test: install/.built
	@$(RUN) ruff check src tests benchmarks
	@$(RUN) mypy
	@$(RUN) lint-imports --no-cache
	@$(RUN) rc=0; $(UNIT_TESTS) || rc=$$?; $(SYSTEM_TESTS) || rc=$$?; exit $$rc

# Not on install/.built: each run sets up its own fresh clone of HEAD (scripts/test-stress says how).
test-stress:
	@scripts/test-stress

demo: install/.built
	@$(RUN) python -m rdja_control.tools.demo --out out/demo

demo-full: install/.built
	@$(RUN) python -m rdja_control.tools.demo --out out/demo --full

# The 1m2b arm's demo, then the short version of the paper's claims measured on both simulated arms (the poses of
# the paper's Fig. 2 and 4, 8 force directions; make measure-arm is the full one).
demo-arm: install/.built
	@$(RUN) python -m rdja_control.tools.demo --out out/demo --mechanism arm
	@$(RUN) rdja-arm measure --poses 30 150 --directions 8 --out out/demo/arm/measure

# The 1m2b paper's claims measured on the simulated 1m2b and 4m arms through the node graph: 12 poses, both
# stiffness levels, 16 force directions, Fig. 2-5 and Table II from the data, in out/measure (an hour or more).
measure-arm: install/.built
	@$(RUN) rdja-arm measure --out out/measure

# The figures also go to a dated page out/bench/bench-<date>.md (benchmarks/run.py).
# BASE=<rev>: also the composed loop of that commit beside this one, in one run (benchmarks/compare.py).
BASE ?=
bench: install/.built
	@$(RUN) python benchmarks/run.py
	@if [ -n "$(BASE)" ]; then $(RUN) python benchmarks/compare.py --base "$(BASE)"; fi

# The generated reference pages (parameters, options, the driver's diagnostics) from the code; a unit test checks they are current.
docs: install/.built
	@$(RUN) python -m rdja_control.tools.reference

# The wall-clock fault campaign: each fault's time to stop, peak |command| and peak |q| as one table.
# The table also goes to a dated page out/faults/faults-<date>.md, with the host's C floor measured beside the
# campaign (tests/rdja_measurements.py); docs/measurements/README.md says how to keep one.
faults: install/.built
	@rm -f out/faults/figures.jsonl out/faults/c_floor.json
	@$(RUN) RDJA_FAULTS=1 RDJA_FAULT_FIGURES=out/faults/figures.jsonl python tests/rdja_measurements.py beside \
	  out/faults/c_floor.json -- python -m pytest -q -p no:cacheprovider \
	  tests/test_safety_faults.py tests/test_driver_faults.py \
	  "tests/test_composed.py::test_a_halted_loaded_joint_is_taken_over_where_it_was_held" || true
	@$(RUN) python tests/rdja_faults.py out/faults/figures.jsonl --c-floor out/faults/c_floor.json --out out/faults

clean:
	rm -rf build install log out .pytest_cache .mypy_cache .ruff_cache

distclean: clean
	rm -rf $(VENV)
