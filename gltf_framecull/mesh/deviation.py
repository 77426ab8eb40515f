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


def _upper_bounds(
    mesh: trimesh.Trimesh, points: np.ndarray, nearby: _Nearby | None = None
) -> np.ndarray:
    """Distance [P] from each point to the triangles of its 4 nearest dense surface samples
    (`nearby`, made with 4 per point when not given): at least the distance to the mesh, and
    close to it."""
    nearby = nearby or _Nearby.of(mesh, 4 * points.shape[0])
    return _candidates(mesh, points, nearby)[2].min(axis=1)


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


def surface_distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Exact distance [P] from each point [P, 3] to the closest point of a triangle mesh."""
    return _exact(mesh, points, _upper_bounds(mesh, points))


def largest_distance(
    mesh: trimesh.Trimesh,
    points: np.ndarray,
    chunk: int = 512,
    stop_above: float = np.inf,
    nearby: _Nearby | None = None,
) -> float:
    """The largest exact distance from the points [P, 3] to a triangle mesh. Points are
    measured exactly in order of their upper bound, until no bound exceeds the largest
    exact distance found, or that exceeds `stop_above` (then a distance above it, not
    necessarily the largest). nearby: the mesh's dense samples, when kept for many calls."""
    bounds = _upper_bounds(mesh, points, nearby)
    order = np.argsort(-bounds)
    found = 0.0
    for start in range(0, order.size, chunk):
        part = order[start : start + chunk]
        if bounds[part[0]] <= found or found > stop_above:
            break
        found = max(found, float(_exact(mesh, points[part], bounds[part]).max()))
    return found


class Deviation:
    """Two-sided surface distance from one original surface to simplified ones.

    Samples: `samples` area-weighted random points on each surface (seeded) plus all its
    vertices; each is measured to the exact closest point of the other surface. The result
    is the largest distance either way (scene units): a sampled two-sided Hausdorff distance.
    """

    def __init__(self, positions: np.ndarray, triangles: np.ndarray, samples: int) -> None:
        self.samples = samples
        self.original = trimesh.Trimesh(positions, triangles, process=False)
        self.points = self._points(self.original)
        self.nearby = _Nearby.of(self.original, 4 * self.points.shape[0])

    def _points(self, mesh: trimesh.Trimesh) -> np.ndarray:
        random, _ = trimesh.sample.sample_surface(mesh, self.samples, seed=SEED)
        return np.concatenate([random, mesh.vertices[np.unique(mesh.faces)]])

    def to(self, positions: np.ndarray, triangles: np.ndarray, stop_above: float = np.inf) -> float:
        """The largest two-sided distance to the surface (positions [V, 3], triangles); once
        it is above `stop_above`, a distance above it (see `largest_distance`)."""
        other = trimesh.Trimesh(positions, triangles, process=False)
        there = largest_distance(other, self.points, stop_above=stop_above)
        if there > stop_above:
            return there
        back = largest_distance(
            self.original, self._points(other), stop_above=stop_above, nearby=self.nearby
        )
        return max(there, back)


def sample_count(triangles: int) -> int:
    """Deviation samples on each surface for a primitive of this many triangles."""
    return int(np.clip(SAMPLES_PER_TRIANGLE * triangles, MIN_SAMPLES, MAX_SAMPLES))


def surface_deviation(
    positions_a: np.ndarray,
    triangles_a: np.ndarray,
    positions_b: np.ndarray,
    triangles_b: np.ndarray,
) -> float:
    """Two-sided sampled distance between two surfaces (scene units); see `Deviation`."""
    probe = Deviation(positions_a, triangles_a, sample_count(triangles_a.shape[0]))
    return probe.to(positions_b, triangles_b)



