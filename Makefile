# The two commands of the README: `make run` (a paper scenario, all set-up included) and
# `make test` (the whole suite). Everything else is set-up they share.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
SCENARIO ?= paper_fig4
OUT    ?= runs/$(SCENARIO)

.PHONY: run test setup clean reproduce

run: $(STAMP)
	$(BIN)/crane-hil run configs/$(SCENARIO).yaml --out $(OUT)

# As root, also what the browser test and the SocketCAN tier (a QEMU guest) need; both
# scripts do nothing once it is installed. Without root those tests skip and say why.
test: $(STAMP)
	@if [ "$$(id -u)" = 0 ]; then .ci/install-browser.sh && .ci/install-vm.sh $(VENV); fi
	$(BIN)/python -m pytest $(PYTEST_ARGS)

# The studies of docs/reproduction.md: each sweep of configs/sweeps/, then its report.
STUDIES := payload_rope adaptation period_delay disturbance random_plant sensors_actuator
reproduce: $(STAMP)
	@for s in $(STUDIES); do \
	  $(BIN)/crane-hil sweep configs/sweeps/$$s.yaml --out runs/sweeps/$$s && \
	  $(BIN)/crane-hil report runs/sweeps/$$s || exit 1; \
	done

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

clean:
	rm -rf $(VENV) fmu/build runs
