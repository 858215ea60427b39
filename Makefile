# Two set-up commands for a fresh machine: `make demo` and `make test`. Each creates the
# virtual environment on first use (pip, requirements.txt with torch pinned), then runs.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: venv demo test lint clean

venv: $(VENV)/.installed

$(VENV)/.installed: requirements.txt pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -r requirements.txt
	$(BIN)/python -m pip install -q --no-deps -e .
	touch $@

demo: venv
	$(BIN)/vprbench compare

test: venv
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) build *.egg-info

lint: venv
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
