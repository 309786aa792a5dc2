# grainlab: `make demo` and `make test` on a fresh machine (see README.md).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# test processes (pytest-xdist): one per core this process may use; files stay whole on one
# worker, so module fixtures run once
TEST_WORKERS ?= auto

.PHONY: demo test venv clean verify

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test,dask,cudasim]"
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/grainlab demo -o demo

test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile

verify: $(STAMP)
	$(BIN)/grainlab verify

clean:
	rm -rf $(VENV) demo .pytest_cache
