"""The mesh simplifier's own tries (gltf_framecull/mesh/collapse.py, simplify.py), on meshes
built here with known answers: sliver triangles, free borders sliding along themselves, a
skinned tube that keeps its bend, moved vertices taking the attributes of their place, a
texture seam cut into its chart, and a flat-shaded sphere simplified to a few triangles."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import trimesh
from surfaces import two_sided

from gltf_framecull.mesh.collapse import (
    AGGRESSIVENESS,
    REACHED_REL,
    Attempt,
    _collapse,
    border_walls,
    collapse,
)
from gltf_framecull.mesh.primitive_io import Stored, new_primitive
from gltf_framecull.mesh.simplify import simplify_primitive
from gltf_framecull.mesh.weld import group_firsts, weld


def strip(columns: int, rows: int, width: float, height: float) -> tuple[np.ndarray, np.ndarray]:
    """A flat grid in z = 0: (columns + 1) × (rows + 1) vertices over width × height, two
    triangles per cell (SimpleSkin's layout when columns = 1)."""
    x, y = np.meshgrid(np.linspace(0, width, columns + 1), np.linspace(0, height, rows + 1))
    positions = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    corner = (np.arange(rows)[:, None] * (columns + 1) + np.arange(columns)).ravel()
    up = corner + columns + 1
    triangles = np.concatenate(
        [np.stack([corner, corner + 1, up + 1], 1), np.stack([corner, up + 1, up], 1)]
    )
    return positions, triangles


def welded_as_is(positions: np.ndarray, triangles: np.ndarray):
    count = positions.shape[0]
    return weld(positions, triangles, np.arange(count)[:, None], np.zeros((count, 1), np.uint8))


def area(positions: np.ndarray, triangles: np.ndarray) -> float:
    a, b, c = (positions[triangles[:, k]] for k in range(3))
    return float(np.linalg.norm(np.cross(b - a, c - a), axis=1).sum() / 2)


def test_a_free_border_slides_along_itself() -> None:
    """SimpleSkin's strip (1 × 4 cells, every vertex on the border): locked, nothing can
    collapse; as the only primitive of its mesh its border may slide along itself. Halved,
    it is still exactly the 1 × 2 rectangle: the same area, every vertex on its outline,
    the four corners where they were."""
    positions, triangles = strip(1, 4, 1.0, 2.0)
    welded = welded_as_is(positions, triangles)
    locked = collapse(welded, 4)
    assert locked.triangles.shape[0] == 8
    free = collapse(welded, 4, free_border=True)
    assert free.triangles.shape[0] == 4
    kept = free.positions[np.unique(free.triangles)]
    assert area(free.positions, free.triangles) == pytest.approx(2.0, abs=1e-9)
    on_outline = np.isclose(kept[:, 0], 0) | np.isclose(kept[:, 0], 1)
    assert on_outline.all() and np.allclose(kept[:, 2], 0.0)
    assert (kept[:, 1] >= -1e-9).all() and (kept[:, 1] <= 2 + 1e-9).all()
    for corner in ([0, 0, 0], [1, 0, 0], [0, 2, 0], [1, 2, 0]):
        assert np.linalg.norm(kept - corner, axis=1).min() < 1e-9
    tops, walls = border_walls(positions, triangles)
    assert tops.shape == (10, 3) and walls.shape == (2 * 10, 3)  # 10 border edges, 10 ends
    assert set(np.unique(walls)) >= set(range(10, 20))


def sliver_cylinder(sections: int = 32, half_length: float = 4.575) -> tuple:
    """RiggedSimple's cylinder: radius 1, three rings of `sections` vertices over 9.15 units
    (side triangles 4.6 long and 0.2 wide, 2.5° angles), each cap a fan from its first vertex."""
    angle = 2 * np.pi * np.arange(sections) / sections
    ring = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    positions = np.concatenate(
        [np.column_stack([ring, np.full(sections, z)]) for z in (-half_length, 0, half_length)]
    )
    i = np.arange(sections)
    j = (i + 1) % sections
    sides = []
    for r in range(2):
        a, b, c, d = (
            r * sections + i,
            r * sections + j,
            (r + 1) * sections + j,
            (r + 1) * sections + i,
        )
        sides += [np.stack([a, b, c], 1), np.stack([a, c, d], 1)]
    fan = np.arange(1, sections - 1)
    caps = [np.stack([np.zeros_like(fan), fan + 1, fan], 1)]
    caps.append(np.stack([np.zeros_like(fan), fan, fan + 1], 1) + 2 * sections)
    return positions, np.concatenate(sides + caps)


def test_sliver_triangles_collapse_in_the_unit_cube() -> None:
    """fast-simplification refuses every collapse on RiggedSimple's cylinder as it is (each
    would leave an angle under 2.6°); in its bounding box's unit cube the cylinder halves,
    and the result, back in scene units, stays close to the cylinder."""
    positions, triangles = sliver_cylinder()
    welded = welded_as_is(positions, triangles)
    target = triangles.shape[0] // 2
    for aggressiveness in AGGRESSIVENESS:
        as_is = _collapse(welded, target, Attempt(aggressiveness, np.ones(3), False))
        assert as_is.triangles.shape[0] == triangles.shape[0]
    halved = collapse(welded, target)
    assert halved.triangles.shape[0] <= target + REACHED_REL * triangles.shape[0]
    diagonal = float(np.linalg.norm(np.ptp(positions, axis=0)))
    moved = two_sided((positions, triangles), (halved.positions, halved.triangles))
    assert moved / diagonal < 0.01


def test_a_skinned_tube_keeps_its_bend() -> None:
    """A straight tube is flat along its length at rest, so collapses chosen there remove
    rings anywhere, the elbow's too; bent 90° by its second joint, it then folds wrong. The
    collapse chosen in the bent pose keeps the elbow: measured independently (our own linear
    blend skinning, trimesh's closest points), the bent result is far closer to the bent
    original, and what the tool reports for it is what is measured."""
    sections, rings, radius = 16, 21, 0.2
    angle = 2 * np.pi * np.arange(sections) / sections
    y = np.linspace(0.0, 2.0, rings)
    positions = np.stack(
        [
            np.tile(radius * np.cos(angle), rings),
            np.repeat(y, sections),
            np.tile(radius * np.sin(angle), rings),
        ],
        axis=1,
    )
    i, j = np.arange(sections), (np.arange(sections) + 1) % sections
    triangles = np.concatenate(
        [
            np.stack([r * sections + i, (r + 1) * sections + j, r * sections + j], 1)
            for r in range(rings - 1)
        ]
        + [
            np.stack([r * sections + i, (r + 1) * sections + i, (r + 1) * sections + j], 1)
            for r in range(rings - 1)
        ]
    )
    second = np.clip((positions[:, 1] - 0.9) / 0.2, 0.0, 1.0)  # weight of the second joint
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90° about z
    pivot = np.array([0.0, 1.0, 0.0])
    bent = np.concatenate([turn, (pivot - turn @ pivot)[:, None]], axis=1)  # about the pivot
    still = np.eye(4)[:3]
    blends = (1 - second)[:, None, None] * still + second[:, None, None] * bent  # [V, 3, 4]

    def skinned(points: np.ndarray, rows: np.ndarray) -> np.ndarray:
        m = blends[rows]
        return np.einsum("vij,vj->vi", m[..., :3], points) + m[..., 3]

    count = positions.shape[0]
    keys = (np.arange(count)[:, None], np.zeros((count, 1), np.uint8), np.zeros((count, 1)))

    def simplified(poses):
        return simplify_primitive(positions, triangles, *keys, 0.5, None, None, poses)

    original = (skinned(positions, np.arange(count)), triangles)
    diagonal = float(np.linalg.norm(np.ptp(original[0], axis=0)))
    at_rest, chosen = simplified(None), simplified(blends[None])
    errors = []
    for found in (at_rest, chosen):
        result = found.result
        assert result.triangles.shape[0] == triangles.shape[0] // 2
        posed_result = (skinned(result.positions, result.anchor), result.triangles)
        errors.append(two_sided(original, posed_result) / diagonal)
    assert errors[1] < errors[0] / 3, errors
    assert chosen.posed_deviation_rel == pytest.approx(errors[1], rel=0.05, abs=1e-4)


def test_moved_vertices_take_the_attributes_of_their_place() -> None:
    """On a wavy sheet whose texture coordinates are its (x, y) and whose colour is a
    linear ramp, every vertex a collapse moved carries the texture coordinates and colour
    of the place it moved to (interpolated on the original triangle it lies on), not those
    of the vertex it came from; vertices that stayed keep theirs exactly."""
    positions, triangles = strip(12, 12, 1.0, 1.0)
    positions[:, 2] = 0.05 * np.sin(3 * positions[:, 0]) * np.cos(2 * positions[:, 1])
    count = positions.shape[0]
    uv = positions[:, :2].copy()
    colour = np.column_stack([positions[:, 0], 1 - positions[:, 1], np.full(count, 0.5)])
    wedge_values = np.concatenate([uv, colour], axis=1)
    found = simplify_primitive(
        positions,
        triangles,
        np.arange(count)[:, None],
        np.zeros((count, 1), np.uint8),
        wedge_values,
        0.4,
        None,
    )
    result = found.result
    stored_uv = Stored({"componentType": 5126}, uv.astype(np.float32), uv)
    stored_colour = Stored({"componentType": 5126}, colour.astype(np.float32), colour)
    position = Stored({"componentType": 5126}, positions.astype(np.float32), positions)
    new = new_primitive(
        {"POSITION": position, "TEXCOORD_0": stored_uv, "COLOR_0": stored_colour}, [], result
    )
    moved = np.linalg.norm(result.positions - positions[result.source], axis=1) > 1e-9
    assert moved.sum() >= 10  # the test sees vertices that moved
    # the place: the closest point of the original sheet (trimesh), its (x, y) the UV
    sheet = trimesh.Trimesh(positions, triangles, process=False)
    place, _, face = trimesh.proximity.closest_point(sheet, result.positions)
    weights = trimesh.triangles.points_to_barycentric(sheet.triangles[face], place)
    expected_uv = np.einsum("vk,vkc->vc", weights, uv[triangles[face]])
    expected_colour = np.einsum("vk,vkc->vc", weights, colour[triangles[face]])
    got_uv = new.attributes["TEXCOORD_0"].values
    got_colour = new.attributes["COLOR_0"].values
    np.testing.assert_allclose(got_uv[moved], expected_uv[moved], atol=1e-5)
    np.testing.assert_allclose(got_colour[moved], expected_colour[moved], atol=1e-5)
    np.testing.assert_array_equal(got_uv[~moved], uv[result.source[~moved]].astype(np.float32))
    copied = uv[result.source[moved]]  # what copying from the source would have given
    assert np.abs(copied - expected_uv[moved]).max() > 1e-3


def test_a_seam_cut_into_its_chart_is_found() -> None:
    """A tube whose one UV island wraps round it: the column of vertices where u = 0 meets
    u = 1 is the cut (both sides are one chart), and only it; welded there by wedge, the
    simplifier sees it as an open border and locks it."""
    sections, rings = 12, 6
    angle = 2 * np.pi * np.arange(sections + 1) / sections  # the last column repeats the first
    y = np.linspace(0, 1, rings)
    positions = np.stack(
        [np.tile(np.cos(angle), rings), np.repeat(y, sections + 1), np.tile(np.sin(angle), rings)],
        axis=1,
    )
    positions[np.arange(rings) * (sections + 1) + sections] = positions[
        np.arange(rings) * (sections + 1)
    ]  # exactly equal, so they weld
    uv = np.stack([np.tile(angle / (2 * np.pi), rings), np.repeat(y, sections + 1)], axis=1)
    _, triangles = strip(sections, rings - 1, 1.0, 1.0)
    grid = np.round(positions * 1e6).astype(np.int64)
    welded = weld(positions, triangles, grid, uv)
    assert np.unique(welded.chart).size == 1
    seam_column = np.arange(rings) * (sections + 1)
    split = welded.vertex[seam_column] != welded.vertex[seam_column + sections]
    assert split.all()  # the cut's two sides are two welded vertices each
    others = np.setdiff1d(np.arange(positions.shape[0]), np.r_[seam_column, seam_column + sections])
    assert np.unique(welded.vertex[others]).size == others.size
    assert welded.positions.shape[0] == others.size + 2 * rings


def test_a_candidate_with_non_finite_positions_is_never_chosen(monkeypatch) -> None:
    """fast-simplification's quadric solve can place a survivor at NaN on degenerate faces
    (seen on a fuzzed unindexed cylinder): such a candidate is not measured, it is no
    result. Here every rest collapse is spoiled: on a flat strip the search then finds no
    candidate at all (None: the primitive stays as it is); with only the first spoiled, the
    next ratio's is taken, finite."""
    from gltf_framecull.mesh import simplify

    positions, triangles = strip(8, 8, 1.0, 1.0)
    count = positions.shape[0]
    keys = (np.arange(count)[:, None], np.zeros((count, 1), np.uint8), np.zeros((count, 1)))
    real = simplify.collapse
    spoiled = []

    def collapse_spoiled(*args, **kwargs):
        done = real(*args, **kwargs)
        if len(spoiled) < limit:
            spoiled.append(1)
            positions = done.positions.copy()
            positions[done.triangles[0, 0]] = np.nan
            return replace(done, positions=positions)
        return done

    monkeypatch.setattr(simplify, "collapse", collapse_spoiled)
    limit = 10**6
    assert simplify_primitive(positions, triangles, *keys, 0.5, 0.01) is None
    spoiled.clear()
    limit = 1
    found = simplify_primitive(positions, triangles, *keys, 0.5, 0.01)
    assert found is not None and np.isfinite(found.result.positions).all()
    assert found.result.triangles.shape[0] < triangles.shape[0]


def test_group_firsts() -> None:
    groups = np.array([9, 5, 7, 5, 9, 9])
    order = np.array([1, 3, 2, 0, 4, 5])  # sorted by group: 5 5 7 9 9 9
    assert group_firsts(order, groups).tolist() == [1, 2, 0]
    assert group_firsts(np.array([], dtype=np.int64), groups).size == 0


@pytest.mark.parametrize("subdivisions", [2, 3])
def test_a_flat_shaded_sphere_to_a_few_triangles(subdivisions: int) -> None:
    """Every triangle its own vertices and normal (one wedge per face): at 1% of the
    triangles no surviving corner keeps an own wedge on its chart, so each takes the nearest
    one. The result is a mesh of a few triangles, each new vertex's attributes those of an
    original vertex."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    faces = np.asarray(sphere.faces)
    positions = np.asarray(sphere.vertices)[faces.ravel()]
    normals = np.repeat(np.asarray(sphere.face_normals), 3, axis=0)
    triangles = np.arange(positions.shape[0]).reshape(-1, 3)
    weld_key = faces.reshape(-1, 1)
    wedge_key = np.round(normals * 1000).astype(np.int64)
    found = simplify_primitive(positions, triangles, weld_key, wedge_key, normals, 0.01, None)
    assert found is not None
    result = found.result
    assert 1 <= result.triangles.shape[0] <= 0.02 * faces.shape[0]
    assert result.triangles.max() < result.positions.shape[0]
    assert np.isfinite(result.positions).all()
    assert (result.source >= 0).all() and (result.source < positions.shape[0]).all()
