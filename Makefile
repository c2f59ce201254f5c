# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.tiltrack-installed

.PHONY: demo test lint format bench clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	@# Debian's chromium for tests/test_meshcat_browser.py (it fails, never skips, without).
	@if [ ! -x /usr/bin/chromium ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "installing Debian's chromium (apt-get) for the browser test"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) \
	      || echo "WARNING: apt-get could not install chromium: tests/test_meshcat_browser.py will fail"; \
	  else \
	    echo "WARNING: /usr/bin/chromium is missing and we are not root: run 'sudo apt-get install chromium', or tests/test_meshcat_browser.py will fail"; \
	  fi; \
	fi
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/tiltrack demo

test: $(STAMP)
	$(PY) -m pytest

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: $(STAMP)
	$(VENV)/bin/tiltrack bench

clean:
	rm -rf $(VENV) build *.egg-info
