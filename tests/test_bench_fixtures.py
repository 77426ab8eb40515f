"""The bench's two synthetic fixtures (fixtures/faces.py): face.glb, 52 blendshapes on a
skinned head, and spline_zero.glb, a CUBICSPLINE clip with every tangent zero. Read back with
the independent reference; the tool's default output re-measured on every vertex, 8 times
per key interval (the bench's "strict" error)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, assert_valid_output, validate
from reference import Reference, vertex_error, vertex_positions

_spec = importlib.util.spec_from_file_location("generate", ROOT / "fixtures" / "generate.py")
generate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(generate)
faces = generate.faces

NEW = ["face.glb", "spline_zero.glb"]
BOUND_REL = 0.001  # the default bound, of the model size


def _size(ref: Reference) -> float:
    """Diagonal of the bounding box of every vertex posed at the first key (scene units)."""
    points = vertex_positions(ref, 0, ref.frame_times(0)[:1])[0]
    return float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))


def test_they_are_generated_and_valid(synthetic: Path) -> None:
    assert set(NEW) <= set(generate.FIXTURE_FILES)
    for report in validate(*(synthetic / name for name in NEW)):
        counts = [report[k] for k in ("errors", "warnings", "infos", "hints")]
        assert counts == [0, 0, 0, 0], report["messages"][:3]


def test_the_face_has_52_local_blendshapes_driven_in_0_1(synthetic: Path) -> None:
    ref = Reference(synthetic / "face.glb")
    (prim,) = ref.gltf.meshes[0].primitives
    vertices = ref.accessor(prim.attributes.POSITION)
    assert 2_900 <= len(vertices) <= 3_100
    names = ref.gltf.meshes[0].extras.targetNames
    assert len(prim.targets) == len(set(names)) == 52
    assert {"eyeBlinkLeft", "jawOpen", "mouthSmileRight", "tongueOut"} <= set(names)
    for target in prim.targets:  # a smooth bump of 1 to 20 mm on one region of the face
        offsets = np.linalg.norm(ref.accessor(target.POSITION), axis=1)
        assert 0.001 <= offsets.max() <= 0.02
        assert 0 < np.count_nonzero(offsets) < len(vertices) / 2  # the front, at most
    weights = ref.accessor(prim.attributes.WEIGHTS_0)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, atol=1e-6)
    assert len(ref.gltf.skins[0].joints) == 3
    (animation,) = ref.gltf.animations
    paths = {(ref.gltf.nodes[c.target.node].name, c.target.path) for c in animation.channels}
    assert paths == {("Face", "weights"), ("Head", "rotation")}
    times = ref.frame_times(0)
    assert times.size == 301 and times[-1] == pytest.approx(10.0)
    np.testing.assert_allclose(np.diff(times), 1 / 30, atol=1e-5)
    channel = next(c for c in animation.channels if c.target.path == "weights")
    sampler = animation.samplers[channel.sampler]
    assert sampler.interpolation == "LINEAR"
    values = ref.accessor(sampler.output).reshape(times.size, 52)
    assert values.min() >= 0.0 and values.max() <= 1.0
    assert np.all(values.max(axis=0) - values.min(axis=0) > 0.2)  # every weight moves
    steps = np.abs(np.diff(values, axis=0)).max()
    assert steps < 0.36  # smooth at 30 fps: the steepest, a blink, moves π/9 a frame


def test_the_zero_tangent_spline_bends_only_between_keys_and_midpoints(
    synthetic: Path, tmp_path: Path
) -> None:
    """Its keys played straight (LINEAR) agree with it at every key and midpoint, but not in
    between: a measure at keys and midpoints alone sees no error where the strict measure,
    8 times per interval, sees more than 1% of the model size (10× the default bound)."""
    source = synthetic / "spline_zero.glb"
    ref = Reference(source)
    (animation,) = ref.gltf.animations
    paths = {c.target.path for c in animation.channels}
    assert paths == {"rotation", "translation"}
    for sampler in animation.samplers:
        assert sampler.interpolation == "CUBICSPLINE"
        assert 55 <= ref.accessor(sampler.input).size <= 65
        rows = ref.accessor(sampler.output).reshape(-1, 3, ref.accessor(sampler.output).shape[1])
        assert np.all(rows[:, [0, 2]] == 0.0)  # every in- and out-tangent
    straight = tmp_path / "spline_zero_linear.glb"
    straight.write_bytes(faces.build_spline_zero(straight=True)["spline_zero_linear.glb"])
    size = _size(ref)
    assert vertex_error(source, straight, 0, per_interval=2) < 1e-6 * size
    assert vertex_error(source, straight, 0, per_interval=8) > 10 * BOUND_REL * size


@pytest.mark.parametrize("name", NEW)
def test_the_default_output_holds_the_bound_on_every_vertex(
    synthetic: Path, name: str, default_cull
) -> None:
    """The README's promise, checked as the bench's strict column measures it."""
    source = synthetic / name
    out, report = default_cull(source)
    assert_valid_output(source, out)
    assert report.error_bound == pytest.approx(BOUND_REL * report.model_size)
    strict = vertex_error(source, out, 0, per_interval=8)
    assert strict <= report.error_bound
    assert report.animation_bytes_after <= report.animation_bytes_before
