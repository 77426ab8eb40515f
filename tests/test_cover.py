"""The points that stand for every vertex (measure/cover.py): hull points bound the error of
every vertex a joint influences, and virtual points are left only to bare nodes."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from reference import Reference, load_document, vertex_error
from strict_cases import glb_parts

from gltf_framecull import cull
from gltf_framecull.gltf.scene import input_counts
from gltf_framecull.measure.cover import (
    below_mask,
    distinct_morphing,
    hull_indices,
    joint_hull_sets,
    reach_below,
)
from gltf_framecull.measure.probes import MeshPoints, Probes, mesh_positions


def test_the_hull_of_a_cube_with_points_inside_is_its_corners() -> None:
    corners = np.array(list(itertools.product([-1.0, 1.0], repeat=3)))
    inside = np.random.default_rng(0).uniform(-0.9, 0.9, size=(200, 3))
    points = np.concatenate([inside, corners])
    assert sorted(hull_indices(points).tolist()) == list(range(200, 208))


def test_flat_and_straight_point_sets_keep_their_extremes() -> None:
    grid = np.array([[x, y, 0.5] for x in range(5) for y in range(4)], dtype=float)
    kept = {tuple(grid[i]) for i in hull_indices(grid)}
    assert {(0.0, 0.0, 0.5), (4.0, 0.0, 0.5), (0.0, 3.0, 0.5), (4.0, 3.0, 0.5)} <= kept
    assert all(x in (0.0, 4.0) or y in (0.0, 3.0) for x, y, _ in kept)  # on the border only
    line = np.outer(np.linspace(-2.0, 3.0, 11), [1.0, 2.0, -1.0])
    assert sorted(hull_indices(line).tolist()) == [0, 10]


def _affine(rng: np.random.Generator, size: float) -> np.ndarray:
    matrix = np.eye(4)
    matrix[:3, :4] = rng.normal(0.0, size, size=(3, 4))
    return matrix


def test_hull_points_bound_every_blended_vertex() -> None:
    """|Σ_k w_k D_k v| ≤ max over joint k's hull points h of S_k |D_k h|, for random affine
    displacement maps D_k and random influences; equal for a vertex one joint holds alone
    at a hull vertex."""
    rng = np.random.default_rng(1)
    vertices, joints_per_vertex, joint_count = 400, 3, 6
    positions = rng.normal(size=(vertices, 3)) * [1.0, 2.0, 0.5]
    joints = np.stack([rng.choice(joint_count, 3, replace=False) for _ in range(vertices)])
    weights = rng.dirichlet(np.ones(joints_per_vertex), size=vertices)
    weights[:50, 1:] = 0.0  # some vertices held by one joint alone
    weights[:50, 0] = 1.0
    sets = joint_hull_sets(joints, weights, positions, joint_count)
    for _ in range(20):
        maps = np.stack([_affine(rng, 0.01) for _ in range(joint_count)])
        homogeneous = np.c_[positions, np.ones(vertices)]
        moved = np.einsum("vk,vkij,vj->vi", weights, maps[joints], homogeneous)[:, :3]
        exact = np.linalg.norm(moved, axis=1).max()
        bound = max(
            s * np.linalg.norm((maps[k] @ np.c_[h, np.ones(len(h))].T)[:3], axis=0).max()
            for k, h, s in sets
        )
        assert exact <= bound * (1 + 1e-12)
    alone = [np.linalg.norm((maps[joints[v, 0]] @ np.r_[positions[v], 1.0])[:3]) for v in range(50)]
    assert max(alone) <= bound * (1 + 1e-12)


def test_morphing_vertices_that_move_alike_are_measured_once() -> None:
    """Two morphing primitives of one skinned node become one point set holding each
    distinct (position, morph offsets, influences) row once; copies that differ in any of
    them stay. Posed with random joint matrices and morph weights, the set of posed points
    is the set of every original vertex's posed point (so the largest error is the same)."""
    rng = np.random.default_rng(3)
    base = rng.normal(size=(30, 3))
    deltas = rng.normal(size=(2, 30, 3))
    joints = rng.integers(0, 4, size=(30, 2))
    weights = rng.dirichlet([1.0, 1.0], size=30)
    copies = np.r_[np.arange(30), np.arange(10)]  # 10 seam copies of the first 10 vertices
    first = MeshPoints(5, 0, 0, base[copies], deltas[:, copies], 0, joints[copies], weights[copies])
    other_deltas = deltas[:, :12].copy()
    other_deltas[1, 11] += 0.5  # vertex 11 again, but another morph offset: kept
    other_weights = weights[:12].copy()
    other_weights[10] = [0.25, 0.75]  # vertex 10 again, with other weights: kept
    second = MeshPoints(5, 0, 1, base[:12], other_deltas, 0, joints[:12], other_weights)

    (merged,) = distinct_morphing([first, second])

    def rows(m: MeshPoints) -> set[tuple]:
        flat = np.swapaxes(m.morph_deltas, 0, 1).reshape(len(m.positions), -1)
        return set(map(tuple, np.concatenate([m.positions, flat, m.joints, m.weights], axis=1)))

    assert rows(merged) == rows(first) | rows(second)
    assert len(merged.positions) == len(rows(merged)) == 32  # 40 + 12 vertices, 32 distinct
    probes = Probes([merged], inverse_binds={0: np.tile(np.eye(4), (4, 1, 1))},
                    skin_joints={0: np.arange(4)}, animated_weights=frozenset({5}))  # fmt: skip
    world = np.tile(np.eye(4), (3, 6, 1, 1))
    world[:, :4, :3, :] += rng.normal(0.0, 0.3, size=(3, 4, 3, 4))
    morph = {5: rng.uniform(0.0, 1.0, size=(3, 2))}
    posed = mesh_positions(probes, merged, world, morph)
    every = np.concatenate([mesh_positions(probes, m, world, morph) for m in (first, second)], 1)
    for t in range(3):
        assert {tuple(p) for p in np.round(posed[t], 12)} == {
            tuple(p) for p in np.round(every[t], 12)
        }


