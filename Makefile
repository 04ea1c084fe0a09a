# make repro: build every dataset and model from params.yaml (dvc repro)
# make test:  run the whole test suite
# Both create .venv when it is missing and install what the machine lacks.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: install repro test benchmarks clean-venv

$(STAMP): pyproject.toml scripts/install-system-deps.sh
	bash scripts/install-system-deps.sh
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check --upgrade pip
	$(BIN)/python -m pip install -q --disable-pip-version-check -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

repro: install
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/dvc repro
	@echo
	@echo "Results:"
	@echo "  datasets/<task>/episodes/   trajectories (MCAP shards), episodes.parquet, objects.parquet"
	@echo "  datasets/<task>/features.parquet   outcome features per placement"
	@echo "Inspect any of them with: $(BIN)/outcome show PATH"

test: install
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m pytest

benchmarks: install
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python benchmarks/simulate_speed.py

clean-venv:
	rm -rf $(VENV)
