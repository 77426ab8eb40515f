"""The command line: summary, JSON, exit codes, and nothing written on bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

JSON_KEYS = {
    "input",
    "output",
    "file_bytes_before",
    "file_bytes_after",
    "animation_bytes_before",
    "animation_bytes_after",
    "max_joint_error",
    "animations",
}
ANIMATION_KEYS = {
    "name",
    "frames_before",
    "frames_after",
    "keys_before",
    "keys_after",
    "max_joint_error",
}


def run(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gltf_framecull", *map(str, args)], capture_output=True, text=True
    )


def test_summary(synthetic: Path, tmp_path: Path) -> None:
    done = run(synthetic / "chain.glb", tmp_path / "out.glb", "--keep", "0.5")
    assert done.returncode == 0, done.stderr
    assert "Wave" in done.stdout and "60 -> 30" in done.stdout
    assert "vertex error" in done.stdout and "joint error" in done.stdout
    assert (tmp_path / "out.glb").is_file()


def test_json(synthetic: Path, tmp_path: Path) -> None:
    done = run(
        synthetic / "multi.glb", tmp_path / "out.glb", "--ta", "0.001", "--td", "0.0005", "--json"
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report.keys() >= JSON_KEYS
    assert report["file_bytes_after"] == (tmp_path / "out.glb").stat().st_size
    for animation in report["animations"]:
        assert animation.keys() >= ANIMATION_KEYS
        assert animation["ta"] == 0.001 and animation["td"] == 0.0005
        assert animation["frames_after"] <= animation["frames_before"]


def test_default_is_the_error_bound_of_a_thousandth_of_the_model(
    synthetic: Path, tmp_path: Path
) -> None:
    report = json.loads(run(synthetic / "chain.glb", tmp_path / "o.glb", "--json").stdout)
    assert report["error_bound"] == pytest.approx(0.001 * report["model_size"])
    assert 0 < report["max_vertex_error"] <= report["error_bound"]
    assert report["max_vertex_error_rel"] == pytest.approx(
        report["max_vertex_error"] / report["model_size"]
    )
    for a in report["animations"]:
        assert {"max_vertex_error", "max_vertex_error_rel"} <= a.keys()


def test_absolute_bound(synthetic: Path, tmp_path: Path) -> None:
    loose = json.loads(
        run(synthetic / "chain.glb", tmp_path / "a.glb", "--max-error", "0.02", "--json").stdout
    )
    tight = json.loads(
        run(synthetic / "chain.glb", tmp_path / "b.glb", "--max-error", "0.002", "--json").stdout
    )
    assert loose["error_bound"] == 0.02 and loose["max_vertex_error"] <= 0.02
    assert tight["max_vertex_error"] <= 0.002
    assert loose["animation_bytes_after"] < tight["animation_bytes_after"]


def garbage(tmp_path: Path) -> Path:
    path = tmp_path / "garbage.glb"
    path.write_bytes(b"not a gltf file at all")
    return path


def truncated(tmp_path: Path, synthetic: Path) -> Path:
    path = tmp_path / "truncated.glb"
    path.write_bytes((synthetic / "chain.glb").read_bytes()[:3000])
    return path


def bad_accessor(tmp_path: Path, synthetic: Path) -> Path:
    doc = json.loads((synthetic / "rigid.gltf").read_text())
    doc["animations"][0]["samplers"][0]["input"] = 999
    path = tmp_path / "bad.gltf"
    path.write_text(json.dumps(doc))
    return path


def missing_bin(tmp_path: Path, synthetic: Path) -> Path:
    path = tmp_path / "layouts.gltf"
    path.write_text((synthetic / "layouts.gltf").read_text())  # its .bin is not copied
    return path


@pytest.mark.parametrize(
    "make_input",
    [
        lambda tmp, syn: tmp / "does-not-exist.glb",
        lambda tmp, syn: garbage(tmp),
        lambda tmp, syn: truncated(tmp, syn),
        lambda tmp, syn: bad_accessor(tmp, syn),
        lambda tmp, syn: missing_bin(tmp, syn),
    ],
    ids=["missing", "garbage", "truncated", "bad-accessor", "missing-bin"],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(
    make_input, synthetic: Path, tmp_path: Path
) -> None:
    source = make_input(tmp_path, synthetic)
    out = tmp_path / "out.glb"
    out.write_bytes(b"previous content")
    done = run(source, out)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and str(source) in lines[0], done.stderr
    assert "Traceback" not in done.stderr
    assert out.read_bytes() == b"previous content"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


@pytest.mark.parametrize(
    "flags",
    [
        ["--keep", "0"],
        ["--keep", "1.5"],
        ["--keep", "x"],
        ["--keep", "0.5", "--ta", "1"],
        ["--ta", "-1"],
        ["--bogus"],
    ],
)
def test_bad_flags_exit_2_with_one_line(flags: list[str], synthetic: Path, tmp_path: Path) -> None:
    out = tmp_path / "out.glb"
    done = run(synthetic / "chain.glb", out, *flags)
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not out.exists()


def test_help_is_printed_whole_and_exits_0(monkeypatch: pytest.MonkeyPatch) -> None:
    """The command ends the process itself (no interpreter teardown) once its output is
    flushed: the whole help text arrives through the pipe, with argparse's exit code."""
    from gltf_framecull.shell.cli import build_parser

    monkeypatch.setenv("COLUMNS", "100")
    monkeypatch.delenv("PYTHONUNBUFFERED", raising=False)  # stdout block-buffered in a pipe
    done = run("--help")
    assert done.returncode == 0, done.stderr
    assert done.stdout == build_parser().format_help()
    assert len(done.stdout) > 4096  # more than one write of a pipe's buffered stdout


