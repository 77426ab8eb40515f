"""Quantized keys (anim/quantize.py): the encoding against the spec's decoding, three.js's
own slerp of non-unit keys, and culled files whose 16-bit keys keep the bound as an
independent reference measures it."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import JS_DIR, assert_valid_output
from reference import compose_threejs, load_document, threejs_slerp, vertex_error

from gltf_framecull import cull
from gltf_framecull.anim.quantize import (
    SHORT,
    UNSIGNED_SHORT,
    quantize_rotations,
    quantized,
    stored_values,
    stored_values_of,
    stored_weights,
    weight_component,
)
from gltf_framecull.anim.quaternion import slerp_as_threejs


def test_rotation_codes_decode_within_half_a_code() -> None:
    """round(32767 q) of unit q decodes (c / 32767) within 0.5 / 32767 per component; the
    sign of q does not change the codes' magnitudes."""
    rng = np.random.default_rng(5)
    q = rng.normal(size=(20000, 4))
    unit = q / np.linalg.norm(q, axis=1, keepdims=True)
    codes = quantize_rotations(q * 3.0)  # normalized first
    assert codes.dtype == np.int16 and np.abs(codes).max() <= 32767
    assert np.abs(codes / 32767.0 - unit).max() <= 0.5 / 32767 + 1e-12
    np.testing.assert_array_equal(quantize_rotations(-q), -codes)
    np.testing.assert_array_equal(quantized(q), codes / 32767.0)


def test_weights_take_the_type_of_their_range() -> None:
    assert weight_component(np.array([0.0, 0.25, 1.0])) == UNSIGNED_SHORT
    assert weight_component(np.array([-0.5, 1.0])) == SHORT
    assert weight_component(np.array([0.0, 1.5])) is None
    w = np.array([0.0, 1 / 3, 0.5, 1.0])
    np.testing.assert_array_equal(stored_weights(w, UNSIGNED_SHORT), np.round(w * 65535) / 65535)
    np.testing.assert_array_equal(stored_weights(-w, SHORT), -np.round(w * 32767) / 32767)


@pytest.mark.skipif(
    shutil.which("node") is None or not (JS_DIR / "node_modules" / "three").is_dir(),
    reason="needs node and three (make test installs them)",
)
def test_threejs_slerp_model_matches_threejs() -> None:
    """slerp_as_threejs and the reference's threejs_slerp against three.js's own
    Quaternion.slerpFlat, on decoded 16-bit keys (not unit), near and far apart, equal, and
    at u = 0 and 1; the reference's compose_threejs against Matrix4.compose of such keys."""
    rng = np.random.default_rng(9)
    q0 = quantized(rng.normal(size=(300, 4)))
    near = quantized(q0[150:] + rng.normal(size=(150, 4)) * 1e-3)
    q1 = np.concatenate([quantized(rng.normal(size=(150, 4))), near])
    q1[:10] = q0[:10]  # equal keys
    u = rng.uniform(0, 1, 300)
    u[10:20], u[20:30] = 0.0, 1.0
    scale = rng.uniform(0.5, 2.0, (300, 3))
    request = json.dumps(
        {"q0": q0.tolist(), "q1": q1.tolist(), "u": u.tolist(), "s": scale.tolist()}
    )
    done = subprocess.run(
        ["node", str(JS_DIR / "three_slerp.mjs")], input=request, capture_output=True,
        text=True, check=True, cwd=JS_DIR,
    )
    three = json.loads(done.stdout)
    slerped = np.array(three["slerp"])
    np.testing.assert_allclose(slerp_as_threejs(q0, q1, u), slerped, atol=1e-12)
    # the test oracle's own model of three.js (tests/reference.py), checked the same way
    np.testing.assert_allclose(threejs_slerp(q0, q1, u), slerped, atol=1e-12)
    composed = np.array(three["compose"]).reshape(-1, 4, 4).transpose(0, 2, 1)[:, :3, :3]
    np.testing.assert_allclose(compose_threejs(q0, scale), composed, atol=1e-12)


def _outputs(path: Path, path_kind: str) -> list[tuple[int, bool]]:
    """(componentType, normalized) of the output accessor of every channel on `path_kind`."""
    doc, _ = load_document(path)
    found = []
    for animation in doc.get("animations", []):
        for channel in animation["channels"]:
            if channel["target"].get("path") == path_kind:
                accessor = doc["accessors"][animation["samplers"][channel["sampler"]]["output"]]
                found.append((accessor["componentType"], bool(accessor.get("normalized"))))
    return found


def test_rotations_are_written_as_16_bit_within_the_bound(synthetic: Path, tmp_path: Path) -> None:
    """By default the chain's rotations come out as normalized SHORT, fewer animation bytes
    than with --no-quantize, and the reference measures every vertex within the bound."""
    source = synthetic / "chain.glb"
    out, floats = tmp_path / "q.glb", tmp_path / "f.glb"
    report = cull(source, out)
    plain = cull(source, floats, no_quantize=True)
    kinds = set(_outputs(out, "rotation"))
    assert (SHORT, True) in kinds
    assert set(_outputs(floats, "rotation")) == {(5126, False)}
    assert report.animation_bytes_after < plain.animation_bytes_after
    assert_valid_output(source, out)
    for animation in report.animations:
        if animation.status == "culled":
            assert vertex_error(source, out, animation.index) <= report.error_bound


def test_a_bound_tighter_than_16_bits_keeps_floats(synthetic: Path, tmp_path: Path) -> None:
    """At 1e-7 of the model size 16-bit rotations (about 5e-5 rad) cannot hold: floats."""
    source, out = synthetic / "chain.glb", tmp_path / "tight.glb"
    report = cull(source, out, max_error_rel=1e-7)
    assert set(_outputs(out, "rotation")) <= {(5126, False)}
    assert report.max_vertex_error <= report.error_bound


def test_stored_values_of_many_is_each_on_its_own() -> None:
    """`stored_values_of` decodes the rotations of many samplers in one call and the weights
    by their type: the same values as `stored_values` sampler by sampler."""
    rng = np.random.default_rng(11)
    keys = {
        3: ("rotation", rng.normal(size=(5, 4)), SHORT),
        7: ("weights", rng.uniform(size=(4, 2)), UNSIGNED_SHORT),
        1: ("rotation", rng.normal(size=(2, 8)).reshape(4, 4), SHORT),
        9: ("weights", rng.uniform(-1, 1, size=(3, 1)), SHORT),
    }
    found = stored_values_of(keys)
    assert found.keys() == keys.keys()
    for index, (path, values, kind) in keys.items():
        np.testing.assert_array_equal(found[index], stored_values(path, values, kind))
