"""The deviation of a surface, in one shape or many at once (mesh/deviation.py
`Deviation`), against trimesh's exact closest point of every sample in every shape."""

from __future__ import annotations

import numpy as np
import trimesh

from gltf_framecull.mesh.deviation import Deviation, _on_triangles, sample_count


def _grid(size: int) -> tuple[np.ndarray, np.ndarray]:
    """A size × size grid of vertices on z = 0 (unit square) and its triangles."""
    u, v = np.meshgrid(np.linspace(0, 1, size), np.linspace(0, 1, size), indexing="ij")
    positions = np.stack([u.ravel(), v.ravel(), np.zeros(u.size)], axis=1)
    quads = [(i * size + j, (i + 1) * size + j, (i + 1) * size + j + 1, i * size + j + 1)
             for i in range(size - 1) for j in range(size - 1)]
    triangles = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    return positions, triangles


def _coarse(size: int) -> np.ndarray:
    """Triangles over every other vertex of the same grid (the others unused)."""
    quads = [(i * size + j, (i + 2) * size + j, (i + 2) * size + j + 2, i * size + j + 2)
             for i in range(0, size - 2, 2) for j in range(0, size - 2, 2)]
    return np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])


def _brute_force(
    positions, triangles, other, other_triangles, offsets, samples
) -> float:
    """The largest exact distance of every sample of either surface in every shape to the
    other surface in that shape: each measured by trimesh (no bounds, no pruning)."""
    worst = 0.0
    for source, source_triangles, target, target_triangles in (
        (positions, triangles, other, other_triangles),
        (other, other_triangles, positions, triangles),
    ):
        rest = trimesh.Trimesh(source, source_triangles, process=False)
        points = _on_triangles(rest, samples, moving=True)
        for offset in offsets:
            moved = trimesh.Trimesh(target + offset, target_triangles, process=False)
            at = points.at(source + offset)
            worst = max(worst, float(trimesh.proximity.closest_point(moved, at)[1].max()))
    return worst


def test_every_sample_of_every_shape_as_trimesh_measures_it() -> None:
    """A grid and a coarser triangulation of its perturbed vertices, in 5 shapes (rest, a
    local bump, a fold of one corner, a shift of everything, a bump only the fine grid's
    unused vertices carry): the largest distance is trimesh's over every sample."""
    size = 11
    positions, triangles = _grid(size)
    rng = np.random.default_rng(3)
    other = positions + rng.normal(0, 0.004, positions.shape)
    near_centre = np.exp(-40 * np.sum((positions[:, :2] - 0.5) ** 2, axis=1))
    corner = np.clip(positions[:, 0] + positions[:, 1] - 1.4, 0, None)
    unused = np.zeros(len(positions), bool)
    unused[np.setdiff1d(np.arange(len(positions)), np.unique(_coarse(size)))] = True
    offsets = np.zeros((5, len(positions), 3))
    offsets[1, :, 2] = 0.2 * near_centre
    offsets[2, :, 2] = 0.5 * corner
    offsets[3] = [0.01, -0.02, 0.03]
    offsets[4, unused, 2] = 0.05
    samples = 300
    measured = Deviation(positions, triangles, samples, offsets)
    got = measured.to(other, _coarse(size))
    expected = _brute_force(positions, triangles, other, _coarse(size), offsets, samples)
    assert got == expected
    # at a limit below it: a distance above the limit
    assert measured.to(other, _coarse(size), stop_above=expected / 2) > expected / 2


def test_one_shape_as_trimesh_measures_every_sample() -> None:
    """Without morph targets (one shape: the bounds of the first shape only, measured in
    order), also trimesh's largest distance over every sample: a grid against a coarser
    triangulation of its moved vertices, and a sphere against a larger, coarser one."""
    size = 11
    positions, triangles = _grid(size)
    other = positions + np.random.default_rng(5).normal(0, 0.01, positions.shape)
    rest = np.zeros((1, *positions.shape))
    got = Deviation(positions, triangles, 300).to(other, _coarse(size))
    assert got == _brute_force(positions, triangles, other, _coarse(size), rest, 300)
    sphere = trimesh.creation.icosphere(3)
    coarse = trimesh.creation.icosphere(2, radius=1.01)
    vertices = np.concatenate([sphere.vertices, coarse.vertices])
    faces = coarse.faces + len(sphere.vertices)
    padded = np.concatenate([sphere.vertices, np.zeros_like(coarse.vertices)])
    samples = sample_count(len(sphere.faces))
    got = Deviation(padded, sphere.faces, samples).to(vertices, faces)
    still = np.zeros((1, *vertices.shape))
    assert got == _brute_force(padded, sphere.faces, vertices, faces, still, samples)


def test_distances_are_exact_with_or_without_the_kd_tree(monkeypatch) -> None:
    """`_distances` given upper bounds: trimesh's exact distances, through the KD-tree of
    triangle centres on an even grid, and through the r-tree once one very large triangle
    would widen every KD query past KD_MAX_CANDIDATES."""
    from gltf_framecull.mesh import deviation

    positions, triangles = _grid(21)
    points = np.random.default_rng(7).uniform(0, 1, (200, 3)) * [1, 1, 0.1]
    bounds = points[:, 2] + 0.02  # above the distance to the plane of the grid
    used = []
    exact = deviation._exact
    monkeypatch.setattr(deviation, "_exact", lambda *a: used.append(1) or exact(*a))
    for extra in (False, True):
        if extra:  # one triangle far larger than the rest, away from the points
            positions = np.concatenate([positions, [[0, 0, -5], [50, 0, -5], [0, 50, -5]]])
            triangles = np.concatenate([triangles, [[441, 442, 443]]])
        mesh = trimesh.Trimesh(positions, triangles, process=False)
        got = deviation._distances(mesh, points, bounds)
        assert np.allclose(got, trimesh.proximity.closest_point(mesh, points)[1], atol=1e-12)
        assert bool(used) == extra
