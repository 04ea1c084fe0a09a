# make repro: build every dataset and model from params.yaml (dvc repro)
# make test:  run the whole test suite
# Both create .venv when it is missing and install what the machine lacks.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: install repro test benchmarks clean-venv

# Python packages: uv, else pip (scripts/install-python-deps.sh says why). Chromium (the
# report's test) comes with make test.
$(STAMP): pyproject.toml scripts/install-system-deps.sh scripts/install-python-deps.sh
	bash scripts/install-system-deps.sh
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	bash scripts/install-python-deps.sh $(VENV)
	touch $(STAMP)

install: $(STAMP)

repro: install
	$(BIN)/outcome dvc-yaml --check
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/dvc repro
	@echo
	@echo "Results:"
	@echo "  datasets/<task>/episodes/   trajectories (MCAP shards), episodes.parquet, objects.parquet"
	@echo "  datasets/<task>/features.parquet   outcome features per placement"
	@echo "Inspect any of them with: $(BIN)/outcome show PATH"

test: install
	bash scripts/install-system-deps.sh --test
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m pytest

benchmarks: install
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python benchmarks/simulate_speed.py

clean-venv:
	rm -rf $(VENV)
