# Two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= results

.PHONY: install demo test acceptance docs lint lint-js format bench bench-view clean

EXTRAS := test,sweep,planning,bench,ros2,docs,rl

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

# Installs the package with every extra the tests and benchmarks need, pinned by constraints.txt.
# By uv (pinned there too), which resolves and installs the ~190 wheels in a third of pip's time;
# by pip if uv cannot be had or cannot reach the index.
$(STAMP): $(BIN)/python pyproject.toml constraints.txt Makefile
	( $(BIN)/python -m pip install --quiet -c constraints.txt uv \
	  && $(BIN)/python -m uv pip install --quiet --python $(BIN)/python -c constraints.txt -e ".[$(EXTRAS)]" ) \
	|| $(BIN)/python -m pip install --quiet -c constraints.txt -e ".[$(EXTRAS)]"
	touch $(STAMP)

install: $(STAMP)

demo: install
	$(BIN)/swarmnav paper --quick --out $(OUT)

# The tests on every core (pytest-xdist): most are independent runs of seconds each.
test: install
	$(BIN)/ruff check src tests examples benchmarks
	$(BIN)/ruff format --check src tests examples benchmarks
	$(BIN)/python -m pytest -q -n auto --dist worksteal --durations=15

# The acceptance runs (the issues' long runs, the paper's quick report, the bridge driving
# the simulated fleet, a sweep compiling in its workers): minutes each, not in `make test`.
acceptance: install
	$(BIN)/python -m pytest -q -m acceptance

# The manual (docs/, mkdocs.yml) as a site in site/; --strict: every link and anchor resolves.
docs: install
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict -d site

lint: install
	$(BIN)/ruff check src tests examples benchmarks
	$(BIN)/ruff format --check src tests examples benchmarks

# The viewer's scripts (src/swarmnav/viz/viewer/*.js) by ESLint, from the npm registry with
# npx: not in `make test`, which needs no Node.js (it checks their syntax with node if present).
lint-js:
	cd src/swarmnav/viz/viewer && npx --yes eslint@9.39.5 -c eslint.config.mjs *.js

format: install
	$(BIN)/ruff format src tests examples
	$(BIN)/ruff check --fix src tests examples

bench: install
	$(BIN)/swarmnav bench

# The replay's figures in headless Chromium (size per robot-frame, draw time, frame rate).
bench-view: install
	$(BIN)/python benchmarks/view_replay.py

clean:
	rm -rf $(VENV) $(OUT) site build *.egg-info src/*.egg-info
