# Two commands: `make demo` (set up, build, run the simulator demo) and `make test` (set up, build, test).
# Everything is installed into a local virtual environment from pinned requirements.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
STAMP := $(VENV)/.installed
ACTIVATE := source env.sh
PKG_SOURCES := $(shell find src -type f \( -name '*.py' -o -name '*.yaml' -o -name '*.xml' -o -name '*.cfg' -o -name '*.html' -o -name '*.js' -o -name '*.css' -o -name '*.action' -o -name CMakeLists.txt \) -not -path '*/__pycache__/*' 2>/dev/null)

.PHONY: demo test test-campaign build venv clean bench lint

venv: $(STAMP)
$(STAMP): requirements.txt constraints.txt
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip==26.3
	$(VENV)/bin/python -m pip install --quiet -r requirements.txt -c constraints.txt
	touch $(STAMP)

build: install/.built
# pend_interfaces is built with CMake: ament_cmake and the rosidl generators are the venv's wheels,
# found through AMENT_PREFIX_PATH / CMAKE_PREFIX_PATH (a C compiler and cmake from the OS)
install/.built: $(STAMP) colcon.meta $(PKG_SOURCES)
	source $(VENV)/bin/activate && AMENT_PREFIX_PATH="$(CURDIR)/$(VENV)$${AMENT_PREFIX_PATH:+:$$AMENT_PREFIX_PATH}" \
	  CMAKE_PREFIX_PATH="$(CURDIR)/$(VENV)$${CMAKE_PREFIX_PATH:+:$$CMAKE_PREFIX_PATH}" \
	  colcon --log-base log build --base-paths src \
	  --build-base build --install-base install --metas colcon.meta --event-handlers console_cohesion- summary+
	touch install/.built

demo: build
	$(ACTIVATE) && pend-demo --out demo_out

# the suite's files spread over TEST_JOBS worker processes (pytest-xdist), one file's tests on one worker
TEST_JOBS ?= 2
test: build lint
	.ci/install-browser
	$(ACTIVATE) && python -m pytest -n $(TEST_JOBS) --dist loadfile

test-campaign: build
	$(ACTIVATE) && python -m pytest -m campaign test/test_diagnosis_campaign.py test/test_ladder_campaign.py

lint: $(STAMP)
	$(VENV)/bin/python -m pyflakes src test bench labsim

bench: build
	$(ACTIVATE) && for b in bench/*.py; do python $$b || exit 1; done

clean:
	rm -rf build install log demo_out
