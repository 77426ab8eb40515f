"""Inputs with degenerate data that runtimes still play, made here from the synthetic
fixtures: each is processed (exit 0), measured by the independent reference within the
bound, and written with no validator error the input did not have.

- a skinned primitive whose WEIGHTS_0 accessor has no bufferView (every weight zero, as
  the spec defines such an accessor): no vertex follows a joint;
- a morphed mesh whose default `weights` are fewer than its targets (none, or one of two):
  the missing weights are zero, as in three.js;
- `normalized: true` on a FLOAT animation output, which the spec forbids and runtimes
  ignore: read as the floats it holds, and not written back;
- a CUBICSPLINE rotation that passes through the zero quaternion: the identity there;
- a skin whose inverseBindMatrices accessor holds more matrices than the skin has joints
  (the spec asks for at least as many): the extra ones are no joint's;
- hierarchies thousands of nodes deep and skins of tens of thousands of joints: composed
  and skinned in bounded time and memory, the same numbers.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_valid_output
from reference import vertex_error
from strict_cases import edited, edited_floats, glb_parts, write_glb

from gltf_framecull import cull
from gltf_framecull.anim.sample import Sampler, sample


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


def test_more_inverse_bind_matrices_than_joints(synthetic: Path, tmp_path: Path) -> None:
    """The skin's 5 matrices followed by a sixth, all zero (singular, not finite once
    inverted): the same file as with exactly 5, measured with the same errors."""
    doc, binary = glb_parts(synthetic / "chain.glb")
    (skin,) = doc["skins"]
    matrices = doc["accessors"][skin["inverseBindMatrices"]]
    assert matrices["count"] == len(skin["joints"]) == 5
    view = doc["bufferViews"][matrices["bufferView"]]
    start = view.get("byteOffset", 0) + matrices.get("byteOffset", 0)
    padded = binary + b"\0" * (-len(binary) % 4)
    doc["bufferViews"].append({"buffer": 0, "byteOffset": len(padded), "byteLength": 6 * 64})
    doc["buffers"][0]["byteLength"] = len(padded) + 6 * 64
    matrices.update(bufferView=len(doc["bufferViews"]) - 1, count=6, byteOffset=0)
    extended = padded + binary[start : start + 5 * 64] + bytes(64)
    source = write_glb(tmp_path / "in.glb", doc, extended)
    _processed(source, tmp_path / "out.glb")
    plain = cull(synthetic / "chain.glb", tmp_path / "plain.glb")
    extra = cull(source, tmp_path / "again.glb")
    assert [a.max_vertex_error for a in extra.animations] == [
        a.max_vertex_error for a in plain.animations
    ]
    assert extra.model_size == plain.model_size


def test_spline_rotation_through_zero_plays_the_identity() -> None:
    """A CUBICSPLINE rotation between antipodal keys with zero tangents passes through the
    zero quaternion halfway (½ q + ½ (−q)); normalized as three.js's Quaternion.normalize
    does, that is the identity (0, 0, 0, 1), not NaN."""
    turn = np.array([0.0, 0.0, np.sin(0.3), np.cos(0.3)])
    keys = np.zeros((2, 3, 4))
    keys[0, 1], keys[1, 1] = turn, -turn
    sampler = Sampler(np.array([0.0, 1.0]), keys, "CUBICSPLINE", "rotation")
    values = sample(sampler, np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(values, [turn, [0, 0, 0, 1], -turn], atol=1e-12)


def test_spline_rotation_through_zero_is_processed(synthetic: Path, tmp_path: Path) -> None:
    """The same in a file: chain.glb's first rotation as a CUBICSPLINE of 20 keys
    alternating between q and −q (every midpoint the zero quaternion)."""

    doc, binary = glb_parts(synthetic / "chain.glb")
    view = doc["bufferViews"][doc["accessors"][6]["bufferView"]]
    times = np.frombuffer(binary, np.float32, 20, view.get("byteOffset", 0))

    def edit(doc: dict) -> None:
        first = {"bufferView": doc["accessors"][6]["bufferView"], "componentType": 5126}
        first.update(count=20, type="SCALAR", min=[float(times[0])], max=[float(times[-1])])
        doc["accessors"].append(first)
        doc["animations"][0]["samplers"][0].update(
            input=len(doc["accessors"]) - 1, interpolation="CUBICSPLINE"
        )

    keys = {}
    for k in range(20):  # accessor 7: 60 VEC4 = 20 × (in-tangent, value, out-tangent)
        value = (0.0, 0.0, 0.0, 1.0 if k % 2 == 0 else -1.0)
        for part in range(3):
            for c in range(4):
                keys[4 * (3 * k + part) + c] = value[c] if part == 1 else 0.0
    source = edited_floats(synthetic / "chain.glb", tmp_path / "floats.glb", 7, keys)
    source = edited(source, tmp_path / "in.glb", edit)
    _processed(source, tmp_path / "out.glb")


def test_deep_hierarchies_compose_root_first() -> None:
    """A chain of thousands of nodes (a fuzzed file had 100,000), with branches and two
    `matrix` nodes: the world matrices are the products of the local ones from the root
    down, as a level-by-level reference (scipy's rotation matrices, NumPy's products)
    computes them; and one row (the rest pose) alone."""
    from scipy.spatial.transform import Rotation

    from gltf_framecull.anim import pose
    from gltf_framecull.anim.stack import LocalTransforms
    from gltf_framecull.gltf.document import Asset
    from gltf_framecull.gltf.scene import depth_levels

    rng = np.random.default_rng(4)
    for count in (3000, 40):
        parents = np.arange(-1, count - 1)
        parents[rng.choice(np.arange(2, count), count // 10, replace=False)] = 0  # branches
        rotation = rng.normal(size=(3, count, 4))
        translation = rng.normal(0, 0.01, (3, count, 3))
        scale = rng.uniform(0.9, 1.1, (3, count, 3))
        local = LocalTransforms(translation, rotation, scale)
        expected = np.zeros((3, count, 4, 4))
        rotations = Rotation.from_quat(rotation.reshape(-1, 4)).as_matrix()
        expected[..., :3, :3] = rotations.reshape(3, count, 3, 3) * scale[..., None, :]
        expected[..., :3, 3], expected[..., 3, 3] = translation, 1.0
        nodes = [{} for _ in range(count)]
        for index in (5, count // 2):  # `matrix` nodes: their T/R/S rows are not used
            matrix = np.eye(4)
            matrix[:3, :3] = rng.normal(size=(3, 3))
            matrix[:3, 3] = rng.normal(size=3)
            nodes[index]["matrix"] = matrix.T.ravel().tolist()
            expected[:, index] = matrix
        for level in depth_levels(parents)[1:]:
            expected[:, level] = expected[:, parents[level]] @ expected[:, level]
        doc = {"asset": {"version": "2.0"}, "nodes": nodes}
        asset = Asset(Path("deep.gltf"), doc, [], Path("."))
        np.testing.assert_allclose(pose.world_matrices(asset, local, parents), expected,
                                   rtol=0, atol=1e-9)  # fmt: skip
        rest = LocalTransforms(translation[:1], rotation[:1], scale[:1])
        np.testing.assert_allclose(pose.world_matrices(asset, rest, parents), expected[:1],
                                   rtol=0, atol=1e-9)  # fmt: skip


@pytest.mark.parametrize("name", ["chain.glb", "multi.glb", "rigid.gltf"])
def test_probe_positions_without_the_stacked_blend(synthetic: Path, name: str, monkeypatch):
    """A skin of tens of thousands of joints makes the stacked blend of the static probes
    (points × 4 per bone) too large to allocate (149 GiB on a fuzzed file): past
    LAYOUT_BYTES the probes are skinned mesh by mesh, the same positions to float32."""
    import time

    from gltf_framecull.anim.pose import pose
    from gltf_framecull.gltf.document import read_asset
    from gltf_framecull.measure import probes as probe_module
    from gltf_framecull.options import Options
    from gltf_framecull.pipeline import steps

    asset = read_asset(synthetic / name)
    run = steps.Run(asset, Options(), {}, "", time.perf_counter())
    steps.prepare(run)
    found = run.geometry.probes
    animation = asset.gltf["animations"][0]
    world = pose(asset, animation, np.linspace(0, 1, 7), run.geometry.parents)
    found._layout = None
    stacked = probe_module.probe_positions(found, world, {})
    monkeypatch.setattr(probe_module, "LAYOUT_BYTES", 0)
    found._layout = None
    by_mesh = probe_module.probe_positions(found, world, {})
    assert found._layout == () and stacked.shape == by_mesh.shape and stacked.shape[1] > 0
    size = float(np.ptp(stacked.reshape(-1, 3), axis=0).max())
    np.testing.assert_allclose(by_mesh, stacked, rtol=0, atol=1e-5 * size)
