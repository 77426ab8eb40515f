"""Inputs with degenerate data that runtimes still play, made here from the synthetic
fixtures: each is processed (exit 0), measured by the independent reference within the
bound, and written with no validator error the input did not have.

- a skinned primitive whose WEIGHTS_0 accessor has no bufferView (every weight zero, as
  the spec defines such an accessor): no vertex follows a joint;
- a morphed mesh whose default `weights` are fewer than its targets (none, or one of two):
  the missing weights are zero, as in three.js;
- `normalized: true` on a FLOAT animation output, which the spec forbids and runtimes
  ignore: read as the floats it holds, and not written back.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import assert_valid_output
from reference import vertex_error
from strict_cases import edited, glb_parts

from gltf_framecull import cull


def _processed(source: Path, out: Path) -> None:
    """Processed; the output valid against the input, and every culled animation within
    the bound by the independent reference (every vertex, 4 times per key interval)."""
    report = cull(source, out)
    assert report.max_vertex_error <= report.error_bound
    assert_valid_output(source, out)
    culled = [a for a in report.animations if a.status == "culled"]
    assert culled
    for animation in culled:
        independent = vertex_error(source, out, animation.index, per_interval=4)
        assert independent <= report.error_bound, animation.name


def test_weights_without_a_buffer_view(synthetic: Path, tmp_path: Path) -> None:
    source = edited(
        synthetic / "chain.glb",
        tmp_path / "in.glb",
        lambda doc: doc["accessors"][3].pop("bufferView"),  # WEIGHTS_0: all zero
    )
    _processed(source, tmp_path / "out.glb")


@pytest.mark.parametrize("weights", [[], [0.25]], ids=["none", "one-of-two"])
def test_morph_default_weights_fewer_than_targets(
    synthetic: Path, tmp_path: Path, weights: list[float]
) -> None:
    doc = json.loads((synthetic / "rigid.gltf").read_text())
    morphed = [m for m in doc["meshes"] if m["primitives"][0].get("targets")]
    assert morphed and len(morphed[0]["primitives"][0]["targets"]) == 2
    morphed[0]["weights"] = weights
    source = tmp_path / "in.gltf"
    source.write_text(json.dumps(doc))
    _processed(source, tmp_path / "out.gltf")


def test_normalized_flag_on_float_keys(synthetic: Path, tmp_path: Path) -> None:
    source = edited(
        synthetic / "chain.glb",
        tmp_path / "in.glb",
        lambda doc: doc["accessors"][11].update(normalized=True),  # FLOAT translations
    )
    out = tmp_path / "out.glb"
    _processed(source, out)
    written, _ = glb_parts(out)
    flagged = [a for a in written["accessors"] if a.get("normalized")]
    assert all(a["componentType"] in (5120, 5121, 5122, 5123) for a in flagged), flagged