def test_reach_and_what_hangs_below() -> None:
    """A chain 0 → 1 → 2 with node 3 under 0: reach is the farthest descendant's distance
    (along the chain, summed), and `below_mask` marks every ancestor of a marked node."""
    parents = np.array([-1, 0, 1, 0])
    rest = np.tile(np.eye(4), (4, 1, 1))
    rest[:, :3, 3] = [[0, 0, 0], [0, 1, 0], [0, 3, 0], [2, 0, 0]]
    assert reach_below(parents, rest).tolist() == [3.0, 2.0, 0.0, 0.0]
    marked = np.array([False, False, True, False])
    assert below_mask(parents, marked).tolist() == [True, True, True, False]


def _vertex_total(path: Path) -> int:
    """Vertices of every mesh node, from the document alone (an independent count)."""
    doc, _ = load_document(path)
    meshes = [n["mesh"] for n in doc["nodes"] if "mesh" in n]
    return sum(
        doc["accessors"][p["attributes"]["POSITION"]]["count"]
        for m in meshes
        for p in doc["meshes"][m]["primitives"]
    )


@pytest.mark.parametrize("name", ["chain.glb", "multi.glb", "textured.glb"])
def test_the_report_counts_every_vertex_and_no_stride(
    synthetic: Path, tmp_path: Path, name: str
) -> None:
    report = cull(synthetic / name, tmp_path / name)
    assert report.probe_stride == 1
    assert report.vertices_covered == _vertex_total(synthetic / name)
    assert report.virtual_points == 0  # every joint weighs vertices: nothing is bare


def test_a_bare_end_bone_gets_virtual_points_at_its_origin(synthetic: Path, tmp_path: Path) -> None:
    """A joint that weighs no vertex, with nothing below it, is measured by its origin:
    a new leaf under chain.glb's last joint, animated, adds 4 points (all at the origin)."""
    doc, binary = load_document(synthetic / "chain.glb")
    end = len(doc["nodes"])
    tip = next(i for i, n in enumerate(doc["nodes"]) if n.get("name") == "J4")
    doc["nodes"].append({"name": "J4_end", "translation": [0.0, 0.25, 0.0]})
    doc["nodes"][tip].setdefault("children", []).append(end)
    animation = doc["animations"][0]
    rotation = next(c for c in animation["channels"] if c["target"]["path"] == "rotation")
    animation["channels"].append(
        {"sampler": rotation["sampler"], "target": {"node": end, "path": "rotation"}}
    )
    path = tmp_path / "end.gltf"
    (tmp_path / "end.bin").write_bytes(binary)
    doc["buffers"][0]["uri"] = "end.bin"
    path.write_text(json.dumps(doc))
    report = cull(path, tmp_path / "out.glb")
    assert report.virtual_points == 4


