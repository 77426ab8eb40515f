"""Idempotence: the record in asset.extras, pass-through, in-place writes, and no error that
accumulates over runs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from conftest import assert_valid_output
from reference import load_document, vertex_error

import gltf_framecull
from gltf_framecull import cull, read_asset, write_asset
from gltf_framecull.gltf.record import (
    RECORD_KEY,
    animation_digest,
    output_settings,
    why_process,
)
from gltf_framecull.shell.cli import main

DEFAULT_MODE = {
    "keep": None,
    "ta": None,
    "td": None,
    "max_error": None,
    "max_error_rel": 0.001,
    "keys": "auto",
}
DEFAULT_SETTINGS = output_settings({})  # DEFAULT_MODE and every other option's default


def test_the_settings_are_every_option_that_shapes_the_output() -> None:
    assert tuple(DEFAULT_SETTINGS) == (
        "keep", "ta", "td", "max_error", "max_error_rel", "keys", "decimate", "decimate_error",
        "no_quantize", "exact_keys", "compress", "compress_fallback",
    )
    assert {k: DEFAULT_SETTINGS[k] for k in DEFAULT_MODE} == DEFAULT_MODE
    assert "force" not in DEFAULT_SETTINGS and "report" not in DEFAULT_SETTINGS
    assert output_settings({"max_error_rel": 0.001, "keys": "auto"}) == DEFAULT_SETTINGS
    assert output_settings({"keep": 0.5})["max_error_rel"] is None
    with pytest.raises(ValueError):
        output_settings({"keep": 0.5, "max_error": 0.1})


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file of `folder` (hidden temporary files included) by name."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def copy_fixture(synthetic: Path, name: str, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(synthetic / name, folder / name)
    if name == "layouts.gltf":
        shutil.copy(synthetic / "layouts.bin", folder / "layouts.bin")
    return folder / name


def worst_error(original: Path, result: Path, stride: int) -> float:
    """The largest probe error of `result` against `original`, over every animation, by the
    independent reference implementation."""
    animations = load_document(original)[0].get("animations", [])
    return max(vertex_error(original, result, i, stride) for i in range(len(animations)))


@pytest.mark.parametrize("name", ["chain.glb", "layouts.gltf"])
def test_ten_runs_in_place_are_one_run(synthetic: Path, tmp_path: Path, name: str) -> None:
    path = copy_fixture(synthetic, name, tmp_path / "repo")
    original = copy_fixture(synthetic, name, tmp_path / "original")
    before = snapshot(path.parent)
    first = cull(path, path)
    assert first.status == "processed"
    after_one = snapshot(path.parent)
    assert after_one.keys() == before.keys()  # same names (.gltf keeps its .bin), no stray file
    assert all(after_one[n] != before[n] for n in before)  # the .bin is rewritten too
    for _ in range(9):
        again = cull(path, path)
        assert again.status == "already processed"
        assert snapshot(path.parent) == after_one
    # ... so ten runs are exactly as far from the original as one, within the bound.
    assert worst_error(original, path, first.probe_stride) <= first.error_bound
    assert_valid_output(original, path)


def test_the_record_holds_the_settings_and_keeps_other_extras(
    synthetic: Path, tmp_path: Path
) -> None:
    source = read_asset(synthetic / "chain.glb")
    source.gltf["asset"]["extras"] = {"author": "studio"}
    write_asset(source, tmp_path / "in.glb")
    report = cull(tmp_path / "in.glb", tmp_path / "out.glb", max_error_rel=0.001)
    extras = load_document(tmp_path / "out.glb")[0]["asset"]["extras"]
    assert extras["author"] == "studio"
    record = extras[RECORD_KEY]
    assert record["version"] == gltf_framecull.__version__
    assert record["settings"] == {"max_error_rel": 0.001, "keys": "auto"}  # None left out
    assert report.settings == DEFAULT_SETTINGS
    assert record["animations"] == animation_digest(read_asset(tmp_path / "out.glb"))
    assert record["animations"].startswith("sha256:") and len(record["animations"]) == 71


def test_the_default_and_its_explicit_value_are_the_same_settings(
    synthetic: Path, tmp_path: Path
) -> None:
    cull(synthetic / "chain.glb", tmp_path / "a.glb")  # the default mode
    again = cull(tmp_path / "a.glb", tmp_path / "b.glb", max_error_rel=0.001, keys="auto")
    assert again.status == "already processed"
    assert (tmp_path / "b.glb").read_bytes() == (tmp_path / "a.glb").read_bytes()
    assert again.file_bytes_before == again.file_bytes_after == (tmp_path / "a.glb").stat().st_size
    assert [a.status for a in again.animations] == ["unchanged"] * len(again.animations)


def test_a_processed_gltf_copied_elsewhere_is_passed_through(
    synthetic: Path, tmp_path: Path
) -> None:
    path = copy_fixture(synthetic, "layouts.gltf", tmp_path / "a")
    cull(path, path)
    out = tmp_path / "b" / "layouts.gltf"
    out.parent.mkdir()
    assert cull(path, out).status == "already processed"
    assert snapshot(out.parent) == snapshot(path.parent)


def test_other_settings_process_the_file_as_it_is_and_say_so(
    synthetic: Path, tmp_path: Path
) -> None:
    cull(synthetic / "chain.glb", tmp_path / "a.glb")
    looser = cull(tmp_path / "a.glb", tmp_path / "b.glb", max_error_rel=0.004)
    assert looser.status == "processed"
    assert any("other settings (max_error_rel 0.001 -> 0.004)" in w for w in looser.warnings)
    assert any("measured against this input" in w for w in looser.warnings)
    assert looser.animation_bytes_after < looser.animation_bytes_before
    settings = load_document(tmp_path / "b.glb")[0]["asset"]["extras"][RECORD_KEY]["settings"]
    assert settings == {"max_error_rel": 0.004, "keys": "auto"}
    assert looser.settings == {**DEFAULT_SETTINGS, "max_error_rel": 0.004}


def test_force_processes_again_from_the_file_as_it_is(synthetic: Path, tmp_path: Path) -> None:
    """Re-processing measures against its input: each run stays within the bound of its own
    input, so against the original the errors add up to at most twice the bound."""
    original = synthetic / "multi.glb"
    first = cull(original, tmp_path / "a.glb")
    forced = cull(tmp_path / "a.glb", tmp_path / "b.glb", force=True)
    assert forced.status == "processed"
    assert any("force" in w for w in forced.warnings)
    assert forced.max_vertex_error <= forced.error_bound
    assert forced.error_bound == pytest.approx(first.error_bound, rel=1e-6)
    against_original = worst_error(original, tmp_path / "b.glb", first.probe_stride)
    assert against_original <= first.error_bound + forced.error_bound
    assert forced.animation_bytes_after <= first.animation_bytes_after


def test_an_edited_animation_is_processed_again(synthetic: Path, tmp_path: Path) -> None:
    cull(synthetic / "chain.glb", tmp_path / "a.glb")
    edited = read_asset(tmp_path / "a.glb")
    assert why_process(edited, DEFAULT_SETTINGS) == ""
    sampler = next(
        s for s in edited.gltf["animations"][0]["samplers"] if s.get("interpolation") != "STEP"
    )
    sampler["interpolation"] = "STEP"  # an edit by a tool that keeps asset.extras
    write_asset(edited, tmp_path / "edited.glb")
    reason = why_process(read_asset(tmp_path / "edited.glb"), DEFAULT_SETTINGS)
    assert reason == "its animations changed after gltf-framecull processed them"
    assert cull(tmp_path / "edited.glb", tmp_path / "b.glb").status == "processed"


def test_the_digest_ignores_the_container(synthetic: Path, tmp_path: Path) -> None:
    """The same animation data in a .gltf with a .bin hashes as in the .glb."""
    cull(synthetic / "chain.glb", tmp_path / "a.glb")
    write_asset(read_asset(tmp_path / "a.glb"), tmp_path / "a.gltf")
    assert cull(tmp_path / "a.gltf", tmp_path / "b.gltf").status == "already processed"
    assert load_document(tmp_path / "b.gltf")[0] == load_document(tmp_path / "a.gltf")[0]


def test_the_cli_says_already_processed(
    synthetic: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([str(synthetic / "chain.glb"), str(tmp_path / "a.glb")]) == 0
    capsys.readouterr()
    assert main([str(tmp_path / "a.glb"), str(tmp_path / "b.glb")]) == 0
    assert "already processed with these settings" in capsys.readouterr().out
    assert main([str(tmp_path / "a.glb"), str(tmp_path / "c.glb"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["status"] == "already processed" and report["settings"] == DEFAULT_SETTINGS
    assert main([str(tmp_path / "a.glb"), str(tmp_path / "d.glb"), "--force", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["status"] == "processed"


def test_decimation_is_recorded_and_not_done_twice(synthetic: Path, tmp_path: Path) -> None:
    """Options added to cull (here decimate) are part of the record by themselves."""
    first = cull(synthetic / "chain.glb", tmp_path / "a.glb", decimate=0.5)
    assert first.settings == output_settings({"decimate": 0.5})
    assert first.triangles_after < first.triangles_before
    before = (tmp_path / "a.glb").read_bytes()
    again = cull(tmp_path / "a.glb", tmp_path / "a.glb", decimate=0.5)
    assert again.status == "already processed"
    assert again.triangles_after == first.triangles_after
    assert (tmp_path / "a.glb").read_bytes() == before
    undecimated = cull(tmp_path / "a.glb", tmp_path / "b.glb")
    assert undecimated.status == "processed"
    assert any("decimate 0.5 -> None" in w for w in undecimated.warnings)