@dataclass(frozen=True, eq=False)
class _Samples:
    """Samples of a surface that move with its vertices: each the weights [P, 3] of its
    triangle's vertices [P, 3], and where it lies at the first shape [P, 3]."""

    corners: np.ndarray
    weights: np.ndarray
    at_rest: np.ndarray

    def at(self, positions: np.ndarray, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        """[P, 3] the samples (some rows) on the surface of vertex positions [V, 3]."""
        corners, weights = self.corners[rows], self.weights[rows]
        return np.einsum("pj,pjc->pc", weights, positions[corners])


def _on_triangles(mesh: trimesh.Trimesh, count: int) -> _Samples:
    """The `Deviation` samples of a mesh (`count` area-weighted random points, seeded, and
    every vertex of a triangle), as `_Samples`."""
    random, face = trimesh.sample.sample_surface(mesh, count, seed=SEED)
    weights = trimesh.triangles.points_to_barycentric(mesh.triangles[face], random)
    vertices = np.unique(mesh.faces)
    one = np.zeros((vertices.size, 3))
    one[:, 0] = 1.0
    return _Samples(
        np.concatenate([mesh.faces[face], np.repeat(vertices[:, None], 3, axis=1)]),
        np.concatenate([weights, one]),
        np.concatenate([random, mesh.vertices[vertices]]),
    )


def _near_on_rest(
    mesh: trimesh.Trimesh, points: np.ndarray, nearby: _Nearby
) -> tuple[_Samples, np.ndarray]:
    """For points [P, 3], a point of the mesh near each: the closest one on the triangles of
    its 4 nearest dense samples (as `_upper_bounds`), as `_Samples` of the mesh (weights NaN
    on a degenerate triangle), and its distance [P] (`_upper_bounds`'s value)."""
    rows = np.arange(points.shape[0])
    nearest, closest, distance = _candidates(mesh, points, nearby)
    best = distance.argmin(axis=1)
    face, spot = nearest[rows, best], closest[rows, best]
    with np.errstate(all="ignore"):
        weights = trimesh.triangles.points_to_barycentric(mesh.triangles[face], spot)
    return _Samples(mesh.faces[face], weights, spot), distance[rows, best]


class ShapesDeviation:
    """Two-sided surface distance between an original surface and simplified ones, in many
    shapes at once: positions + offsets[k] for every shape k (the first: rest, then every
    morph target at full weight), the largest over the shapes (scene units).

    The samples of each surface are `Deviation`'s (random area-weighted points, seeded, and
    every vertex), taken once at the first shape, each as weights of its triangle's
    vertices: in every shape a sample is the same point of the surface. At the first shape
    every sample is measured exactly (`_exact_closest`, from `_near_on_rest`'s bound), and
    its closest point is, with its own weights, a point of the other surface in every
    shape: its distance bounds the sample's distance there from above, and is the exact
    distance at rest where the shape moves no vertex of either triangle. The other shapes'
    exact distances (`_distances`) are taken in order of those bounds, over every shape at
    once, until no bound exceeds the largest found: the result is the largest exact
    distance of every sample in every shape, most of them never measured. With one shape
    it is `Deviation.to`, the same bits."""

    CHUNK = 2_048  # samples measured exactly at a time

    def __init__(
        self, positions: np.ndarray, triangles: np.ndarray, offsets: np.ndarray, samples: int
    ) -> None:
        """positions [V, 3], triangles [T, 3], offsets [K, V, 3] (the first all zero: rest),
        samples: random samples on each surface (`sample_count`)."""
        self.positions, self.triangles, self.offsets = positions, triangles, offsets
        self.moving = np.any(offsets != 0, axis=2)  # [K, V] the vertices each shape moves
        self.samples = samples
        self.original = trimesh.Trimesh(positions + offsets[0], triangles, process=False)
        self.points = _on_triangles(self.original, samples)
        self.nearby = _Nearby.of(self.original, 4 * self.points.at_rest.shape[0])
        self._meshes: dict[int, trimesh.Trimesh] = {0: self.original}

    def _original_at(self, shape: int) -> trimesh.Trimesh:
        if shape not in self._meshes:
            moved = self.positions + self.offsets[shape]
            self._meshes[shape] = trimesh.Trimesh(moved, self.triangles, process=False)
        return self._meshes[shape]

    def to(self, positions: np.ndarray, triangles: np.ndarray, stop_above: float = np.inf) -> float:
        """The largest two-sided distance over every shape to the simplified surface of
        vertex positions [V, 3] (the original's vertices, moved by the same offsets) and
        `triangles`; once it is above `stop_above`, a distance above it."""
        other = trimesh.Trimesh(positions + self.offsets[0], triangles, process=False)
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
        back = _on_triangles(other, self.samples)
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
    ) -> np.ndarray:
        """[K, P] upper bounds of each sample's distance to the target surface per shape."""
        near, bound = _near_on_rest(target_rest, points.at_rest, nearby)
        bounds = np.empty((self.offsets.shape[0], points.at_rest.shape[0]))
        # the first shape measured exactly, its closest points the other shapes' near ones
        bounds[0], face, spot = _exact_closest(target_rest, points.at_rest, bound)
        found = face >= 0
        with np.errstate(all="ignore"):
            weights = trimesh.triangles.points_to_barycentric(
                target_rest.triangles[face[found]], spot[found]
            )
        near.corners[found], near.weights[found] = target_rest.faces[face[found]], weights
        for shape in range(1, self.offsets.shape[0]):  # where the shape moves nothing: exact
            moving = self.moving[shape]
            rows = np.flatnonzero(moving[points.corners].any(1) | moving[near.corners].any(1))
            offset = self.offsets[shape]
            moved = points.at(source + offset, rows) - near.at(target + offset, rows)
            bounds[shape] = bounds[0]
            bounds[shape, rows] = np.linalg.norm(moved, axis=1)
        bounds[~np.isfinite(bounds)] = np.inf  # degenerate triangles: measured whole
        return bounds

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
        flat = self._bounds(points, source, target, nearby, target_at(0)).ravel()
        measured = np.zeros(flat.size, bool)
        measured[:count] = True  # the first shape is exact (`_bounds`)
        found = float(flat[:count].max(initial=0.0))
        while found <= stop_above:
            open_ = np.flatnonzero((flat > found) & ~measured)
            if not open_.size:
                break
            if open_.size > self.CHUNK:
                open_ = open_[np.argpartition(-flat[open_], self.CHUNK)[: self.CHUNK]]
            measured[open_] = True
            shapes, rows = np.divmod(open_, count)
            for shape in np.unique(shapes).tolist():
                pick = rows[shapes == shape]
                at = points.at(source + self.offsets[shape], pick)
                exact = _distances(target_at(shape), at, flat[shape * count + pick])
                found = max(found, float(exact.max()))
        return found


