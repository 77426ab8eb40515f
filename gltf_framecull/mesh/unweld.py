"""Step 3 of decimating a primitive: rebuild the split vertices of the simplified surface.

Every corner of a surviving triangle takes the attributes of an original vertex of its
triangle's chart: the surviving vertex's own wedge on that chart (the one nearest in
attribute space to the corner's original wedge, when a seam runs inside the chart) or, where
a collapse moved the seam, the wedge on that chart of the collapsed vertex nearest to the
surviving position. Corners of different charts never share a vertex, so a seam stays split
and no triangle takes texture coordinates from across it. All wedges of a surviving vertex
share its position, skin influences and morph offsets, so no crack opens, at rest or
animated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse
import trimesh

from .collapse import Collapsed
from .weld import Welded, first_of, group_firsts, row_ids

REPROJECT_RINGS = 3  # how far from its source a moved vertex's place is searched (triangles)


@dataclass(frozen=True, eq=False)
class Unwelded:
    """A simplified primitive: triangles [T', 3] over new vertices [V']. Each new vertex has
    its position [V', 3], an `anchor` [V'] (the original vertex whose skin influences and
    morph-target position offsets it takes: one of the surviving welded vertex) and a
    `source` [V'] (the original vertex whose other attributes it takes). A vertex that moved
    takes its interpolated attributes (`INTERPOLATED`) at the closest point of its own chart
    instead: corners [V', 3] (original vertices) and barycentric [V', 3] weights; None, or
    a vertex that stayed (its source three times, weights 1, 0, 0): copied from the source."""

    triangles: np.ndarray
    positions: np.ndarray
    anchor: np.ndarray
    source: np.ndarray
    corners: np.ndarray | None = None
    barycentric: np.ndarray | None = None


def unweld(welded: Welded, collapsed: Collapsed, wedge_values: np.ndarray) -> Unwelded:
    """Rebuild split vertices: each corner of a surviving triangle takes a wedge of its
    triangle's chart (see the module docstring). wedge_values [V, A]: the decoded wedge
    attributes, to choose between the survivor's own wedges on one chart."""
    survivor = collapsed.survivor
    kept = np.flatnonzero(collapsed.kept)
    corner = welded.corners[kept].ravel()  # original vertex of each surviving corner
    corner_vertex = survivor[welded.vertex[corner]]
    corner_chart = np.repeat(welded.chart[kept], 3)
    # candidates: every (wedge, chart) pair the original corners have, once
    candidate = welded.corners.ravel()
    candidate_chart = np.repeat(welded.chart, 3)
    once = np.unique(row_ids(np.column_stack([welded.wedge[candidate], candidate_chart])), True)[1]
    candidate, candidate_chart = candidate[once], candidate_chart[once]
    candidate_vertex = survivor[welded.vertex[candidate]]
    own = welded.vertex[candidate] == candidate_vertex
    slots = row_ids(
        np.concatenate(
            [
                np.column_stack([corner_vertex, corner_chart]),
                np.column_stack([candidate_vertex, candidate_chart]),
            ]
        )
    )
    corner_slot, candidate_slot = slots[: corner.size], slots[corner.size :]
    slot_count = int(slots.max()) + 1
    # a slot (surviving vertex, chart) without an own wedge: the nearest collapsed one
    distance = np.linalg.norm(
        welded.positions[welded.vertex[candidate]] - collapsed.positions[candidate_vertex], axis=1
    )
    nearest = group_firsts(np.lexsort((distance, candidate_slot)), candidate_slot)
    chosen_of_slot = np.full(slot_count, -1, dtype=np.int64)
    chosen_of_slot[candidate_slot[nearest]] = candidate[nearest]
    chosen = chosen_of_slot[corner_slot]
    # a slot with own wedges: the one nearest in attribute space to the corner's own wedge
    owned = np.flatnonzero(own)
    owned = owned[np.argsort(candidate_slot[owned], kind="stable")]
    start = np.searchsorted(candidate_slot[owned], np.arange(slot_count))
    count = np.searchsorted(candidate_slot[owned], np.arange(slot_count), side="right") - start
    asking = np.flatnonzero(count[corner_slot] > 0)
    sizes = count[corner_slot[asking]]
    pair_corner = np.repeat(asking, sizes)
    offset = np.arange(pair_corner.size) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    pair_candidate = candidate[owned[start[corner_slot[pair_corner]] + offset]]
    gap = np.linalg.norm(wedge_values[pair_candidate] - wedge_values[corner[pair_corner]], axis=1)
    best = group_firsts(np.lexsort((gap, pair_corner)), pair_corner)
    chosen[pair_corner[best]] = pair_candidate[best]
    # new vertices: one per (surviving vertex, chosen wedge), numbered by first use
    numbers, first = _by_first_use(row_ids(np.column_stack([corner_vertex, welded.wedge[chosen]])))
    anchor = welded.first[corner_vertex[first]]
    positions = collapsed.positions[corner_vertex[first]]
    source = chosen[first]
    corners, barycentric = reproject(welded, positions, corner_chart[first], source)
    return Unwelded(numbers.reshape(-1, 3), positions, anchor, source, corners, barycentric)


def _by_first_use(ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ids [N] renumbered 0, 1, … in the order of their first occurrence [N], and that first
    index of each new number [M]."""
    first = first_of(ids, int(ids.max()) + 1 if ids.size else 0)
    order = np.argsort(first)
    renumber = np.empty_like(order)
    renumber[order] = np.arange(order.size)
    return renumber[ids], first[order]


def reproject(
    welded: Welded, positions: np.ndarray, chart: np.ndarray, source: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Where on its own chart each new vertex lies: the original triangle's corners [N, 3]
    and barycentric weights [N, 3] of the closest point to positions [N, 3].

    A collapse moves a vertex along the surface, and its texture coordinates, normal and
    colour should be those of the place it moved to, not of the vertex it came from (or a
    texture swims). The place is searched among the original triangles within
    REPROJECT_RINGS steps, across edges of its chart, of the triangles around its source
    [N] (that wedge): never across a seam, even one cut into its chart (a UV island wrapped
    round a cylinder), and never on another chart. Vertices that did not move keep their
    source (weights 1, 0, 0).
    """
    corners = np.repeat(source[:, None], 3, axis=1)
    barycentric = np.zeros((source.size, 3))
    barycentric[:, 0] = 1.0
    original = welded.positions[welded.vertex]  # [V, 3], as welded
    scale = float(np.linalg.norm(np.ptp(original, axis=0))) or 1.0
    moved = np.flatnonzero(np.linalg.norm(positions - original[source], axis=1) > 1e-9 * scale)
    if not moved.size:
        return corners, barycentric
    wedges = welded.wedge[welded.corners]  # [T, 3]
    count = welded.corners.shape[0]
    pairs = welded.adjacency
    step = scipy.sparse.coo_matrix(
        (np.ones(2 * len(pairs)), (pairs.ravel(), pairs[:, ::-1].ravel())), (count, count)
    ).tocsr()
    rows = np.repeat(np.arange(count), 3)
    around = scipy.sparse.csr_matrix(  # wedge → the triangles it is a corner of
        (np.ones(rows.size), (wedges.ravel(), rows)), (int(welded.wedge.max()) + 1, count)
    )
    reach = around[welded.wedge[source[moved]]]
    for _ in range(REPROJECT_RINGS):
        reach = reach + reach @ step
    owner, ids = reach.nonzero()
    same = welded.chart[ids] == chart[moved][owner]
    owner, ids = owner[same], ids[same].astype(np.int64)
    points = positions[moved][owner]
    triangles = original[welded.corners[ids]]
    closest = trimesh.triangles.closest_point(triangles, points)
    distance = np.linalg.norm(closest - points, axis=1)
    best = group_firsts(np.lexsort((distance, owner)), owner)
    found = moved[owner[best]]
    weights = trimesh.triangles.points_to_barycentric(triangles[best], closest[best])
    weights = np.clip(np.nan_to_num(weights, nan=1.0 / 3), 0.0, None)
    weights /= np.maximum(weights.sum(axis=1, keepdims=True), 1e-30)
    corners[found] = welded.corners[ids[best]]
    barycentric[found] = weights
    return corners, barycentric
