# gltf-framecull — the two set-up commands are `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
NODE_TOOLS := tests/js/node_modules/.installed
FIXTURES := fixtures/chain.glb
DEMO_OUT := build/demo

.PHONY: demo test lint fixtures bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $@

$(NODE_TOOLS): tests/js/package.json tests/js/package-lock.json
	cd tests/js && npm ci --no-audit --no-fund --loglevel=error
	touch $@

$(FIXTURES): fixtures/generate.py $(STAMP)
	$(BIN)/python fixtures/generate.py fixtures

fixtures: $(FIXTURES)

demo: $(STAMP) $(FIXTURES)
	mkdir -p $(DEMO_OUT)
	$(BIN)/gltf-framecull fixtures/chain.glb $(DEMO_OUT)/chain.glb

test: $(STAMP) $(NODE_TOOLS) $(FIXTURES)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) build tests/js/node_modules fixtures/*.glb fixtures/*.gltf fixtures/*.bin

# Not part of `make test`: installs the peer tools (bench/package.json) and writes bench/results.md.
bench: $(STAMP)
	cd bench && npm ci --no-audit --no-fund --loglevel=error
	$(BIN)/python bench/run.py
