# The README's two commands: `make demo` and `make test`. Both create .venv when needed.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test install lint clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/gnss-ins demo --overwrite

lint: $(STAMP)
	$(BIN)/ruff format --check gnss_ins drivers tests benchmarks
	$(BIN)/ruff check gnss_ins drivers tests benchmarks
	$(BIN)/mypy

# Two workers (the machine's two cores); the 15 slowest cases printed at the end.
test: lint
	$(BIN)/python -m pytest -n 2 --dist worksteal --durations=15

clean:
	rm -rf $(VENV) .mypy_cache .pytest_cache .ruff_cache
