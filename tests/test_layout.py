"""The code's shape: small modules, short functions, and the bench scripts still import.

The one-way import rule is checked by import-linter (`lint-imports` in `make test`, the
contract in pyproject.toml); these are the size limits of docs/contributing.md."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "gltf_framecull"
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
# Declarative tables, not logic: an HTML template.
TABLES = {("report/page.py", "render_html")}


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


@pytest.mark.parametrize("module", _modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_modules_and_functions_are_small(module: Path) -> None:
    source = module.read_text()
    assert source.count("\n") <= MAX_MODULE_LINES, f"{module} has more than 400 lines"
    name = str(module.relative_to(PACKAGE))
    long = [
        (node.name, node.end_lineno - node.lineno + 1)
        for node in ast.walk(ast.parse(source))
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
        and (name, node.name) not in TABLES
    ]
    assert not long, f"{name}: functions over {MAX_FUNCTION_LINES} lines: {long}"


@pytest.mark.parametrize("script", ["run.py", "decimate.py"])
def test_the_bench_scripts_import(script: str) -> None:
    """`make bench` is not part of the suite; its imports of the library are checked here."""
    code = f"import runpy; runpy.run_path({str(ROOT / 'bench' / script)!r}, run_name='bench')"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
