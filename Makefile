# gltf-framecull — the two set-up commands are `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
NODE_TOOLS := tests/js/node_modules/.installed
FIXTURES := fixtures/chain.glb
DEMO_OUT := build/demo

.PHONY: demo test lint fixtures bench bench-decimate clean chromium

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

# tests/test_report.py opens the HTML report in headless Chromium (Debian's `chromium`):
# installed here when missing and running as root; otherwise that test skips and says why.
chromium:
	@command -v chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && \
		(apt-get update -qq && apt-get install -y -qq chromium) >/dev/null 2>&1; } || \
		echo "chromium is not installed (needs root and apt-get): the report's browser test skips"

test: $(STAMP) $(NODE_TOOLS) $(FIXTURES) chromium
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) build tests/js/node_modules fixtures/*.glb fixtures/*.gltf fixtures/*.bin

# Not part of `make test`: installs the peer tools (bench/package.json), writes bench/results.md
# (animation) and bench/decimation.md (meshes).
bench: $(STAMP)
	cd bench && npm ci --no-audit --no-fund --loglevel=error
	$(BIN)/python bench/run.py
	$(BIN)/python bench/decimate.py

# The mesh decimation comparison (gltfpack -si, gltf-transform simplify): bench/decimation.md.
bench-decimate: $(STAMP)
	cd bench && npm ci --no-audit --no-fund --loglevel=error
	$(BIN)/python bench/decimate.py
