"""Step 4 of decimating a primitive: how far the simplified surface is from the original.

The two-sided distance between the original and the simplified surface, at area-weighted
random samples of each surface plus all its vertices, to the exact closest point of the
other (trimesh). `simplify.simplify_primitive` takes it at rest, for every morph target at
full weight and, for skinned primitives, at the most bent frames of the animations.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
from scipy.spatial import cKDTree

SAMPLES_PER_TRIANGLE = 4  # deviation samples per original triangle, on each surface ...
MIN_SAMPLES, MAX_SAMPLES = 2_000, 20_000  # ... within these bounds
SEED = 0  # the samples are the same on every run


@dataclass(frozen=True, eq=False)
class _Nearby:
    """Dense samples of a mesh's surface in a KD-tree (scipy), each with its triangle [S]."""

    tree: Any
    face: np.ndarray

    @classmethod
    def of(cls, mesh: trimesh.Trimesh, count: int) -> _Nearby:
        """`count` area-weighted samples (seeded) and every triangle's centre."""
        dense, face = trimesh.sample.sample_surface(mesh, count, seed=SEED + 1)
        dense = np.concatenate([dense, mesh.triangles_center])
        return cls(cKDTree(dense), np.concatenate([face, np.arange(mesh.faces.shape[0])]))


