# gltf-framecull — the two set-up commands are `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
NODE_TOOLS := tests/js/node_modules/.installed
FIXTURES := fixtures/chain.glb
DEMO_OUT := build/demo

.PHONY: demo test lint fixtures bench bench-decimate clean chromium

$(STAMP): pyproject.toml setup.py gltf_framecull/_kernels.c gltf_framecull/_posing.c gltf_framecull/_fitting.c \
		gltf_framecull/_kernels.h
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $@

$(NODE_TOOLS): tests/js/package.json tests/js/package-lock.json
	cd tests/js && npm ci --no-audit --no-fund --loglevel=error
	touch $@

$(FIXTURES): fixtures/generate.py fixtures/faces.py fixtures/layouts.py fixtures/textured.py \
		fixtures/quantized.py fixtures/rigid.py fixtures/gltfmath.py fixtures/gltfwriter.py $(STAMP)
	$(BIN)/python fixtures/generate.py fixtures

fixtures: $(FIXTURES)

# A generated dancer (25 joints, 4 s at 120 fps, like motion capture) culled at the default
# bound, with the HTML report beside it.
demo: $(STAMP)
	mkdir -p $(DEMO_OUT)
	$(BIN)/python fixtures/demo.py $(DEMO_OUT)/dancer.glb
	$(BIN)/gltf-framecull $(DEMO_OUT)/dancer.glb $(DEMO_OUT)/dancer.small.glb \
		--report $(DEMO_OUT)/dancer.html
	@echo "Open $(DEMO_OUT)/dancer.html in a browser: the error over time against the bound,"
	@echo "the frames kept, the paper's scores and the worst frame drawn."

# tests/test_report.py opens the HTML report in headless Chromium (Debian's `chromium`):
# installed here when missing and running as root; otherwise that test skips and says why.
chromium:
	@command -v chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && \
		(apt-get update -qq && apt-get install -y -qq chromium) >/dev/null 2>&1; } || \
		echo "chromium is not installed (needs root and apt-get): the report's browser test skips"

test: $(STAMP) $(NODE_TOOLS) $(FIXTURES) chromium
	$(BIN)/python -m compileall -q gltf_framecull >/dev/null
	$(BIN)/ruff check .
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -n auto --dist loadfile

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports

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
