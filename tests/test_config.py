"""Options of a repository: pyproject.toml [tool.gltf-framecull] and .gltf-framecull.toml,
found by walking up from the files, overridden by flags, checked like flags."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from gltf_framecull import read_asset
from gltf_framecull.gltf.record import output_settings
from gltf_framecull.options import PRESETS
from gltf_framecull.shell.cli import main
from gltf_framecull.shell.config import find_config


@pytest.fixture
def project(tmp_path: Path, synthetic: Path) -> Path:
    """A git-repository-like folder (its .git bounds the search) with assets/chain.glb."""
    root = tmp_path / "project"
    (root / ".git").mkdir(parents=True)
    (root / "assets").mkdir()
    shutil.copy(synthetic / "chain.glb", root / "assets" / "chain.glb")
    return root


def run_json(capsys: pytest.CaptureFixture[str], *args: str | Path) -> dict:
    capsys.readouterr()
    assert main([*map(str, args), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_pyproject_table_is_used(
    project: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (project / "pyproject.toml").write_text(
        '[project]\nname = "art"\n\n[tool.gltf-framecull]\nmax-error-rel = 0.002\nkeys = "shared"\n'
    )
    report = run_json(capsys, project / "assets" / "chain.glb", tmp_path / "out.glb")
    assert report["error_bound"] == pytest.approx(0.002 * report["model_size"])
    assert {a["keys"] for a in report["animations"]} == {"shared"}
    assert report["settings"]["max_error_rel"] == 0.002 and report["settings"]["keys"] == "shared"


def test_flags_override_the_file(
    project: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (project / ".gltf-framecull.toml").write_text('max-error-rel = 0.002\nkeys = "shared"\n')
    source = project / "assets" / "chain.glb"
    tight = run_json(capsys, source, tmp_path / "a.glb", "--max-error-rel", "0.0005")
    assert tight["error_bound"] == pytest.approx(0.0005 * tight["model_size"])
    assert {a["keys"] for a in tight["animations"]} == {"shared"}  # from the file
    absolute = run_json(capsys, source, tmp_path / "b.glb", "--max-error", "0.01")
    assert absolute["error_bound"] == 0.01  # another mode replaces the file's mode
    paper = run_json(capsys, source, tmp_path / "c.glb", "--keep", "0.5")
    assert paper["error_bound"] is None  # ... and its keys, which need a bound
    assert all(a["ta"] is not None for a in paper["animations"])
    assert any(a["frames_before"] == 60 and a["frames_after"] == 30 for a in paper["animations"])
    mixed = run_json(capsys, source, tmp_path / "d.glb", "--keys", "per-channel")
    assert {a["keys"] for a in mixed["animations"]} == {"per-channel"}


def test_a_preset_in_the_file(
    project: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (project / ".gltf-framecull.toml").write_text('preset = "mobile"\n')
    source = project / "assets" / "chain.glb"
    mobile = run_json(capsys, source, tmp_path / "a.glb")
    assert mobile["settings"] == output_settings(PRESETS["mobile"])
    assert mobile["triangles_after"] < mobile["triangles_before"]
    tighter = run_json(capsys, source, tmp_path / "b.glb", "--max-error-rel", "0.0005")
    assert tighter["settings"] == output_settings({**PRESETS["mobile"], "max_error_rel": 0.0005})


def test_the_dedicated_file_comes_first_and_the_nearest_folder_wins(
    project: Path, tmp_path: Path
) -> None:
    (project / "pyproject.toml").write_text("[tool.gltf-framecull]\nmax-error-rel = 0.002\n")
    (project / ".gltf-framecull.toml").write_text("max-error-rel = 0.003\n")
    assert find_config(project / "assets").path == project / ".gltf-framecull.toml"
    (project / "assets" / "pyproject.toml").write_text("[tool.other]\nx = 1\n")  # no table
    assert find_config(project / "assets").table == {"max-error-rel": 0.003}
    (project / "assets" / ".gltf-framecull.toml").write_text("max-error = 0.01\n")
    assert find_config(project / "assets").table == {"max-error": 0.01}


def test_the_search_stops_at_the_repository_root(project: Path) -> None:
    (project.parent / ".gltf-framecull.toml").write_text("max-error-rel = 0.5\n")
    assert find_config(project / "assets").path is None
    shutil.rmtree(project / ".git")
    assert find_config(project / "assets").path == project.parent / ".gltf-framecull.toml"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("max-eror-rel = 0.002\n", "unknown key 'max-eror-rel'"),
        ("max_error_rel = 0.002\n", "unknown key 'max_error_rel'"),
        ("max-error-rel = -1\n", "max-error-rel = -1"),
        ('max-error-rel = "small"\n', "max-error-rel = 'small'"),
        ('keys = "some"\n', "give one of auto, shared, per-channel"),
        ("keep = 2\n", "keep = 2"),
        ("max-error-rel = [1]\n", "single value"),
        ("max-error-rel = \n", "invalid TOML"),
        ("jobs = 2\n", "unknown key 'jobs'"),
    ],
)
def test_a_bad_file_exits_2_with_one_line(
    project: Path, tmp_path: Path, text: str, message: str
) -> None:
    config = project / ".gltf-framecull.toml"
    config.write_text(text)
    out = tmp_path / "out.glb"
    done = subprocess.run(
        [sys.executable, "-m", "gltf_framecull", project / "assets" / "chain.glb", out],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and str(config) in lines[0] and message in lines[0], done.stderr
    assert not out.exists()


def test_two_modes_in_the_file_are_bad_usage(project: Path, tmp_path: Path) -> None:
    (project / ".gltf-framecull.toml").write_text("max-error-rel = 0.002\nkeep = 0.5\n")
    with pytest.raises(SystemExit) as exit_:
        main([str(project / "assets" / "chain.glb"), str(tmp_path / "o.glb")])
    assert exit_.value.code == 2 and not (tmp_path / "o.glb").exists()


def test_in_place_and_check_use_the_file(project: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (project / "pyproject.toml").write_text("[tool.gltf-framecull]\nmax-error-rel = 0.002\n")
    asset = project / "assets" / "chain.glb"
    assert main(["--in-place", str(asset)]) == 0
    record = read_asset(asset).gltf["asset"]["extras"]["gltf-framecull"]
    assert record["settings"]["max_error_rel"] == 0.002
    assert main(["--check", str(asset)]) == 0  # the same settings, from the file
    assert main(["--check", str(asset), "--max-error-rel", "0.001"]) == 1
    assert "max_error_rel 0.002 -> 0.001" in capsys.readouterr().out
