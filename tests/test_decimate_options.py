"""Mesh decimation's options (`--decimate`, `--decimate-error`, `--preset mobile`) and the
primitives it leaves as they were, with the reason in the report: too small, not triangles,
or holding values that are not finite. Files read back with tests/reference.py."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import assert_valid_output
from decimated import KEEP, RATIO
from reference import Reference
from strict_cases import edited_floats

from gltf_framecull import cull, read_asset, write_asset
from gltf_framecull.mesh.decimate import MIN_TRIANGLES
from gltf_framecull.shell.cli import main


def test_options_are_checked(tmp_path, synthetic) -> None:
    source = synthetic / "textured.glb"
    for bad in ({"decimate": 0.0}, {"decimate": 1.5}, {"decimate_error": -0.1}):
        with pytest.raises(ValueError):
            cull(source, tmp_path / "out.glb", **bad)
    assert not (tmp_path / "out.glb").exists()
    for flags in (["--decimate", "0"], ["--decimate", "2"], ["--decimate-error", "-1"]):
        with pytest.raises(SystemExit) as stop:
            main([str(source), str(tmp_path / "out.glb"), *flags])
        assert stop.value.code == 2
    assert not (tmp_path / "out.glb").exists()


def test_preset_mobile(tmp_path, synthetic, capsys) -> None:
    source = synthetic / "textured.glb"
    assert main([str(source), str(tmp_path / "a.glb"), "--preset", "mobile", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    settings = summary["settings"]
    assert (settings["max_error_rel"], settings["decimate"], settings["decimate_error"]) == (
        0.002,
        0.5,
        0.02,
    )
    assert summary["triangles_after"] < summary["triangles_before"]
    assert {"deviation", "deviation_rel", "triangles_before", "triangles_after"} <= summary[
        "primitives"
    ][0].keys()
    # options given as flags win; a mode given replaces the preset's
    assert (
        main(
            [
                str(source),
                str(tmp_path / "b.glb"),
                "--preset",
                "mobile",
                "--keep",
                "0.5",
                "--decimate",
                "0.3",
                "--json",
            ]
        )
        == 0
    )
    settings = json.loads(capsys.readouterr().out)["settings"]
    assert (settings["keep"], settings["max_error_rel"], settings["decimate"]) == (0.5, None, 0.3)
    assert settings["decimate_error"] == 0.02
    assert main([str(source), str(tmp_path / "c.glb"), "--decimate", "0.5"]) == 0
    assert "triangles        816 -> 408 (50%)" in capsys.readouterr().out


def test_small_and_non_triangle_primitives_pass_through(tmp_path, synthetic) -> None:
    """rigid.gltf's cube cut to 6 triangles is too small (under MIN_TRIANGLES); a LINES copy
    of the vase is not triangles: both are written as they were."""
    asset = read_asset(synthetic / "textured.glb")
    mesh = asset.gltf["meshes"][0]
    lines = dict(mesh["primitives"][0], mode=1)
    lines.pop("targets")
    mesh["primitives"].append(lines)
    mesh.pop("weights")
    mesh.pop("extras")
    mesh["primitives"][0].pop("targets")
    write_asset(asset, tmp_path / "mixed.glb")
    report = cull(tmp_path / "mixed.glb", tmp_path / "out.glb", keep=KEEP, decimate=RATIO)
    first, second = report.primitives
    assert first.status == "decimated"
    assert second.status == "unchanged" and "mode 1" in second.note
    ref_in, ref_out = Reference(tmp_path / "mixed.glb"), Reference(tmp_path / "out.glb")
    old, new = ref_in.gltf.meshes[0].primitives[1], ref_out.gltf.meshes[0].primitives[1]
    np.testing.assert_array_equal(ref_in.accessor(old.indices), ref_out.accessor(new.indices))
    np.testing.assert_array_equal(
        ref_in.accessor(old.attributes.POSITION), ref_out.accessor(new.attributes.POSITION)
    )
    rigid = read_asset(synthetic / "rigid.gltf")
    indices = rigid.gltf["accessors"][rigid.gltf["meshes"][0]["primitives"][0]["indices"]]
    indices["count"] = 3 * (MIN_TRIANGLES - 2)
    write_asset(rigid, tmp_path / "small.glb")
    small = cull(tmp_path / "small.glb", tmp_path / "small.out.glb", keep=KEEP, decimate=RATIO)
    first = small.primitives[0]
    assert first.status == "unchanged" and f"fewer than {MIN_TRIANGLES}" in first.note
    assert first.triangles_after == first.triangles_before == MIN_TRIANGLES - 2
    ref_in, ref_out = Reference(tmp_path / "small.glb"), Reference(tmp_path / "small.out.glb")
    old, new = ref_in.gltf.meshes[0].primitives[0], ref_out.gltf.meshes[0].primitives[0]
    np.testing.assert_array_equal(ref_in.accessor(old.indices), ref_out.accessor(new.indices))


def test_a_primitive_with_non_finite_normals_passes_through(tmp_path, synthetic) -> None:
    """Blending would spread a NaN normal to its neighbours, and min/max could not be
    written: chain.glb with one NaN normal component is processed, its primitive left as it
    was with a warning naming the attribute, and no validator error added."""
    source = edited_floats(synthetic / "chain.glb", tmp_path / "in.glb", 1, {4: float("nan")})
    report = cull(source, tmp_path / "out.glb", keep=KEEP, decimate=RATIO)
    (primitive,) = report.primitives
    assert primitive.status == "unchanged" and "NORMAL holds values that are not finite" in (
        primitive.note
    )
    assert any("NORMAL" in w for w in report.warnings)
    assert_valid_output(source, tmp_path / "out.glb")
    ref_in, ref_out = Reference(source), Reference(tmp_path / "out.glb")
    old, new = ref_in.gltf.meshes[0].primitives[0], ref_out.gltf.meshes[0].primitives[0]
    np.testing.assert_array_equal(ref_in.accessor(old.indices), ref_out.accessor(new.indices))