def test_a_closed_stdout_is_no_error(synthetic: Path, tmp_path: Path) -> None:
    """With stdout closed by the shell (`>&-`, so sys.stdout is None) the run writes its
    output and exits 0, with nothing on stderr."""
    out = tmp_path / "out.glb"
    command = f'"{sys.executable}" -m gltf_framecull "{synthetic / "chain.glb"}" "{out}" >&-'
    done = subprocess.run(["sh", "-c", command], capture_output=True, text=True)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    assert out.is_file()


def test_a_run_does_not_load_numpy_ma(synthetic: Path, tmp_path: Path) -> None:
    """np.unique imports numpy.ma (13 ms) at its first call; a run of the command uses
    `anim.sample.distinct` instead, so that no small file pays for it."""
    probe = (
        "import sys; from gltf_framecull.shell.cli import main; "
        f"main([{str(synthetic / 'multi.glb')!r}, {str(tmp_path / 'out.glb')!r}]); "
        "print('numpy.ma' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "False"


def test_bad_output_extension(synthetic: Path, tmp_path: Path) -> None:
    done = run(synthetic / "chain.glb", tmp_path / "out.fbx")
    assert done.returncode == 2 and "out.fbx" in done.stderr


def test_output_gets_the_usual_file_mode(synthetic: Path, tmp_path: Path) -> None:
    """Written atomically through a temporary file, but with the mode open() would give."""
    import os

    umask = os.umask(0o022)
    try:
        out = tmp_path / "new.glb"
        assert run(synthetic / "chain.glb", out).returncode == 0
        assert out.stat().st_mode & 0o777 == 0o644
        existing = tmp_path / "existing.glb"
        existing.write_bytes(b"old")
        existing.chmod(0o664)
        assert run(synthetic / "chain.glb", existing).returncode == 0
        assert existing.stat().st_mode & 0o777 == 0o664
    finally:
        os.umask(umask)


@pytest.mark.parametrize("keys", ["shared", "per-channel"])
def test_keys_flag_reaches_the_library(synthetic: Path, tmp_path: Path, keys: str) -> None:
    done = run(synthetic / "chain.glb", tmp_path / "o.glb", "--keys", keys, "--json")
    assert done.returncode == 0, done.stderr
    assert {a["keys"] for a in json.loads(done.stdout)["animations"]} == {keys}
