"""Step 4 of decimating a primitive: how far the simplified surface is from the original.

The two-sided distance between the original and the simplified surface, at area-weighted
random samples of each surface plus all its vertices, to the exact closest point of the
other (trimesh). `simplify.simplify_primitive` takes it at rest, for every morph target at
full weight and, for skinned primitives, at the most bent frames of the animations.
"""

from __future__ import annotations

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
    nearest = nearby.face[nearby.tree.query(points, k=4)[1]]  # [P, 4]
    repeated = np.repeat(points, nearest.shape[1], axis=0)
    closest = trimesh.triangles.closest_point(mesh.triangles[nearest.ravel()], repeated)
    return np.linalg.norm(closest - repeated, axis=1).reshape(points.shape[0], -1).min(axis=1)


def _exact(mesh: trimesh.Trimesh, points: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Exact distance [P] given upper bounds [P]: every triangle whose bounding box meets
    the cube of the bound's half size around the point (the mesh's r-tree) is measured."""
    reach = (bounds * (1 + 1e-9) + 1e-12)[:, None]
    ids, counts = mesh.triangles_tree.intersection_v(points - reach, points + reach)
    owner = np.repeat(np.arange(points.shape[0]), counts.astype(np.int64))
    closest = trimesh.triangles.closest_point(mesh.triangles[ids.astype(np.int64)], points[owner])
    exact = bounds.copy()
    np.minimum.at(exact, owner, np.linalg.norm(closest - points[owner], axis=1))
    return exact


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
