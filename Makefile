# The two commands of the README: `make run` (a paper scenario, all set-up included) and
# `make test` (the whole suite). Everything else is set-up they share.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
SCENARIO ?= paper_fig4
OUT    ?= runs/$(SCENARIO)

.PHONY: run test setup clean

run: $(STAMP)
	$(BIN)/crane-hil run configs/$(SCENARIO).yaml --out $(OUT)

test: $(STAMP)
	$(BIN)/python -m pytest $(PYTEST_ARGS)

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

clean:
	rm -rf $(VENV) fmu/build runs
