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

# Everything (--slow), ROS or not, in one pytest run of three workers (pytest-xdist; a file
# per worker, so each module fixture is built once; every ROS test claims a domain of its own,
# so the workers never share one). --no-loadscope-reorder keeps conftest's order, the longest
# files first (LONGEST_FILES). The linter and the type checker run beside pytest (their
# output follows pytest's; either failing fails `make test`): the ROS tests wait much of
# their time on other processes and leave CPU for them. The Ctrl-C tests that failed in
# earlier one-run tries fail whenever pytest starts with SIGINT ignored (a background job of a
# non-interactive shell: `sh -c 'make test &'`), since every `ccrl launch` then inherited it;
# conftest now gives the test processes a fresh signal state, and a guard fails a test that
# leaves it changed (docs/performance.md). WORKERS=0 runs the tests one at a time in one
# process (`make test WORKERS=0`); --durations lists the slowest.
WORKERS ?= 3
PYTEST := $(PY) -m pytest -q --slow -n $(WORKERS) --dist loadfile --no-loadscope-reorder
LINT_LOG := $(VENV)/lint.log
test: $(STAMP) browser
	@{ $(MAKE) --no-print-directory lint >$(LINT_LOG) 2>&1; echo $$? >$(LINT_LOG).rc; } & \
	status=0; \
	$(PYTEST) --durations=25 --file-durations=40 || status=$$?; \
	wait; \
	echo '--- make lint (run beside pytest):'; cat $(LINT_LOG); \
	lint=$$(cat $(LINT_LOG).rc); \
	[ "$$lint" = 0 ] || { echo "make lint failed ($$lint)"; status=1; }; \
	exit $$status

# docs/modules.md from the module docstrings (test/test_modules_doc.py checks it is current).
modules-doc:
	python3 tools/modules_doc.py

bench: $(STAMP)
	$(PY) benchmarks/engine.py

clean:
	rm -rf $(VENV) build *.egg-info
