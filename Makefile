# Every target creates .venv first when it is missing.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed

.PHONY: install train test lint bench clean

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,maniskill]'
	touch $(STAMP)

install: $(STAMP)

train: $(STAMP)
	$(BIN)/python -m rcjax.train env=walker-run $(ARGS)

test: $(STAMP)
	JAX_PLATFORMS=cpu $(BIN)/python -m pytest -n 2 --durations=15 $(ARGS)

lint: $(STAMP)
	$(BIN)/ruff check rcjax envs experiments tests

bench: $(STAMP)
	$(BIN)/python -m experiments.bench.bench_suite $(ARGS)

clean:
	rm -rf $(VENV) runs