def _zero_tangent_spline(synthetic: Path, tmp_path: Path, step: int = 6) -> Path:
    """chain.glb with its Wave animation alone, every `step`-th key kept and written as
    CUBICSPLINE with all tangents zero (as some exporters write): between keys each curve
    is a smoothstep, equal to the straight line at its keys and midpoints only."""
    reference = Reference(synthetic / "chain.glb")
    doc, binary = load_document(synthetic / "chain.glb")
    wave = next(a for a in doc["animations"] if a["name"] == "Wave")
    data = bytearray(binary)

    def append(values: np.ndarray, kind: str) -> int:
        offset = len(data)
        data.extend(values.astype("<f4").tobytes())
        doc["bufferViews"].append({"buffer": 0, "byteOffset": offset, "byteLength": values.nbytes})
        accessor = {
            "bufferView": len(doc["bufferViews"]) - 1,
            "componentType": 5126,
            "count": values.shape[0],
            "type": kind,
        }
        if kind == "SCALAR":
            accessor |= {"min": [float(values.min())], "max": [float(values.max())]}
        doc["accessors"].append(accessor)
        return len(doc["accessors"]) - 1

    for sampler in wave["samplers"]:
        times = reference.accessor(sampler["input"])[::step, 0].astype(np.float32)
        values = reference.accessor(sampler["output"])[::step].astype(np.float32)
        packed = np.stack([np.zeros_like(values), values, np.zeros_like(values)], axis=1)
        sampler["input"] = append(times, "SCALAR")
        kind = {3: "VEC3", 4: "VEC4"}[values.shape[1]]
        sampler["output"] = append(packed.reshape(-1, values.shape[1]), kind)
        sampler["interpolation"] = "CUBICSPLINE"
    doc["animations"] = [wave]
    doc["buffers"][0] = {"byteLength": len(data), "uri": "spline.bin"}
    (tmp_path / "spline.bin").write_bytes(bytes(data))
    path = tmp_path / "spline.gltf"
    path.write_text(json.dumps(doc))
    return path


def test_a_zero_tangent_spline_is_checked_between_its_keys(synthetic: Path, tmp_path: Path) -> None:
    """Measured at keys and midpoints only, LINEAR keys look exact for a zero-tangent spline
    (its smoothstep meets the chord there) while between them it is far off. The bound must
    hold on every vertex 32 times per key interval, up to the 2.6% a smoothstep's peak lies
    above its 8 measured times per interval (3u² − 2u³ − u peaks at 0.0962, u = 0.25 gives
    0.0938)."""
    source = _zero_tangent_spline(synthetic, tmp_path)
    report = cull(source, tmp_path / "out.glb")
    assert report.max_vertex_error <= report.error_bound
    strict = vertex_error(source, tmp_path / "out.glb", 0, per_interval=32)
    assert strict <= report.error_bound * 1.026
    assert report.max_vertex_error >= strict / 1.026
    measured = vertex_error(source, tmp_path / "out.glb", 0)  # the documented times
    assert report.max_vertex_error == pytest.approx(measured, rel=1e-6, abs=1e-12)



def test_input_counts_are_the_samplers_key_counts(synthetic) -> None:
    """multi.glb (fixtures/README.md): Sync's four samplers share one input of 61 keys;
    MixedRates has inputs of 61, 49 and 5 keys. What is not a count counts 0."""
    doc, _ = glb_parts(synthetic / "multi.glb")
    assert input_counts(doc, 0) == [61] * 4
    assert sorted(input_counts(doc, 1)) == [5, 49, 49, 61, 61]
    doc["animations"][1]["samplers"] = [{"input": "x"}, 7, {"input": 10**9}]
    assert input_counts(doc, 1) == [0, 0, 0]