def _distances(mesh: trimesh.Trimesh, points: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Exact distance [P] from a few points [P, 3] to a mesh given upper bounds [P]: every
    triangle whose centre lies within the bound plus the largest distance from a
    triangle's centre to its corners (so every triangle with a point within the bound) is
    measured; a KD-tree of the centres is made in a few ms, trimesh's r-tree (`_exact`)
    in tens. Where a bound is infinite, trimesh's closest point."""
    finite = np.isfinite(bounds)
    exact = np.empty(points.shape[0])
    if not finite.all():
        exact[~finite] = trimesh.proximity.closest_point(mesh, points[~finite])[1]
    if not finite.any():
        return exact
    centres = mesh.triangles.mean(axis=1)
    spread = float(np.linalg.norm(mesh.triangles - centres[:, None], axis=2).max(initial=0.0))
    near = cKDTree(centres).query_ball_point(
        points[finite], bounds[finite] * (1 + 1e-9) + 1e-12 + spread
    )
    counts = np.array([len(n) for n in near], np.int64)
    ids = np.fromiter((i for n in near for i in n), np.int64, int(counts.sum()))
    owner = np.repeat(np.arange(counts.size), counts)
    inside = points[finite][owner]
    closest = trimesh.triangles.closest_point(mesh.triangles[ids], inside)
    found = bounds[finite].copy()
    np.minimum.at(found, owner, np.linalg.norm(closest - inside, axis=1))
    exact[finite] = found
    return exact
