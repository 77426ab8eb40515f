"""The bench's modules (bench/run.py split by stage) stay small, as the package's do
(tests/test_layout.py), and each imports on its own."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
from test_layout import MAX_FUNCTION_LINES, MAX_MODULE_LINES

BENCH = Path(__file__).resolve().parent.parent / "bench"
STAGES = [
    "peers.py",
    "synthetic.py",
    "inputs.py",
    "mapping.py",
    "measure.py",
    "optimum.py",
    "method.py",
    "targets.py",
    "targets_bound.py",
    "targets_size.py",
    "write.py",
    "run.py",
]


@pytest.mark.parametrize("module", STAGES)
def test_the_stages_are_small(module: str) -> None:
    source = (BENCH / module).read_text()
    assert source.count("\n") <= MAX_MODULE_LINES
    long = [
        (node.name, node.end_lineno - node.lineno + 1)
        for node in ast.walk(ast.parse(source))
        if isinstance(node, ast.FunctionDef)
        and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
    ]
    assert not long, f"{module}: functions over {MAX_FUNCTION_LINES} lines: {long}"


@pytest.mark.parametrize("module", STAGES)
def test_each_stage_imports_first(module: str) -> None:
    """Each module imports first, in a fresh interpreter, with bench/ on the path (as run.py
    and decimate.py put it): no import cycle between the stages."""
    code = f"import sys; sys.path.insert(0, {str(BENCH)!r}); import {Path(module).stem}"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
