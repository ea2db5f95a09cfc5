# The two set-up-and-go commands: `make demo` and `make test`. Both create .venv on first use.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

# Every ROS process started from here stays on loopback, on a domain of its own.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= $(shell echo $$(( $$$$ % 100 + 101 )))

.PHONY: venv demo test lint bench clean browser modules-doc

$(STAMP): setup.py package.xml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --upgrade pip >/dev/null
	$(PY) -m pip install -e '.[ros,test]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/ccrl demo

# The report test renders report.html, and the station tests drive its pages, in a real
# headless Chromium (Debian's chromium and chromium-driver; selenium names both explicitly and
# never downloads a driver). As root they are installed when missing; otherwise those tests
# say why they skipped.
browser:
	@{ command -v chromium >/dev/null 2>&1 && command -v chromedriver >/dev/null 2>&1; } || \
	  [ "$$(id -u)" != 0 ] || \
	  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium \
	    chromium-driver >/dev/null; } || \
	  echo 'warning: could not install chromium and chromium-driver; the browser tests will skip'

# The linter (ruff.toml) and the type checker (setup.cfg [mypy]), both pinned in the test extra.
lint: $(STAMP)
	$(PY) -m ruff check ccrl_ros test benchmarks launch tools setup.py
	$(PY) -m mypy

# Everything (--slow): the tests that start no ROS process, then the ROS tests, each phase in
# two workers (pytest-xdist; a file per worker, so each module fixture is built once; every
# ROS test claims a domain of its own, so the workers never share one). --no-loadscope-reorder
# keeps conftest's order, the longest files first (LONGEST_FILES). Two phases, not one run:
# in one run the ROS tests' Ctrl-C tests failed in both fresh-clone runs (a `ccrl launch`
# started by a worker that had run the other tests ignored SIGINT; each passes in a fresh
# process), and three workers starved the tests that time a stop (docs/performance.md).
# WORKERS=0 runs them one test at a time in one process (`make test WORKERS=0`);
# --durations lists the slowest.
WORKERS ?= 2
PYTEST := $(PY) -m pytest -q --slow -n $(WORKERS) --dist loadfile --no-loadscope-reorder
test: $(STAMP) browser lint
	@status=0; \
	$(PYTEST) -m 'not ros' --durations=15 || status=$$?; \
	$(PYTEST) -m ros --durations=15 || status=$$?; \
	exit $$status

# docs/modules.md from the module docstrings (test/test_modules_doc.py checks it is current).
modules-doc:
	python3 tools/modules_doc.py

bench: $(STAMP)
	$(PY) benchmarks/engine.py

clean:
	rm -rf $(VENV) build *.egg-info
