# torquebench — all targets create the virtual environment (.venv) when it is missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PROFILE ?= paper
DATASET ?= twin

.PHONY: setup test lint benchmark quick bench ur10e twin profiles-readme clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip >/dev/null
	$(BIN)/python -m pip install "torch==2.13.0"
	$(BIN)/python -m pip install -e ".[test,ray]"
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check benchmark identification learners reports tests

benchmark: $(STAMP)
	$(BIN)/python -m benchmark run --profile $(PROFILE) --dataset $(DATASET)

quick: $(STAMP)
	$(BIN)/python -m benchmark run --profile quick --dataset $(DATASET)

bench: $(STAMP)
	$(BIN)/python -m benchmark.tools.perf
	$(BIN)/python -m benchmark.tools.latency

twin: $(STAMP)
	$(BIN)/python -m benchmark twin

ur10e: $(STAMP)
	$(BIN)/python -m benchmark ur10e

profiles-readme: $(STAMP)
	$(BIN)/python -m benchmark.config_schema --readme > benchmark/profiles/README.md

clean:
	rm -rf reports/out .cache