def _candidates(
    mesh: trimesh.Trimesh, points: np.ndarray, nearby: _Nearby
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For points [P, 3], the triangles of their 4 nearest dense samples [P, 4], the closest
    point on each [P, 4, 3] and its distance [P, 4]."""
    nearest = nearby.face[nearby.tree.query(points, k=4)[1]]  # [P, 4]
    repeated = np.repeat(points, nearest.shape[1], axis=0)
    closest = trimesh.triangles.closest_point(mesh.triangles[nearest.ravel()], repeated)
    distance = np.linalg.norm(closest - repeated, axis=1).reshape(points.shape[0], -1)
    return nearest, closest.reshape(*nearest.shape, 3), distance


def _exact(mesh: trimesh.Trimesh, points: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Exact distance [P] given upper bounds [P]: every triangle whose bounding box meets
    the cube of the bound's half size around the point (the mesh's r-tree) is measured."""
    return _exact_closest(mesh, points, bounds)[0]


def _exact_closest(
    mesh: trimesh.Trimesh, points: np.ndarray, bounds: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`_exact`'s distances [P], with each point's closest triangle [P] and the closest
    point on it [P, 3] (triangle −1 and the point itself where none lies within its
    bound)."""
    reach = (bounds * (1 + 1e-9) + 1e-12)[:, None]
    ids, counts = mesh.triangles_tree.intersection_v(points - reach, points + reach)
    ids = ids.astype(np.int64)
    owner = np.repeat(np.arange(points.shape[0]), counts.astype(np.int64))
    closest = trimesh.triangles.closest_point(mesh.triangles[ids], points[owner])
    distance = np.linalg.norm(closest - points[owner], axis=1)
    exact = bounds.copy()
    np.minimum.at(exact, owner, distance)
    face, spot = np.full(points.shape[0], -1), points.copy()
    best = np.flatnonzero(distance == exact[owner])  # each owner's closest (any of ties)
    face[owner[best]], spot[owner[best]] = ids[best], closest[best]
    return exact, face, spot


def sample_count(triangles: int) -> int:
    """Deviation samples on each surface for a primitive of this many triangles."""
    return int(np.clip(SAMPLES_PER_TRIANGLE * triangles, MIN_SAMPLES, MAX_SAMPLES))


@dataclass(frozen=True, eq=False)
class _Samples:
    """Samples of a surface that move with its vertices: each the weights [P, 3] of its
    triangle's vertices [P, 3] (none of either for samples that need not move), and where
    it lies at the first shape [P, 3]."""

    corners: np.ndarray
    weights: np.ndarray
    at_rest: np.ndarray

    def at(self, positions: np.ndarray, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        """[P, 3] the samples (some rows) on the surface of vertex positions [V, 3]."""
        corners, weights = self.corners[rows], self.weights[rows]
        return np.einsum("pj,pjc->pc", weights, positions[corners])


def _on_triangles(mesh: trimesh.Trimesh, count: int, moving: bool) -> _Samples:
    """The `Deviation` samples of a mesh (`count` area-weighted random points, seeded, and
    every vertex of a triangle), as `_Samples`; without `moving` (one shape), only where
    they lie (no weights, which cost 7 ms a call for 20,000 samples)."""
    random, face = trimesh.sample.sample_surface(mesh, count, seed=SEED)
    vertices = np.unique(mesh.faces)
    at_rest = np.concatenate([random, mesh.vertices[vertices]])
    if not moving:
        return _Samples(np.zeros((0, 3), np.int64), np.zeros((0, 3)), at_rest)
    weights = trimesh.triangles.points_to_barycentric(mesh.triangles[face], random)
    one = np.zeros((vertices.size, 3))
    one[:, 0] = 1.0
    return _Samples(
        np.concatenate([mesh.faces[face], np.repeat(vertices[:, None], 3, axis=1)]),
        np.concatenate([weights, one]),
        at_rest,
    )


def _near_on_rest(
    mesh: trimesh.Trimesh, points: np.ndarray, nearby: _Nearby
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For points [P, 3], a point of the mesh near each: the closest one on the triangles of
    its 4 nearest dense samples, as its triangle [P] and place [P, 3], and its distance
    [P]: at least the distance to the mesh, and close to it."""
    rows = np.arange(points.shape[0])
    nearest, closest, distance = _candidates(mesh, points, nearby)
    best = distance.argmin(axis=1)
    return nearest[rows, best], closest[rows, best], distance[rows, best]


def _on_mesh(mesh: trimesh.Trimesh, face: np.ndarray, spot: np.ndarray) -> _Samples:
    """Points [P, 3] on triangles [P] of a mesh as `_Samples` (weights NaN on a degenerate
    triangle)."""
    with np.errstate(all="ignore"):
        weights = trimesh.triangles.points_to_barycentric(mesh.triangles[face], spot)
    return _Samples(mesh.faces[face], weights, spot)


class Deviation:
    """Two-sided surface distance between an original surface and simplified ones, in one
    shape or many at once: positions + offsets[k] for every shape k (the first: rest, then
    every morph target at full weight), the largest over the shapes (scene units): a
    sampled two-sided Hausdorff distance.

    The samples of each surface are `samples` area-weighted random points (seeded) and
    every vertex, taken at the first shape, each as weights of its triangle's vertices: in
    every shape a sample is the same point of the surface. Each sample's distance to the
    other surface is bounded from above by its distance to a nearby point of it
    (`_near_on_rest`), and the exact distances (`_distances`) are taken in order of those
    bounds until no bound exceeds the largest found: the result is the largest exact
    distance of every sample, most of them never measured (at the first shape with the
    surface's r-tree, `_exact`; at the others, each wanted for a few samples, with
    `_distances`).

    With more shapes than one, every sample is first measured exactly at the first shape
    (`_exact_closest`); its closest point is, with its own weights, a point of the other
    surface in every shape, which bounds the sample's distance there, and is the exact
    distance at rest where the shape moves no vertex of either triangle. The bounds of every
    shape are then taken in order at once."""

    CHUNK = 512  # samples measured exactly at a time, in order of their bounds

    def __init__(
        self,
        positions: np.ndarray,
        triangles: np.ndarray,
        samples: int,
        offsets: np.ndarray | None = None,
    ) -> None:
        """positions [V, 3], triangles [T, 3], samples: random samples on each surface
        (`sample_count`); offsets [K, V, 3] (the first all zero: rest; default: rest only)."""
        if offsets is None:
            offsets = np.zeros((1, *positions.shape))
        self.positions, self.triangles, self.offsets = positions, triangles, offsets
        self.moving = np.any(offsets != 0, axis=2)  # [K, V] the vertices each shape moves
        self.samples = samples
        self.original = trimesh.Trimesh(positions, triangles, process=False)
        self.points = _on_triangles(self.original, samples, offsets.shape[0] > 1)
        self.nearby = _Nearby.of(self.original, 4 * self.points.at_rest.shape[0])
        self._meshes: dict[int, trimesh.Trimesh] = {0: self.original}

    def _original_at(self, shape: int) -> trimesh.Trimesh:
        if shape not in self._meshes:
            moved = self.positions + self.offsets[shape]
            self._meshes[shape] = trimesh.Trimesh(moved, self.triangles, process=False)
        return self._meshes[shape]

    def to(self, positions: np.ndarray, triangles: np.ndarray, stop_above: float = np.inf) -> float:
        """The largest two-sided distance over every shape to the simplified surface of
        vertex positions [V, 3] and `triangles` (with more shapes than one, the original's
        vertices, moved by the same offsets); once it is above `stop_above`, a distance
        above it."""
        other = trimesh.Trimesh(positions, triangles, process=False)
        meshes = {0: other}

        def other_at(shape: int) -> trimesh.Trimesh:
            if shape not in meshes:
                moved = positions + self.offsets[shape]
                meshes[shape] = trimesh.Trimesh(moved, triangles, process=False)
            return meshes[shape]

        nearby = _Nearby.of(other, 4 * self.points.at_rest.shape[0])
        there = self._largest(self.points, self.positions, positions, nearby, other_at, stop_above)
        if there > stop_above:
            return there
        back = _on_triangles(other, self.samples, self.offsets.shape[0] > 1)
        back_largest = self._largest(
            back, positions, self.positions, self.nearby, self._original_at, stop_above
        )
        return max(there, back_largest)

    def _bounds(
        self,
        points: _Samples,
        source: np.ndarray,
        target: np.ndarray,
        nearby: _Nearby,
        target_rest: trimesh.Trimesh,
    ) -> tuple[np.ndarray, bool]:
        """[K, P] upper bounds of each sample's distance to the target surface per shape,
        and whether those of the first shape are exact (with more shapes than one)."""
        face, spot, bound = _near_on_rest(target_rest, points.at_rest, nearby)
        if self.offsets.shape[0] == 1:
            return bound[None], False
        bounds = np.empty((self.offsets.shape[0], points.at_rest.shape[0]))
        # the first shape measured exactly, its closest points the other shapes' near ones
        bounds[0], closest_face, closest = _exact_closest(target_rest, points.at_rest, bound)
        found = closest_face >= 0
        face[found], spot[found] = closest_face[found], closest[found]
        near = _on_mesh(target_rest, face, spot)
        for shape in range(1, self.offsets.shape[0]):  # where the shape moves nothing: exact
            moving = self.moving[shape]
            rows = np.flatnonzero(moving[points.corners].any(1) | moving[near.corners].any(1))
            offset = self.offsets[shape]
            moved = points.at(source + offset, rows) - near.at(target + offset, rows)
            bounds[shape] = bounds[0]
            bounds[shape, rows] = np.linalg.norm(moved, axis=1)
        bounds[~np.isfinite(bounds)] = np.inf  # degenerate triangles: measured whole
        return bounds, True

    def _largest(
        self,
        points: _Samples,
        source: np.ndarray,
        target: np.ndarray,
        nearby: _Nearby,
        target_at: Callable[[int], trimesh.Trimesh],
        stop_above: float,
    ) -> float:
        """The largest exact distance, over every shape, from the samples `points` of the
        source surface (vertex positions `source`) to the target surface (vertex positions
        `target`; its mesh at shape k: `target_at(k)`; `nearby`: its dense samples at the
        first shape); once above `stop_above`, a distance above it."""
        count = points.at_rest.shape[0]
        bounds, rest_exact = self._bounds(points, source, target, nearby, target_at(0))
        flat = bounds.ravel()
        first = count if rest_exact else 0  # the bounds to measure start here
        found = float(flat[:first].max(initial=0.0))
        open_ = first + np.flatnonzero(flat[first:] > found)
        order = open_[np.argsort(-flat[open_], kind="stable")]
        for start in range(0, order.size, self.CHUNK):
            chunk = order[start : start + self.CHUNK]
            if flat[chunk[0]] <= found or found > stop_above:
                break
            shapes, rows = np.divmod(chunk, count)
            for shape in np.unique(shapes).tolist():
                pick = rows[shapes == shape]
                bound = flat[shape * count + pick]
                if shape == 0:  # its r-tree serves every chunk (and the original's, every call)
                    exact = _exact(target_at(0), points.at_rest[pick], bound)
                else:
                    at = points.at(source + self.offsets[shape], pick)
                    exact = _distances(target_at(shape), at, bound)
                found = max(found, float(exact.max()))
        return found


# Candidate triangles per point, on average, above which `_distances` asks the mesh's
# r-tree instead of its KD-tree of centres (one very large triangle widens every query).
KD_MAX_CANDIDATES = 64


def _distances(mesh: trimesh.Trimesh, points: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Exact distance [P] from points [P, 3] to a mesh given upper bounds [P]: every
    triangle whose centre lies within the bound plus the largest distance from a
    triangle's centre to its corners (so every triangle with a point within the bound) is
    measured; a KD-tree of the centres is made in a few ms, trimesh's r-tree (`_exact`,
    used where the KD-tree would give more than KD_MAX_CANDIDATES a point) in tens. Where
    a bound is infinite, trimesh's closest point."""
    finite = np.isfinite(bounds)
    exact = np.empty(points.shape[0])
    if not finite.all():
        exact[~finite] = trimesh.proximity.closest_point(mesh, points[~finite])[1]
    if not finite.any():
        return exact
    points, bounds = points[finite], bounds[finite]
    centres = mesh.triangles.mean(axis=1)
    spread = float(np.linalg.norm(mesh.triangles - centres[:, None], axis=2).max(initial=0.0))
    tree, reach = cKDTree(centres), bounds * (1 + 1e-9) + 1e-12 + spread
    if tree.query_ball_point(points, reach, return_length=True).sum() > (
        KD_MAX_CANDIDATES * points.shape[0]
    ):
        exact[finite] = _exact(mesh, points, bounds)
        return exact
    near = tree.query_ball_point(points, reach)
    counts = np.array([len(n) for n in near], np.int64)
    ids = np.fromiter((i for n in near for i in n), np.int64, int(counts.sum()))
    owner = np.repeat(np.arange(counts.size), counts)
    inside = points[owner]
    closest = trimesh.triangles.closest_point(mesh.triangles[ids], inside)
    found = bounds.copy()
    np.minimum.at(found, owner, np.linalg.norm(closest - inside, axis=1))
    exact[finite] = found
    return exact


def surface_deviation(
    positions_a: np.ndarray,
    triangles_a: np.ndarray,
    positions_b: np.ndarray,
    triangles_b: np.ndarray,
) -> float:
    """Two-sided sampled distance between two surfaces (scene units); see `Deviation`."""
    probe = Deviation(positions_a, triangles_a, sample_count(triangles_a.shape[0]))
    return probe.to(positions_b, triangles_b)
