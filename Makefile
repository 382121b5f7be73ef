# make demo: install into .venv and run the demo.  make test: C++ tests (ctest), then pytest.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
SITE = $(shell $(PY) -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")
CPP_BUILD := build/cpp
SAN_BUILD := build/cpp-sanitize
CMAKE_ARGS = -DHSR_BUILD_PYTHON=OFF -DHSR_BUILD_TESTS=ON -DCMAKE_PREFIX_PATH=$(SITE) -DPython_EXECUTABLE=$(abspath $(PY))

.PHONY: venv install demo test test-cpp test-py test-sanitize bench bench-env reproduce reproduce-quick screenshots clean

$(PY):
	$(PYTHON) -m venv $(VENV)

venv: $(PY)

# pip rebuilds and reinstalls the package whenever a source file is newer than the stamp.
STAMP := $(VENV)/.hsr-installed
SOURCES := $(shell find cpp python cmake -type f -not -name '*.pyc' 2>/dev/null) CMakeLists.txt pyproject.toml

$(STAMP): $(PY) $(SOURCES)
	$(PY) -m pip install ".[test]"
	touch $@

install: $(STAMP)

demo: install
	$(VENV)/bin/hsr demo --out demo.rrd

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
	$(VENV)/bin/hsr demo --out $(SHOTS)/demo.rrd
	$(VENV)/bin/hsr eval --policy laser --sensor camera360 --minutes 1 --repeats 1 --rrd $(SHOTS)/c360.rrd
	$(PY) tools/viewer_screenshots.py $(SHOTS)/demo.rrd --steps 420 --size 1600x1000 --max-size 1280 --out docs/img --name demo --force
	$(PY) tools/viewer_screenshots.py $(SHOTS)/c360.rrd --steps 300 --size 1600x1000 --max-size 1280 --out docs/img --name camera360 --force

clean:
	rm -rf build dist
