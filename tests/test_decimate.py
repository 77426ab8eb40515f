"""Mesh decimation (gltf_framecull/mesh/) on the real assets and a textured synthetic
fixture: triangle counts, every attribute, skin weights and joints, the animation (unchanged),
the skinned surface at an animated frame, the validator and three.js (the options and the
primitives left as they were: test_decimate_options.py; the surface: test_decimate_surface.py).

Every decimated file here is culled with `keep=0.5` (the paper's fastest mode) and
`decimate=0.5`, next to the same culling without decimation. Independent means: the files are
read back with tests/reference.py's decoder, posed with its forward kinematics and our own
linear blend skinning written here, and surfaces are compared with trimesh's exact closest
points, not with the package's measure.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from conftest import REAL_ASSETS, ROOT, error_codes, real_asset, three_meshes, validate
from decimated import KEEP, RATIO, Run, counted_triangles, primitives, triangles_of
from reference import Reference
from scipy.spatial import cKDTree
from surfaces import two_sided

from gltf_framecull import cull
from gltf_framecull.gltf.accessors import NORMALIZED_DIVISOR, UNSIGNED_INT, UNSIGNED_SHORT
from gltf_framecull.mesh.decimate import MIN_TRIANGLES
from gltf_framecull.mesh.primitive_io import Stored, _weights, new_primitive
from gltf_framecull.mesh.unweld import Unwelded

_spec = importlib.util.spec_from_file_location("generate", ROOT / "fixtures" / "generate.py")
generate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(generate)

TOLERANCE = 0.10  # the issue: the triangles halved ± 10%
ON_ITS_OWN = 200  # a primitive with at least this many triangles must meet the tolerance alone
TEXTURED = pytest.param("textured.glb", id="textured.glb")
SOURCES = [*REAL_ASSETS, TEXTURED]
FOLLOW_FACTOR, FOLLOW_REL = 2.0, 0.04  # the skinned surface at an animated frame (see test)
# three.js on the decimated files: the textured vase, two characters, and RiggedSimple (halved
# through the unit cube). Not SimpleSkin: its rotation keys are stored to 3 decimals, so not
# unit (0.707, 0.707); three.js uses them as they are, the reference normalizes them, and its
# skinned vertices differ by up to 4.5e-4 units (it is 2 tall), with or without decimation.
THREE_FILES = ["textured.glb", "CesiumMan.glb", "Fox.glb", "RiggedSimple.glb"]
THREE_TOLERANCE_REL = 1e-5  # three.js's skinning against ours, of the primitive's diagonal




# --------------------------------------------------------------------------------------------
# counts, attributes, skin


@pytest.mark.parametrize("source", SOURCES)
def test_triangles_are_halved(source, decimated) -> None:
    run = decimated(source)
    before, after = counted_triangles(run.source), counted_triangles(run.output)
    assert (run.report.triangles_before, run.report.triangles_after) == (before, after)
    reports = run.report.primitives
    assert sum(r.triangles_after for r in reports) == after
    assert abs(after / before - RATIO) <= TOLERANCE, (before, after)
    for r in reports:
        if r.triangles_before >= ON_ITS_OWN:
            assert r.status == "decimated", r
            assert abs(r.triangles_after / r.triangles_before - RATIO) <= TOLERANCE, r
        if r.triangles_before < MIN_TRIANGLES:
            assert r.status == "unchanged" and r.triangles_after == r.triangles_before


@pytest.mark.parametrize("source", SOURCES)
def test_every_attribute_is_kept(source, decimated) -> None:
    run = decimated(source)
    before, after = Reference(run.source), Reference(run.output)
    for (m, p, old), (_, _, new) in zip(primitives(before), primitives(after), strict=True):
        report = next(r for r in run.report.primitives if (r.mesh, r.primitive) == (m, p))
        if report.status != "decimated":
            continue
        names = vars(old.attributes).keys()
        assert vars(new.attributes).keys() == names
        count = after.gltf.accessors[new.attributes.POSITION].count
        assert count == report.vertices_after
        for name in names:
            a = before.gltf.accessors[getattr(old.attributes, name)]
            b = after.gltf.accessors[getattr(new.attributes, name)]
            assert (b.type, b.componentType, bool(b.normalized)) == (
                a.type,
                a.componentType,
                bool(a.normalized),
            ), name
            assert b.count == count, name
            assert np.isfinite(after.accessor(getattr(new.attributes, name))).all(), name
        assert len(new.targets or []) == len(old.targets or [])
        for t_old, t_new in zip(old.targets or [], new.targets or [], strict=True):
            assert vars(t_new).keys() == vars(t_old).keys()
            assert all(after.gltf.accessors[i].count == count for i in vars(t_new).values())
        indices = after.gltf.accessors[new.indices]
        flat = triangles_of(after, new).ravel()
        assert indices.componentType == (UNSIGNED_SHORT if count < 0xFFFF else UNSIGNED_INT)
        assert flat.max() < count and np.unique(flat).size == count  # no unused vertex
        position = after.gltf.accessors[new.attributes.POSITION]
        values = after.accessor(new.attributes.POSITION)
        np.testing.assert_array_equal(position.min, values.min(axis=0).astype(np.float32))
        np.testing.assert_array_equal(position.max, values.max(axis=0).astype(np.float32))
        if "NORMAL" in names:
            normals = after.accessor(new.attributes.NORMAL)
            np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-3)
        if "TANGENT" in names:
            tangents = after.accessor(new.attributes.TANGENT)
            assert set(np.unique(tangents[:, 3])) <= {-1.0, 1.0}


@pytest.mark.parametrize("source", SOURCES)
def test_skin_weights_sum_to_one_and_joints_exist(source, decimated) -> None:
    run = decimated(source)
    after = Reference(run.output)
    checked = 0
    for node in after.gltf.nodes or []:
        if node.skin is None or node.mesh is None:
            continue
        joints_in_skin = len(after.gltf.skins[node.skin].joints)
        for primitive in after.gltf.meshes[node.mesh].primitives:
            attributes, n = primitive.attributes, 0
            total = 0.0
            while getattr(attributes, f"WEIGHTS_{n}", None) is not None:
                accessor = after.gltf.accessors[getattr(attributes, f"WEIGHTS_{n}")]
                weights = after.accessor(getattr(attributes, f"WEIGHTS_{n}"))
                joints = after.accessor(getattr(attributes, f"JOINTS_{n}")).astype(int)
                assert joints.min() >= 0 and joints.max() < joints_in_skin
                total = total + weights
                single = getattr(attributes, "WEIGHTS_1", None) is None
                if accessor.normalized and single:  # stored integers: sum exactly the maximum
                    divisor = NORMALIZED_DIVISOR[accessor.componentType]
                    assert np.all(np.round(weights * divisor).sum(axis=1) == divisor)
                n += 1
                checked += 1
            if n:
                np.testing.assert_allclose(np.sum(total, axis=1), 1.0, atol=2e-6)
    skinned = any(n.skin is not None for n in Reference(run.source).gltf.nodes or [])
    assert checked or not skinned


def test_weights_are_renormalized_in_their_component_type() -> None:
    raw = np.array([[200, 40, 10, 0], [100, 100, 0, 0], [0, 0, 0, 0]], np.uint8)
    stored = Stored({"componentType": 5121, "normalized": True}, raw, raw / 255.0)
    (encoded,) = _weights([stored], np.array([0, 1, 2]))
    assert encoded.dtype == np.uint8
    assert encoded[:2].astype(int).sum(axis=1).tolist() == [255, 255]  # largest remainder
    assert encoded[1].tolist() == [128, 127, 0, 0] or encoded[1].tolist() == [127, 128, 0, 0]
    assert encoded[2].tolist() == [0, 0, 0, 0]  # nothing to normalize
    floats = Stored({"componentType": 5126}, raw / 300.0, raw / 300.0)
    (encoded,) = _weights([floats], np.array([0, 1]))
    assert encoded.dtype == np.float32
    np.testing.assert_allclose(encoded.sum(axis=1), 1.0, atol=1e-7)
    np.testing.assert_allclose(encoded[0], [200 / 250, 40 / 250, 10 / 250, 0], atol=1e-7)


def test_indices_take_the_smallest_type_from_unsigned_short() -> None:
    position = Stored({"componentType": 5126}, np.zeros((1, 3), np.float32), np.zeros((1, 3)))
    for top, expected in ((65534, UNSIGNED_SHORT), (65535, UNSIGNED_INT)):
        result = Unwelded(
            np.array([[0, 1, top]]),
            np.zeros((top + 1, 3)),
            np.zeros(top + 1, int),
            np.zeros(top + 1, int),
        )
        new = new_primitive({"POSITION": position}, [], result)
        assert new.indices.component_type == expected
        assert new.indices.values.max() == top


# --------------------------------------------------------------------------------------------
# the animation and the skinned surface


@pytest.mark.parametrize("name", THREE_FILES)
def test_animation_is_the_same_as_without_decimation(name, decimated, tmp_path) -> None:
    """The same culling without decimation writes the same animation, and measures the same
    errors (metrics.vertex_error poses the original's geometry on both sides)."""
    run = decimated(name if name == "textured.glb" else real_asset(name))
    plain = tmp_path / "plain.glb"
    plain_report = cull(run.source, plain, keep=KEEP)
    for a, b in zip(run.report.animations, plain_report.animations, strict=True):
        assert (a.status, a.frames_after, a.keys_after) == (b.status, b.frames_after, b.keys_after)
        assert a.max_vertex_error == b.max_vertex_error  # measured on the original geometry
        assert a.max_joint_error == b.max_joint_error
    ref_a, ref_b = Reference(run.output), Reference(plain)
    for index, report in enumerate(run.report.animations):
        if report.status != "culled":
            continue
        times = ref_b.frame_times(index)
        times = np.sort(np.concatenate([times, 0.5 * (times[1:] + times[:-1])]))[:200]
        pa, pb = ref_a.world_positions(index, times), ref_b.world_positions(index, times)
        for node in pa:
            np.testing.assert_array_equal(pa[node], pb[node])
        break  # the first culled animation: every channel decoded and posed


def posed(
    path: Path, animation: int, time: float, played: Path | None = None
) -> dict[tuple[int, int, int], tuple]:
    """Every primitive of every mesh node of `path` at `time` of `animation` of `played`
    (default: `path`; a file with the same nodes):
    {(node, mesh, primitive): (world positions [V, 3], triangles [T, 3], skinned)}.
    Morph targets first (animated or default weights), then linear blend skinning with the
    weights normalized to sum 1, as three.js's GLTFLoader does, or the node's matrix."""
    ref = Reference(path)
    player = Reference(played or path)
    nodes = ref.gltf.nodes or []
    times = np.array([time])
    world: dict[int, np.ndarray] = {}
    player.world_positions(animation, times, world)
    morph = {
        ch.target.node: player.sample(animation, ch.sampler, "weights", times)[0]
        for ch in player.gltf.animations[animation].channels
        if ch.target.path == "weights"
    }
    found = {}
    for index, node in enumerate(nodes):
        if node.mesh is None:
            continue
        mesh = ref.gltf.meshes[node.mesh]
        for p, primitive in enumerate(mesh.primitives):
            if (primitive.mode or 4) != 4:
                continue
            attributes = primitive.attributes
            vertices = ref.accessor(attributes.POSITION).copy()
            weights = morph.get(index, node.weights or mesh.weights)
            for m, target in enumerate(primitive.targets or []):
                if weights is not None and target.POSITION is not None:
                    vertices += weights[m] * ref.accessor(target.POSITION)
            homogeneous = np.concatenate([vertices, np.ones((vertices.shape[0], 1))], axis=1)
            if node.skin is None:
                moved = (homogeneous @ world[index][0].T)[:, :3]
            else:
                skin = ref.gltf.skins[node.skin]
                ibm = ref.accessor(skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
                joint_matrices = np.stack([world[j][0] for j in skin.joints]) @ ibm
                sets = []
                n = 0
                while getattr(attributes, f"JOINTS_{n}", None) is not None:
                    joints = ref.accessor(getattr(attributes, f"JOINTS_{n}")).astype(int)
                    sets.append((joints, ref.accessor(getattr(attributes, f"WEIGHTS_{n}"))))
                    n += 1
                joints = np.concatenate([j for j, _ in sets], axis=1)
                blend = np.concatenate([w for _, w in sets], axis=1)
                blend /= blend.sum(axis=1, keepdims=True)
                moved = np.einsum("vk,vkij,vj->vi", blend, joint_matrices[joints], homogeneous)[
                    :, :3
                ]
            found[(index, node.mesh, p)] = (
                moved,
                triangles_of(ref, primitive),
                node.skin is not None,
            )
    return found


def animated_time(run: Run) -> tuple[int, float] | None:
    """The first culled animation and a time between two of its frames, halfway through."""
    ref = Reference(run.source)
    for index, report in enumerate(run.report.animations):
        if report.status == "culled":
            frames = ref.frame_times(index)
            middle = frames.size // 2
            return index, float(0.5 * (frames[middle] + frames[min(middle + 1, frames.size - 1)]))
    return None


def influences(path: Path) -> dict[tuple[int, int], np.ndarray]:
    """Dense skin weights [V, joints of the skin], normalized to sum 1, of every skinned
    primitive: {(mesh, primitive): weights}."""
    ref = Reference(path)
    found = {}
    for node in ref.gltf.nodes or []:
        if node.skin is None or node.mesh is None:
            continue
        width = len(ref.gltf.skins[node.skin].joints)
        for p, primitive in enumerate(ref.gltf.meshes[node.mesh].primitives):
            attributes, n = primitive.attributes, 0
            count = ref.gltf.accessors[attributes.POSITION].count
            dense = np.zeros((count, width))
            while getattr(attributes, f"JOINTS_{n}", None) is not None:
                joints = ref.accessor(getattr(attributes, f"JOINTS_{n}")).astype(int)
                weights = ref.accessor(getattr(attributes, f"WEIGHTS_{n}"))
                for k in range(joints.shape[1]):
                    np.add.at(dense, (np.arange(count), joints[:, k]), weights[:, k])
                n += 1
            found[(node.mesh, p)] = dense / dense.sum(axis=1, keepdims=True)
    return found


@pytest.mark.parametrize("source", SOURCES)
def test_skinned_vertices_follow_the_skeleton(source, decimated) -> None:
    """Every decimated vertex carries the skin influences of an original vertex (to one unit
    of 8-bit storage), and posed at an animated time (the output's animation for both), the
    decimated skinned surface stays on the original one: the sampled two-sided distance,
    relative to the posed primitive's diagonal, is at most FOLLOW_FACTOR times the largest
    deviation the tool reported for that primitive (at rest, or in the most bent frames it
    measured), or FOLLOW_REL, whichever is larger."""
    run = decimated(source)
    reports = {(r.mesh, r.primitive): r for r in run.report.primitives}
    originals, results = influences(run.source), influences(run.output)
    for key, weights in results.items():
        if reports[key].status != "decimated":
            continue
        gap, _ = cKDTree(originals[key]).query(weights, p=np.inf)
        assert gap.max() <= 1 / 255 + 1e-6, (key, gap.max())
    when = animated_time(run)
    if when is None:
        pytest.skip("no culled animation")
    before = posed(run.source, *when, played=run.output)
    after = posed(run.output, *when)
    for key, original in before.items():
        report = reports[key[1:]]
        if report.status != "decimated" or not original[2]:
            continue
        diagonal = float(np.linalg.norm(np.ptp(original[0], axis=0)))  # posed, world units
        moved = two_sided(original, after[key]) / diagonal
        reported = max(report.deviation_rel, report.posed_deviation_rel or 0.0)
        assert moved <= max(FOLLOW_FACTOR * reported, FOLLOW_REL), (key, moved, reported)


# --------------------------------------------------------------------------------------------
# validator, three.js


def test_outputs_have_no_validator_error(decimated) -> None:
    sources = [p.values[0] for p in SOURCES if p.values[0] is not None]
    runs = [decimated(s) for s in sources]
    reports = validate(*[r.source for r in runs], *[r.output for r in runs])
    for run, before, after in zip(runs, reports[: len(runs)], reports[len(runs) :], strict=True):
        if before["errors"] == 0:
            assert after["errors"] == 0, (run.source.name, after["messages"][:5])
        for code, count in error_codes(after).items():
            assert count <= error_codes(before).get(code, 0), (run.source.name, code, count)


@pytest.mark.parametrize("name", THREE_FILES)
def test_threejs_reads_the_decimated_file(name, decimated) -> None:
    """three.js loads the decimated file: the triangles we wrote, skinned meshes with their
    skin attributes, and, posed by the animation, the vertices where our skinning puts them."""
    source = name if name == "textured.glb" else real_asset(name)
    run = decimated(source)
    animation, time = animated_time(run)
    ours = posed(run.output, animation, time)
    meshes = three_meshes(run.output, animation, time)
    reports = {(r.mesh, r.primitive): r for r in run.report.primitives}
    assert sum(m["triangles"] for m in meshes) == run.report.triangles_after
    for mesh in meshes:
        report = reports[(mesh["mesh"], mesh["primitive"])]
        assert mesh["triangles"] == report.triangles_after
        assert mesh["vertices"] == report.vertices_after
        key = next(k for k in ours if k[1:] == (mesh["mesh"], mesh["primitive"]))
        positions, _, skinned = ours[key]
        assert mesh["skinned"] == skinned
        if skinned:
            assert {"skinIndex", "skinWeight"} <= mesh["attributes"].keys()
        diagonal = float(np.linalg.norm(np.ptp(positions, axis=0)))
        np.testing.assert_allclose(mesh["posed"], positions, atol=THREE_TOLERANCE_REL * diagonal)
