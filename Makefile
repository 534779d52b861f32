# tpil: the two set-up commands are `make demo` and `make test`; both create .venv on first use.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CORE := $(VENV)/.installed-core

.PHONY: demo test test-slow test-browser lint bench clean

# the package alone (what `make demo` needs), then the dev extra (tests, lint, Meta-World) on top of it
$(CORE): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e .
	touch $(CORE)

$(STAMP): $(CORE)
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(CORE)
	$(BIN)/tpil demo

lint: $(STAMP)
	$(BIN)/ruff check src tests bench scripts
	$(BIN)/ruff format --check src tests bench scripts
	$(BIN)/mypy src/tpil

test: lint
	$(BIN)/pytest -q -n 2 --durations=10

test-slow: $(STAMP)
	$(BIN)/pytest -q -n 2 -m slow || test $$? -eq 5  # 5: no slow tests collected

test-browser: $(STAMP)  # headless Chromium from Debian's packages opens the report (root: apt-get)
	command -v chromium >/dev/null || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium)
	$(BIN)/pytest -q tests/test_report.py

bench: $(STAMP)
	$(BIN)/python bench/collect.py
	$(BIN)/python bench/train.py
	$(BIN)/python bench/imitate.py
	$(BIN)/python bench/stream.py
	$(BIN)/python bench/render.py
	$(BIN)/python bench/metaworld_step.py

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info .pytest_cache .mypy_cache .ruff_cache
