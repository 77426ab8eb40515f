"""The error boundary of many files (--out-dir, --in-place, --check: the batch and the
pre-commit hooks): a bug in one file's run is one line "internal error, please report" and
exit 3, with its traceback only under --debug, also when it happened in a worker process."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

from gltf_framecull.shell import batch, cli, console, errors

INTERNAL = "internal error, please report"
PLANTED = "KeyError: 'planted bug'"


def planted(*args, **kwargs):
    raise KeyError("planted bug")


def copies(synthetic: Path, folder: Path) -> list[str]:
    folder.mkdir()
    for name in ("chain.glb", "multi.glb"):
        shutil.copy(synthetic / name, folder / name)
    return [str(folder / "chain.glb"), str(folder / "multi.glb")]


def stderr_of(capsys, *argv: str) -> tuple[int, list[str]]:
    code = cli.main(list(argv))
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("mode", ["out-dir", "in-place", "check"])
def test_a_bug_in_a_file_is_one_line_and_exit_3(capsys, synthetic, tmp_path, monkeypatch, mode):
    files = copies(synthetic, tmp_path / "in")
    monkeypatch.setattr(batch, "cull", planted)
    monkeypatch.setattr(batch, "why_process", planted)  # what --check runs
    argv = {"out-dir": ["--out-dir", str(tmp_path / "out")], "in-place": ["--in-place"],
            "check": ["--check"]}[mode] + ["--jobs", "1"] * (mode != "check") + files  # fmt: skip
    code, lines = stderr_of(capsys, *argv)
    assert code == 3
    assert len(lines) == 2, lines  # one line per file, no traceback
    for file, line in zip(files, lines, strict=True):
        assert line.startswith(f"gltf-framecull: error: {file}: {INTERNAL}") and PLANTED in line
    code, lines = stderr_of(capsys, *argv, "--debug")
    assert code == 3
    assert lines.count("Traceback (most recent call last):") == 2, lines
    assert sum(line == PLANTED for line in lines) == 2 and f"{INTERNAL}" in lines[0]


def test_a_bug_outside_the_files_is_one_line_too(capsys, synthetic, tmp_path, monkeypatch):
    files = copies(synthetic, tmp_path / "in")
    monkeypatch.setattr(console, "_finish", planted)
    argv = ["--out-dir", str(tmp_path / "out"), "--jobs", "1", *files]
    code, lines = stderr_of(capsys, *argv)
    assert code == 3 and lines == [f"gltf-framecull: error: {errors.INTERNAL} ({PLANTED})"]
    code, lines = stderr_of(capsys, *argv, "--debug")
    assert code == 3 and lines[1] == "Traceback (most recent call last):" and lines[-1] == PLANTED


# Loaded by every Python process of the run below (the CLI, the forkserver and its workers):
# `cull` raises in whichever process runs a file, naming that process.
SITECUSTOMIZE = """
import os
import gltf_framecull.shell.batch as batch

def planted(source, *args):
    raise KeyError(f"planted bug in process {os.getpid()}")

batch.cull = planted
"""


def test_a_bug_in_a_worker_process_keeps_its_traceback(synthetic, tmp_path) -> None:
    files = copies(synthetic, tmp_path / "in")
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(SITECUSTOMIZE)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(hook), str(ROOT)])}
    argv = [sys.executable, "-m", "gltf_framecull", "--out-dir", str(tmp_path / "out")]
    argv += ["--jobs", "2", *files]
    for debug in (False, True):
        done = subprocess.Popen(
            argv + ["--debug"] * debug, env=env, stderr=subprocess.PIPE, text=True,
            stdout=subprocess.DEVNULL,
        )  # fmt: skip
        err = done.communicate(timeout=300)[1]
        assert done.returncode == 3, err
        lines = err.strip().splitlines()
        failures = [line for line in lines if line.startswith("gltf-framecull: error: ")]
        assert len(failures) == 2 and all(INTERNAL in line for line in failures), lines
        workers = {line.rsplit("process ", 1)[1].rstrip("')") for line in failures}
        assert str(done.pid) not in workers  # raised in the pool's processes, not the CLI's
        if not debug:
            assert lines == failures  # nothing but the two lines
        else:
            assert lines.count("Traceback (most recent call last):") == 2, lines
            assert any('batch.py", line' in line and "run_one" in line for line in lines)
