# Two set-up commands for a fresh machine: `make demo` and `make test`. Each creates the
# virtual environment on first use (pip, requirements.txt with torch pinned), then runs.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: venv demo test test-fast lint clean

venv: $(VENV)/.installed

# the C kernels (vprbench/algorithms/*.c) are built by the editable install: rebuild when they change
$(VENV)/.installed: requirements.txt pyproject.toml setup.py $(wildcard vprbench/algorithms/*.c)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -r requirements.txt
	$(BIN)/python -m pip install -q --no-deps -e .
	touch $@

demo: venv
	$(BIN)/vprbench compare

test: venv
	$(BIN)/python -m pytest -q

# the fast lane (under a minute on 2 cores): every test but those marked slow (> ~0.5 s) or spawning
# processes; `make test` and CI keep running every test
test-fast: venv
	$(BIN)/python -m pytest -q -m "not slow and not subprocess"

clean:
	rm -rf $(VENV) build *.egg-info vprbench/algorithms/*.so

lint: venv
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
