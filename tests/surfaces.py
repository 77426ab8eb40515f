"""The two-sided distance between two triangle surfaces, by trimesh's exact closest points
(independent of the package's own deviation measure, mesh/deviation.py)."""

from __future__ import annotations

import numpy as np
import trimesh


def two_sided(a: tuple, b: tuple, samples: int = 2000) -> float:
    """Sampled two-sided distance of two (positions, triangles) surfaces: trimesh's exact
    closest points from samples and vertices of each to the other."""
    meshes = [trimesh.Trimesh(x[0], x[1], process=False) for x in (a, b)]
    worst = 0.0
    for one, other in (meshes, meshes[::-1]):
        points = np.concatenate(
            [
                trimesh.sample.sample_surface(one, samples, seed=3)[0],
                one.vertices[np.unique(one.faces)],
            ]
        )
        worst = max(worst, float(trimesh.proximity.closest_point(other, points)[1].max()))
    return worst
