# Two commands set everything up on a fresh machine: `make run` and `make test`.
# Both create the virtual environment in .venv on first use.
VENV ?= .venv
BIN := $(VENV)/bin
PYTHON ?= python3
# A CPU build of torch 2.13.0 lies on these machines' disk and pip takes it from there.
# Elsewhere, point pip at a CPU wheel index (PIP_INDEX_URL) or set TORCH_SPEC.
TORCH_SPEC ?= torch==2.13.0

.PHONY: install system-deps run test test-fast test-long fuzz lint bench clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet "$(TORCH_SPEC)"
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

install: $(BIN)/.installed

# The main job: train the design DQN with the default experiment in local 2-core mode
# (embedded Ray, SQLite MLflow store ./mlflow.db, checkpoints in ./checkpoints).
run: install
	$(BIN)/designrl train

# Style, types (mypy --strict), the layer contracts (import-linter, pyproject.toml) and the
# documentation site (a broken link or a stale page fails).
lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/lint-imports
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

# The explorer's browser test drives Debian's Chromium and its desktop-mode test opens
# PyBullet's window under Xvfb (with Mesa's software OpenGL): installed here when missing (as root, with apt-get).
# Elsewhere those two tests say what is missing and are skipped (CI sets
# DESIGNRL_REQUIRE_SYSTEM_TOOLS=1, which makes them fail instead).
system-deps:
	@missing=""; \
	command -v chromium >/dev/null 2>&1 || missing="$$missing chromium"; \
	command -v xvfb-run >/dev/null 2>&1 || missing="$$missing xvfb libgl1-mesa-dri"; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing$$missing with apt-get"; \
	    export DEBIAN_FRONTEND=noninteractive; \
	    apt-get install -y -qq $$missing >/dev/null 2>&1 || \
	      { apt-get update -qq && apt-get install -y -qq $$missing >/dev/null; }; \
	  else \
	    echo "note:$$missing not installed: the browser and desktop tests will be skipped"; \
	  fi; \
	fi

# The whole suite: unit, integration (real Ray, MLflow, PyBullet) and system tests (the
# command line, servers, the browser), slow ones included. CI runs this.
test: lint system-deps
	$(BIN)/pytest

# The developer loop: the unit tier only (no simulator, Ray, MLflow or subprocess), 2-3 min.
test-fast: install
	$(BIN)/pytest -q -m "unit and not fuzz" tests/unit

# The tests marked long (a minute or more each: the coarse-vs-fine physics, the soak, node
# loss, a tracking server going away, scale, pipeline and sweep runs), about 22 minutes on 2 cores.
# make test covers each of their paths with a shorter test; run these before a release.
test-long: install system-deps
	$(BIN)/pytest -m long

# The long fuzz run: at least 10,000 generated inputs over every input surface.
fuzz: install
	$(BIN)/pytest -q -m fuzz

bench: install
	$(BIN)/designrl bench sim

clean:
	rm -rf $(VENV) *.egg-info .pytest_cache .mypy_cache .ruff_cache site
