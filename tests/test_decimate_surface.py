"""Mesh decimation's surface: texture seams kept, no crack opened, the surface deviation
against known distances, and --decimate-error stopping earlier (the decimated files of
tests/decimated.py, read back by tests/reference.py and compared with trimesh)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import trimesh
from conftest import REAL_ASSETS, ROOT, real_asset
from decimated import KEEP, primitives, triangles_of
from reference import Reference
from surfaces import two_sided

from gltf_framecull import cull
from gltf_framecull.mesh.deviation import surface_deviation

_spec = importlib.util.spec_from_file_location("generate", ROOT / "fixtures" / "generate.py")
generate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(generate)

TEXTURED = pytest.param("textured.glb", id="textured.glb")
SOURCES = [*REAL_ASSETS, TEXTURED]





def test_texture_seams_are_kept_on_the_textured_fixture(decimated) -> None:
    """textured.glb (fixtures/generate.py): a vase with a UV seam down its side (u = 0 and
    u = 1 at the same positions) and two caps, each its own UV island behind a hard edge.
    Every decimated vertex keeps UVs of its own place on its own island, every triangle has
    all three corners on one island, the seam stays split, and no crack opens."""
    run = decimated("textured.glb")
    ref = Reference(run.output)
    primitive = ref.gltf.meshes[0].primitives[0]
    positions = ref.accessor(primitive.attributes.POSITION)
    uv = ref.accessor(primitive.attributes.TEXCOORD_0)
    normals = ref.accessor(primitive.attributes.NORMAL)
    triangles = triangles_of(ref, primitive)
    top = generate.TEXTURED_SIDE_UV_TOP
    caps = [
        np.linalg.norm(uv - c, axis=1) <= generate.TEXTURED_CAP_UV_RADIUS + 1e-6
        for c in generate.TEXTURED_CAP_CENTRES
    ]
    side = uv[:, 1] <= top + 1e-6
    island = np.select([side, caps[0], caps[1]], [0, 1, 2], -1)
    assert (island >= 0).all()  # every UV is on one of the three islands
    assert np.all(island[triangles] == island[triangles][:, :1])  # no triangle spans two
    # side vertices: u follows the angle around the axis, v the height; so every vertex's UV
    # is the one of its own place (a vertex with UVs from across the seam is 360° off)
    on_side = np.flatnonzero(side & (np.linalg.norm(positions[:, [0, 2]], axis=1) > 1e-6))
    angle = np.arctan2(positions[on_side, 2], positions[on_side, 0])
    turn = np.angle(np.exp(1j * (angle - 2 * np.pi * uv[on_side, 0])))
    assert np.abs(turn).max() < np.radians(20.0)
    height = positions[on_side, 1] / 0.8 * top
    assert np.abs((top - uv[on_side, 1]) - height).max() < 0.1
    # per triangle on the side: no wrap-around smear across the texture
    side_triangles = triangles[island[triangles[:, 0]] == 0]
    assert np.ptp(uv[side_triangles][..., 0], axis=1).max() < 0.25
    # the seam is still split: positions with both u = 0 and u = 1
    seam = {tuple(p) for p in np.round(positions[side & (uv[:, 0] == 0.0)], 6)}
    assert seam and seam == {tuple(p) for p in np.round(positions[side & (uv[:, 0] == 1.0)], 6)}
    # caps keep their hard edge: cap normals are ±Y, side normals are not
    assert np.all(np.abs(normals[island > 0][:, 1]) > 0.999)
    assert np.all(np.abs(normals[island == 0][:, 1]) < 0.5)
    # no crack: welded by position, the decimated vase is closed
    welded = trimesh.Trimesh(positions, triangles, process=True)
    assert welded.is_watertight and welded.is_winding_consistent
    assert (
        run.report.primitives[0].triangles_after == run.report.primitives[0].triangles_before // 2
    )


def open_border(ref: Reference, primitive) -> tuple[np.ndarray, np.ndarray]:
    """The open border of a primitive welded by position: its vertices [B, 3] and its edges
    as segments [E, 2, 3]."""
    positions = ref.accessor(primitive.attributes.POSITION).astype(np.float32)
    unique, welded = np.unique(positions, axis=0, return_inverse=True)
    triangles = welded.ravel()[triangles_of(ref, primitive)]
    edges = np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    edges, counts = np.unique(edges, axis=0, return_counts=True)
    border = edges[counts == 1]
    return unique[np.unique(border)].astype(np.float64), unique[border].astype(np.float64)


def distance_to_segments(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Each point's distance [N] to the nearest of the segments [E, 2, 3]."""
    start, direction = segments[:, 0], segments[:, 1] - segments[:, 0]
    along = np.einsum("nec,ec->ne", points[:, None] - start, direction)
    along = np.clip(along / np.maximum((direction**2).sum(axis=1), 1e-30), 0.0, 1.0)
    nearest = start + along[..., None] * direction
    return np.linalg.norm(points[:, None] - nearest, axis=2).min(axis=1)


