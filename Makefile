# gridplan: `make serve` and `make test` work on a fresh machine (they create .venv).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
HOST   ?= 127.0.0.1
PORT   ?= 8000

.PHONY: install serve test bench lint clean presets

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,bench,scale]'
	@echo "compiling the planner kernels (numba, cached on disk; a minute or two the first time)"
	$(BIN)/python -m planners.warmup
	@touch $(STAMP)

install: $(STAMP)

serve: $(STAMP)
	$(BIN)/gridplan serve --host $(HOST) --port $(PORT)

# three test processes on two cores: most tests wait on servers, not the CPU; a module's tests stay together
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 3 --dist loadfile

bench: $(STAMP)
	$(BIN)/python -m bench

lint: $(STAMP)
	$(BIN)/ruff check planners service tests bench
	$(BIN)/mypy planners service

presets: $(STAMP)
	$(BIN)/python scripts/make_presets.py

clean:
	rm -rf $(VENV) var .pytest_cache .hypothesis
