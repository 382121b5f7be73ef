# make demo: install into .venv and run the demo.  make test: C++ tests (ctest), then pytest.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
SITE = $(shell $(PY) -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")
CPP_BUILD := build/cpp
SAN_BUILD := build/cpp-sanitize
CMAKE_ARGS = -DHSR_BUILD_PYTHON=OFF -DHSR_BUILD_TESTS=ON -DCMAKE_PREFIX_PATH=$(SITE) -DPython_EXECUTABLE=$(abspath $(PY))

.PHONY: venv install docs demo test test-cpp test-py test-sanitize fuzz lint format bench bench-env reproduce reproduce-quick screenshots clean

$(PY):
	$(PYTHON) -m venv $(VENV)

venv: $(PY)

# pip rebuilds and reinstalls the package whenever a source file is newer than the stamp.
STAMP := $(VENV)/.hsr-installed
# cpp/fuzz is not part of the package: editing a fuzz target does not reinstall it
SOURCES := $(shell find cpp python cmake -type f -not -name '*.pyc' -not -path 'cpp/fuzz/*' 2>/dev/null) CMakeLists.txt pyproject.toml

$(STAMP): $(PY) $(SOURCES)
	$(PY) -m pip install ".[test,docs]"
	touch $@

install: $(STAMP)

demo: install
	$(VENV)/bin/hsr demo --out demo.rrd --overwrite

test-cpp: install
	cmake -S . -B $(CPP_BUILD) $(CMAKE_ARGS) -DCMAKE_BUILD_TYPE=Release
	cmake --build $(CPP_BUILD) -j 2
	ctest --test-dir $(CPP_BUILD) --output-on-failure

test-py: install
	$(PY) -m pytest -q

test: test-cpp test-py

test-sanitize: install
	cmake -S . -B $(SAN_BUILD) $(CMAKE_ARGS) -DCMAKE_BUILD_TYPE=Debug -DHSR_SANITIZE=ON
	cmake --build $(SAN_BUILD) -j 2
	ctest --test-dir $(SAN_BUILD) --output-on-failure

# libFuzzer (clang) over the homogenizer, the estimator and the synchronizer, with ASan + UBSan,
# FUZZ_SECONDS each (another compiler: a standalone driver replaying random inputs). The corpus
# grows in build/cpp-fuzz/corpus; cpp/fuzz/regression/<target> holds the inputs that found
# defects, replayed first (libFuzzer only reads it). -max_total_time cannot stop an input that
# runs long, so each input gets FUZZ_TIMEOUT seconds (-timeout: libFuzzer reports it and saves
# it as a failure) and each target FUZZ_SECONDS + 300 in all (`timeout`: also the standalone
# driver, which has no per-input limit). See docs/robustness.md.
FUZZ_BUILD := build/cpp-fuzz
FUZZ_SECONDS ?= 20
FUZZ_TIMEOUT ?= 10
FUZZ_CXX ?= $(shell command -v clang++ 2>/dev/null || echo c++)
FUZZ_TARGETS := fuzz_homogenize fuzz_estimator fuzz_sync

fuzz: install
	cmake -S . -B $(FUZZ_BUILD) $(CMAKE_ARGS) -DHSR_BUILD_TESTS=OFF -DHSR_BUILD_FUZZ=ON \
	  -DCMAKE_CXX_COMPILER=$(FUZZ_CXX) -DCMAKE_BUILD_TYPE=RelWithDebInfo
	cmake --build $(FUZZ_BUILD) -j 2 --target $(FUZZ_TARGETS)
	set -e; for t in $(FUZZ_TARGETS); do \
	  mkdir -p $(FUZZ_BUILD)/corpus/$$t; \
	  echo "== $$t ($(FUZZ_SECONDS) s, $(FUZZ_TIMEOUT) s an input)"; \
	  if ! timeout -s KILL $$(( $(FUZZ_SECONDS) + 300 )) $(FUZZ_BUILD)/cpp/fuzz/$$t \
	      -max_total_time=$(FUZZ_SECONDS) -timeout=$(FUZZ_TIMEOUT) -rss_limit_mb=2048 -print_final_stats=1 \
	      -artifact_prefix=$(FUZZ_BUILD)/$$t- $(FUZZ_BUILD)/corpus/$$t cpp/fuzz/regression/$$t \
	      > $(FUZZ_BUILD)/$$t.log 2>&1; then \
	    tail -60 $(FUZZ_BUILD)/$$t.log; echo "$$t: FAILED (input saved as $(FUZZ_BUILD)/$$t-*)"; exit 1; fi; \
	  grep -E "number_of_executed_units|standalone fuzz driver" $(FUZZ_BUILD)/$$t.log || true; \
	done

# ruff (lint and format, [tool.ruff] in pyproject.toml) and clang-format (.clang-format) on
# every tracked Python and C++ file; `make format` applies both.
CXX_FILES = $(shell git ls-files 'cpp/*.cpp' 'cpp/*.hpp' 'python/bindings/*.cpp' 'python/bindings/*.hpp')
lint: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/clang-format --dry-run --Werror $(CXX_FILES)

format: install
	$(VENV)/bin/ruff check --fix .
	$(VENV)/bin/ruff format .
	$(VENV)/bin/clang-format -i $(CXX_FILES)

# The documentation site (mkdocs-material + mkdocstrings, the `docs` extra) into site/, with
# --strict: a broken link, a missing page or an API name that does not resolve fails it.
docs: install
	$(VENV)/bin/mkdocs build --strict --quiet

bench: install
	$(PY) tools/bench_homogenize.py
	$(PY) tools/bench_estimation.py

bench-env: install
	$(PY) tools/bench_env.py

# The paper's Tests 1-5, Table 3 and figures into docs/results (about an hour on 2 cores;
# resumable: cached per job). reproduce-quick: the same pipeline on a tiny budget.
reproduce: install
	$(VENV)/bin/hsr reproduce --out docs/results

reproduce-quick: install
	$(VENV)/bin/hsr reproduce --quick --out runs/reproduce-quick

# The README's two screenshots (docs/img/), from the real Rerun viewer, headless: the demo and
# a camera360 evaluation at 1600x1000. Needs a Vulkan driver (software: mesa-vulkan-drivers;
# see tools/viewer_screenshots.py). The recordings go to build/screenshots/.
SHOTS := build/screenshots
screenshots: install
	mkdir -p $(SHOTS)
	$(VENV)/bin/hsr demo --out $(SHOTS)/demo.rrd --overwrite
	$(VENV)/bin/hsr eval --policy laser --sensor camera360 --minutes 1 --repeats 1 --rrd $(SHOTS)/c360.rrd
	$(PY) tools/viewer_screenshots.py $(SHOTS)/demo.rrd --steps 420 --size 1600x1000 --max-size 1280 --out docs/img --name demo --force
	$(PY) tools/viewer_screenshots.py $(SHOTS)/c360.rrd --steps 300 --size 1600x1000 --max-size 1280 --out docs/img --name camera360 --force

clean:
	rm -rf build dist site