@pytest.mark.parametrize("source", SOURCES)
def test_no_crack_opens(source, decimated) -> None:
    """Welded by position, no decimated primitive has an open edge the original did not
    have. A primitive that shares its mesh keeps its border where it was: every border
    vertex of the result is one of the original's. The only primitive of its mesh may let
    its border slide along itself: every border vertex of the result lies on the original's
    border, within the deviation the tool reported for it."""
    run = decimated(source)
    before, after = Reference(run.source), Reference(run.output)
    reports = {(r.mesh, r.primitive): r for r in run.report.primitives}
    for (m, p, old), (_, _, new) in zip(primitives(before), primitives(after), strict=True):
        if (new.mode or 4) != 4 or reports[m, p].status != "decimated":
            continue
        (was, segments), (now, _) = open_border(before, old), open_border(after, new)
        if len(before.gltf.meshes[m].primitives) > 1:
            assert {tuple(v) for v in now} <= {tuple(v) for v in was}, (m, p)
        elif now.size:
            assert segments.size, (m, p)  # a border where there was none is a crack
            gap = distance_to_segments(now, segments).max()
            assert gap <= reports[m, p].deviation * (1 + 1e-6) + 1e-6, (m, p, gap)


def test_surface_deviation_against_known_distances() -> None:
    square = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    lifted = square + np.array([0.0, 0.0, 0.3])
    assert surface_deviation(square, faces, lifted, faces) == pytest.approx(0.3, abs=1e-12)
    # a square against its half: the far corner (1, 1) is sqrt(0.5² + 0) = 0.5 from the half
    half = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.5, 1.0, 0.0], [0.0, 1.0, 0.0]])
    assert surface_deviation(square, faces, half, faces) == pytest.approx(0.5, abs=1e-12)
    # against trimesh's exact closest point on a sphere pair
    inner, outer = trimesh.creation.icosphere(2), trimesh.creation.icosphere(1, radius=1.05)
    got = surface_deviation(inner.vertices, inner.faces, outer.vertices, outer.faces)
    points = np.concatenate([inner.vertices, outer.vertices])
    exact = max(
        trimesh.proximity.closest_point(outer, inner.vertices)[1].max(),
        trimesh.proximity.closest_point(inner, outer.vertices)[1].max(),
    )
    assert points.size and got >= exact - 1e-12  # samples include every vertex
    assert got <= exact * 1.2  # and surface samples add little beyond them


@pytest.mark.parametrize("source", ["textured.glb", "CesiumMan.glb"])
def test_decimate_error_stops_earlier(source, tmp_path, synthetic) -> None:
    path = synthetic / source if source == "textured.glb" else real_asset(source)
    bound = 0.002
    free = cull(path, tmp_path / "free.glb", keep=KEEP, decimate=0.2)
    held = cull(path, tmp_path / "held.glb", keep=KEEP, decimate=0.2, decimate_error=bound)
    assert held.triangles_after > free.triangles_after
    assert max(max(p.deviation_rel, p.posed_deviation_rel or 0.0) for p in free.primitives) > bound
    before, after = Reference(path), Reference(tmp_path / "held.glb")
    for report in held.primitives:
        assert report.deviation_rel <= bound
        assert report.posed_deviation_rel is None or report.posed_deviation_rel <= bound
        if report.status != "decimated":
            continue
        old = before.gltf.meshes[report.mesh].primitives[report.primitive]
        new = after.gltf.meshes[report.mesh].primitives[report.primitive]
        surfaces = []
        for ref, primitive in ((before, old), (after, new)):
            base = ref.accessor(primitive.attributes.POSITION)
            shapes = [base] + [base + ref.accessor(t.POSITION) for t in primitive.targets or []]
            surfaces.append([(shape, triangles_of(ref, primitive)) for shape in shapes])
        diagonal = float(np.linalg.norm(np.ptp(surfaces[0][0][0], axis=0)))
        for a, b in zip(*surfaces, strict=True):  # re-measured independently: the base
            assert two_sided(a, b) <= 1.05 * bound * diagonal  # and every morph target
