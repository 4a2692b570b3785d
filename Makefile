# Two commands set everything up on a fresh machine: `make run` and `make test`.
# Both create the virtual environment in .venv on first use.
VENV ?= .venv
BIN := $(VENV)/bin
PYTHON ?= python3
# A CPU build of torch 2.13.0 lies on these machines' disk and pip takes it from there.
# Elsewhere, point pip at a CPU wheel index (PIP_INDEX_URL) or set TORCH_SPEC.
TORCH_SPEC ?= torch==2.13.0

.PHONY: install run test lint bench clean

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

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

# The whole suite, slow end-to-end and physics tests included (CI runs this).
test: lint
	$(BIN)/pytest

bench: install
	$(BIN)/designrl bench sim

clean:
	rm -rf $(VENV) *.egg-info .pytest_cache .mypy_cache .ruff_cache
