"""Step 1 of decimating a primitive: weld its vertices for the simplifier.

The vertices that share a position, skin influences and morph-target offsets become one
vertex, so the simplifier sees one connected surface. glTF splits vertices along UV seams
and hard edges; unwelded, those splits would be holes. The remaining attributes (texture
coordinates, normal, tangent, colour, ...) make the *wedges*: the distinct attribute sets at
one welded vertex. Triangles that share an edge with the same wedges at both ends form a
*chart* (a UV island within one smoothing group).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh


def row_ids(*columns: np.ndarray) -> np.ndarray:
    """An id per row [N] of the columns side by side: equal rows (bytes), equal ids."""
    parts = [np.ascontiguousarray(c).reshape(c.shape[0], -1) for c in columns]
    raw = np.ascontiguousarray(
        np.concatenate([p.view(np.uint8).reshape(p.shape[0], -1) for p in parts], axis=1)
    )
    keys = raw.view(np.dtype((np.void, raw.shape[1]))).ravel()
    return np.unique(keys, return_inverse=True)[1].ravel()


def first_of(ids: np.ndarray, count: int) -> np.ndarray:
    """The first index [count] at which each id 0..count-1 occurs in `ids`."""
    first = np.full(count, ids.size, dtype=np.int64)
    np.minimum.at(first, ids, np.arange(ids.size))
    return first


def group_firsts(order: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """The first element of `order` (indices, sorted by group) in every run of equal group
    (none of no `order`)."""
    sorted_groups = groups[order]
    starts = np.ones(order.size, dtype=bool)
    starts[1:] = sorted_groups[1:] != sorted_groups[:-1]
    return order[starts]


@dataclass(frozen=True, eq=False)
class Welded:
    """A primitive welded for the simplifier.

    vertex [V]: welded vertex of each original vertex; wedge [V]: its wedge (distinct
    attributes at one welded vertex); positions [W, 3]: welded positions; corners [T, 3]:
    original vertices of the non-degenerate original triangles; triangles [T, 3]: the same
    as welded vertices; chart [T]: the chart of each triangle; adjacency [A, 2]: the pairs
    of triangles that share an edge with the same wedges at both ends (the charts' edges).
    """

    vertex: np.ndarray
    wedge: np.ndarray
    positions: np.ndarray
    corners: np.ndarray
    triangles: np.ndarray
    chart: np.ndarray
    adjacency: np.ndarray

    @property
    def first(self) -> np.ndarray:
        """An original vertex [W] of each welded vertex (the first)."""
        return first_of(self.vertex, self.positions.shape[0])


def weld(
    positions: np.ndarray, triangles: np.ndarray, weld_key: np.ndarray, wedge_key: np.ndarray
) -> Welded:
    """Weld the vertices [V] of triangles [T, 3] with equal `weld_key` rows [V, ...] (position,
    skin, morph offsets); wedges are the distinct `wedge_key` rows [V, ...] at a welded vertex.
    Triangles that weld to fewer than three vertices are dropped. Along a seam cut into its
    own chart (`_cut_vertices`) vertices are welded per wedge: the simplifier sees an open
    border there, and locks it."""
    vertex = row_ids(weld_key)
    wedge = row_ids(vertex[:, None], wedge_key)
    whole = (
        (vertex[triangles[:, 0]] != vertex[triangles[:, 1]])
        & (vertex[triangles[:, 1]] != vertex[triangles[:, 2]])
        & (vertex[triangles[:, 2]] != vertex[triangles[:, 0]])
    )
    corners = triangles[whole]
    adjacency = trimesh.graph.face_adjacency(wedge[corners])
    chart = trimesh.graph.connected_component_labels(adjacency, node_count=corners.shape[0])
    count = int(vertex.max()) + 1 if vertex.size else 0
    cut = _cut_vertices(vertex[corners], wedge[corners], np.asarray(chart), count)
    if cut.any():  # split by wedge there: the cut becomes an open border, locked
        vertex = row_ids(vertex[:, None], np.where(cut[vertex], wedge, -1)[:, None])
    count = int(vertex.max()) + 1 if vertex.size else 0
    return Welded(
        vertex,
        wedge,
        positions[first_of(vertex, count)],
        corners,
        vertex[corners],
        np.asarray(chart),
        np.asarray(adjacency, dtype=np.int64).reshape(-1, 2),
    )


def _cut_vertices(
    welded: np.ndarray, wedges: np.ndarray, chart: np.ndarray, count: int
) -> np.ndarray:
    """Which of the `count` welded vertices are on a seam cut into a chart: the ends of an
    edge whose two triangles (welded [T, 3], their corners' wedges [T, 3]) are on one chart
    but meet there with other wedges, as a UV island wrapped round a cylinder meets itself.
    Unlike a seam between charts, whose sides `unweld` tells apart by chart, both sides of
    such a cut are one chart: a vertex collapsing across it would take texture coordinates
    from the other side."""
    cut = np.zeros(count, bool)
    pairs, edges = trimesh.graph.face_adjacency(welded, return_edges=True)
    if not len(pairs):
        return cut
    same = chart[pairs[:, 0]] == chart[pairs[:, 1]]
    pairs, edges = pairs[same], edges[same]
    for end in range(2):
        v = edges[:, end]
        sides = [
            np.take_along_axis(
                wedges[pairs[:, k]],
                np.argmax(welded[pairs[:, k]] == v[:, None], axis=1)[:, None],
                axis=1,
            )[:, 0]
            for k in range(2)
        ]
        cut[v[sides[0] != sides[1]]] = True
    return cut
