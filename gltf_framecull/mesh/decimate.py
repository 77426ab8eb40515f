"""Mesh decimation: fewer triangles per primitive, every vertex attribute carried, seams
neither torn nor smeared.

One primitive goes through four steps, each a pure function over arrays:

1. `weld`: the vertices that share a position, skin influences and morph-target offsets
   become one vertex, so the simplifier sees one connected surface. glTF splits vertices
   along UV seams and hard edges; unwelded, those splits would be holes. The remaining
   attributes (texture coordinates, normal, tangent, colour, ...) make the *wedges*: the
   distinct attribute sets at one welded vertex. Triangles that share an edge with the same
   wedges at both ends form a *chart* (a UV island within one smoothing group).
2. `collapse`: fast-simplification's quadric edge collapse (Forstmann's Fast Quadric Mesh
   Simplification) on the welded surface, with its collapse history. Open borders are
   locked (`preserve_border`): an open border of a primitive is often where it meets another
   one (a head on a neck) or where vertices with other skin influences touch it, and moving
   it would open a crack. Each welded vertex follows its collapses to the vertex that
   survives; that vertex takes fast-simplification's quadric-optimal position. Collapses
   that fold two triangles onto the same three vertices, same winding, keep one. When that
   stops short of the target, `attempts` lists the next tries: the bounding box's unit cube
   (long thin triangles block every collapse otherwise) and, for the only primitive of its
   mesh, borders that slide along themselves (`border_walls`). A skinned primitive is also
   collapsed as its most bent pose shows it (`posed_collapses`); `simplify_primitive` keeps
   whichever of the two deviates least at rest and posed.
3. `unweld`: every corner of a surviving triangle takes the attributes of an original vertex
   of its triangle's chart: the surviving vertex's own wedge on that chart (the one nearest
   in attribute space to the corner's original wedge, when a seam runs inside the chart) or,
   where a collapse moved the seam, the wedge on that chart of the collapsed vertex nearest
   to the surviving position. Corners of different charts never share a vertex, so a seam
   stays split and no triangle takes texture coordinates from across it. All wedges of a
   surviving vertex share its position, skin influences and morph offsets, so no crack
   opens, at rest or animated.
4. `surface_deviation`: the two-sided distance between the original and the simplified
   surface, at area-weighted random samples of each surface plus all its vertices, to the
   exact closest point of the other (trimesh). `simplify_primitive` takes it at rest, for
   every morph target at full weight and, for skinned primitives, at the most bent frames
   of the animations (`animated_poses`); `max_error_rel` bounds all of them.

`decimate_asset` applies this to every triangle primitive of an asset and `Decimation.apply`
writes the results into a document. Attributes are gathered as stored (every component type,
normalized or not): POSITION gets the new positions in its own component type, WEIGHTS_n are
renormalized to sum 1 in theirs, everything else is copied from the source vertex.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..anim.pose import skin_joints, world_matrices
from ..anim.sample import (
    LocalTransforms,
    channels,
    frame_grid,
    local_transforms,
    read_samplers,
    rest_transforms,
)
from ..gltf.accessors import COMPONENT_DTYPES, FLOAT, NORMALIZED_DIVISOR, read_accessor
from ..gltf.document import Asset, AssetError
from ..measure.probes import skin_data

if TYPE_CHECKING:
    from collections.abc import Iterator

    import trimesh

# fast-simplification, trimesh and scipy are imported where they are used: runs without
# decimation do not load them.

TRIANGLES = 4
POSES = 4  # animated poses skinned primitives are measured at (the most bent frames)
MIN_TRIANGLES = 8  # smaller primitives (a card, a quad) pass through: halved, they lose shape
WELD_TOLERANCE_REL = 1e-6  # positions this close (× the primitive's diagonal) are one vertex
WEIGHT_QUANTUM = 1e-4  # skin weights this close are the same influence when welding
# fast-simplification's aggressiveness, tried in this order: lower is closer to collapsing
# the cheapest edge first, but can stall before the target; the first that reaches it is
# kept. Against its default 7 alone, at half the triangles of the real assets: CesiumMan
# 0.09% → 0.01% of its size at rest (2.1% → 1.3% posed), RobotExpressive's worst part
# 13.7% → 6.8%.
AGGRESSIVENESS = (3.0, 5.0, 7.0)
MAX_BLEND_CONDITION = 1e6  # a blended skinning matrix worse conditioned is not inverted
REACHED_REL = 0.02  # a target is reached within 2% of its triangles
SAMPLES_PER_TRIANGLE = 4  # deviation samples per original triangle, on each surface ...
MIN_SAMPLES, MAX_SAMPLES = 2_000, 20_000  # ... within these bounds
SEED = 0  # the samples are the same on every run
SEARCH_STEP_REL = 0.02  # decimate_error: target counts are searched to 2% of the triangles
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
UNSIGNED_SHORT, UNSIGNED_INT = 5123, 5125
# attributes a moved vertex takes from its place on the surface (`reproject`); the others
# (skin, custom "_" attributes, ids) from the vertex it came from
REPROJECT_RINGS = 3  # how far from its source a moved vertex's place is searched (triangles)
INTERPOLATED = ("NORMAL", "TANGENT", "TEXCOORD_", "COLOR_")
ACCESSOR_TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}
KNOWN_PRIMITIVE_EXTENSIONS = frozenset({"KHR_materials_variants"})  # no geometry inside


# --------------------------------------------------------------------------------------------
# one primitive, as arrays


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


def _group_firsts(order: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """The first element of `order` (indices, sorted by group) in every run of equal group."""
    sorted_groups = groups[order]
    return order[np.r_[True, sorted_groups[1:] != sorted_groups[:-1]]]


@dataclass(frozen=True)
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
    import trimesh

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
    import trimesh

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


@dataclass(frozen=True)
class Collapsed:
    """fast-simplification's result on a welded surface: survivor [W] (the welded vertex
    each one collapsed into, itself when it survives), positions [W, 3] (the new position of
    every survivor), kept [T] (the welded triangles that survive) and triangles [T', 3] (those
    triangles as surviving welded vertices)."""

    survivor: np.ndarray
    positions: np.ndarray
    kept: np.ndarray
    triangles: np.ndarray
    seen_positions: np.ndarray | None = None  # [W, 3] where the simplifier put them, seen


def _roots(parent: np.ndarray) -> np.ndarray:
    """The root [N] of every node of a forest given by parents [N] (roots are their own)."""
    root = parent.copy()
    while True:
        up = root[root]
        if np.array_equal(up, root):
            return root
        root = up


@dataclass(frozen=True)
class Attempt:
    """How one simplifier run sees the welded surface. scale [3]: positions are multiplied by
    it (the collapses found are replayed at the real scale); walls: the open border may slide
    along itself (`border_walls`) instead of being locked."""

    aggressiveness: float
    scale: np.ndarray
    walls: bool


def attempts(positions: np.ndarray, free_border: bool) -> list[Attempt]:
    """The simplifier runs `collapse` tries, in order, for welded positions [W, 3]:

    - as they are, at every AGGRESSIVENESS;
    - in the unit cube of their bounding box (each axis scaled to length 1). fast-simplification
      refuses any collapse that leaves a triangle with an angle under 2.6° (|cos| > 0.999), so
      long thin triangles (a cylinder's sides, a fan of slivers on its caps) block every
      collapse; scaled to the cube they are not thin. Its quadrics are then anisotropic,
      which changes which collapses it makes; the survivors' positions are replayed at the
      real scale, and the result measured there (`surface_deviation`);
    - only for a `free_border` primitive (the only one of its mesh, so its border meets no
      other primitive's): both again with the border sliding along itself.
    """
    extent = np.ptp(positions, axis=0)
    cube = np.where(extent > 0, 1.0 / np.where(extent > 0, extent, 1.0), 1.0)
    spaces = [np.ones(3), cube]
    walls = (False, True) if free_border else (False,)
    return [Attempt(a, s, w) for w in walls for s in spaces for a in AGGRESSIVENESS]


def border_walls(positions: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Walls standing on the open border of triangles [T, 3] over positions [W, 3].

    Each border edge (an edge of one triangle) gets a quad of two triangles standing up from
    the surface, over new top vertices [B, 3]: one per border vertex (numbered W, W + 1, ...),
    raised along the mean normal of its border triangles by the mean length of its border
    edges. Given to fast-simplification with the surface, the walls'
    planes join the border vertices' quadrics (Garland and Heckbert's border planes), so a
    border vertex may slide along its border but not off it, and a corner stays put. The tops
    are the new open border, which `preserve_border` locks. Returns (tops, wall triangles
    [2E, 3]); both empty without a border.
    """
    directed = triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    undirected = np.sort(directed, axis=1)
    _, inverse, counts = np.unique(undirected, axis=0, return_inverse=True, return_counts=True)
    border = counts[inverse.ravel()] == 1
    if not border.any():
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    edges = directed[border]  # [E, 2], in their triangle's winding
    face = np.flatnonzero(border) // 3
    a, b, c = (positions[triangles[face, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-30)
    length = np.linalg.norm(positions[edges[:, 1]] - positions[edges[:, 0]], axis=1)
    ends, top = np.unique(edges, return_inverse=True)
    top = top.reshape(-1, 2)
    up = np.zeros((ends.size, 3))
    height = np.zeros(ends.size)
    share = np.zeros(ends.size)
    for side in range(2):
        np.add.at(up, top[:, side], normal)
        np.add.at(height, top[:, side], length)
        np.add.at(share, top[:, side], 1.0)
    up /= np.maximum(np.linalg.norm(up, axis=1, keepdims=True), 1e-30)
    tops = positions[ends] + up * (height / share)[:, None]
    top = top + positions.shape[0]
    walls = np.concatenate(
        [
            np.stack([edges[:, 1], edges[:, 0], top[:, 0]], axis=1),
            np.stack([edges[:, 1], top[:, 0], top[:, 1]], axis=1),
        ]
    )
    return tops, walls


def collapse(
    welded: Welded, target: int, free_border: bool = False, seen: np.ndarray | None = None
) -> Collapsed:
    """Simplify the welded surface to `target` triangles with the first of `attempts` that
    reaches it (within REACHED_REL); the one with the fewest triangles when none does.
    seen [W, 3]: the positions the simplifier chooses its collapses on (the welded ones
    when None, or a posed surface: `posed_collapses`); the survivors' positions are always
    quadric-optimal for the welded ones."""
    target = int(np.clip(target, 0, welded.triangles.shape[0]))
    slack = REACHED_REL * welded.triangles.shape[0]
    best = None
    for attempt in attempts(welded.positions if seen is None else seen, free_border):
        done = _collapse(welded, target, attempt, seen)
        if best is None or done.triangles.shape[0] < best.triangles.shape[0]:
            best = done
        if done.triangles.shape[0] <= target + slack:
            return done
    return best


def _with_walls(
    positions: np.ndarray, triangles: np.ndarray, walls: bool
) -> tuple[np.ndarray, np.ndarray]:
    """The surface fast-simplification is given: with `border_walls` appended, or as it is."""
    if not walls:
        return positions, triangles
    tops, faces = border_walls(positions, triangles)
    return np.concatenate([positions, tops]), np.concatenate([triangles, faces])


def _collapse(
    welded: Welded,
    target: int,
    attempt: Attempt,
    seen: np.ndarray | None = None,
    rounds: int = 3,
) -> Collapsed:
    """One simplifier run (see `attempts`) on the `seen` positions [W, 3] (the welded ones
    when None), scaled by the attempt. Where those are not the welded positions as they
    are, fast-simplification replays the same collapses on the welded positions, which
    places the survivors where the welded surface's quadrics put them. With walls, the
    simplifier counts the wall triangles too: its target is corrected by the surface
    triangles it missed, up to `rounds` runs."""
    import fast_simplification

    size, surface = welded.positions.shape[0], welded.triangles.shape[0]
    as_is = seen is None and np.all(attempt.scale == 1.0)
    seen = welded.positions if seen is None else seen
    points, faces = _with_walls(seen * attempt.scale, welded.triangles, attempt.walls)
    goal = target + faces.shape[0] - surface
    for _ in range(rounds):
        result, kept_faces, collapses = fast_simplification.simplify(
            points,
            faces,
            target_count=max(goal, 1),
            agg=attempt.aggressiveness,
            return_collapses=True,
            preserve_border=True,
        )
        parent = np.arange(points.shape[0])
        if collapses.size:
            parent[collapses[:, 1]] = collapses[:, 0]  # vertex i1 went into vertex i0
        survivor = _roots(parent)
        mapped = survivor[faces]
        kept = (mapped[:, 0] != mapped[:, 1]) & (mapped[:, 1] != mapped[:, 2])
        kept &= mapped[:, 2] != mapped[:, 0]
        alive = np.unique(mapped[kept])  # fast-simplification returns them in this order
        if alive.size != result.shape[0] or int(kept.sum()) != kept_faces.shape[0]:
            raise RuntimeError("fast-simplification's collapses do not match its result")
        if np.any(survivor[:size] >= size):  # the tops are locked: nothing collapses into them
            raise RuntimeError("fast-simplification moved a locked border")
        missed = int(kept[:surface].sum()) - target
        if not attempt.walls or missed <= 0 or len(collapses) == 0:
            break
        goal -= missed
    on_surface = alive < size  # the walls' tops come after
    placed = seen.copy()
    placed[alive[on_surface]] = result[on_surface] / attempt.scale
    positions = welded.positions.copy()
    if as_is:
        positions = placed
    elif len(collapses):
        rest, rest_faces = _with_walls(welded.positions, welded.triangles, attempt.walls)
        replayed, replayed_faces, mapping = fast_simplification.replay_simplification(
            rest, rest_faces, collapses
        )
        if replayed_faces.shape != kept_faces.shape:
            raise RuntimeError("fast-simplification's replay does not match its collapses")
        positions[alive[on_surface]] = replayed[mapping[alive[on_surface]]]
    survivor, mapped, kept = survivor[:size], mapped[:surface], kept[:surface]
    # collapses can fold two triangles onto the same three vertices: keep the first
    turned = np.argmin(mapped, axis=1)[:, None]
    canonical = np.take_along_axis(mapped, (turned + np.arange(3)) % 3, axis=1)
    first = np.zeros(kept.size, bool)
    first[np.unique(row_ids(canonical), return_index=True)[1]] = True
    kept &= first
    return Collapsed(survivor, positions, kept, mapped[kept], placed)


@dataclass(frozen=True)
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
    nearest = _group_firsts(np.lexsort((distance, candidate_slot)), candidate_slot)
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
    best = _group_firsts(np.lexsort((gap, pair_corner)), pair_corner)
    chosen[pair_corner[best]] = pair_candidate[best]
    # new vertices: one per (surviving vertex, chosen wedge), numbered by first use
    ids = row_ids(np.column_stack([corner_vertex, welded.wedge[chosen]]))
    first = first_of(ids, int(ids.max()) + 1 if ids.size else 0)
    order = np.argsort(first)
    renumber = np.empty_like(order)
    renumber[order] = np.arange(order.size)
    first = first[order]
    anchor = welded.first[corner_vertex[first]]
    positions = collapsed.positions[corner_vertex[first]]
    source = chosen[first]
    corners, barycentric = reproject(welded, positions, corner_chart[first], source)
    return Unwelded(renumber[ids].reshape(-1, 3), positions, anchor, source, corners, barycentric)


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
    import scipy.sparse
    import trimesh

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
    best = _group_firsts(np.lexsort((distance, owner)), owner)
    found = moved[owner[best]]
    weights = trimesh.triangles.points_to_barycentric(triangles[best], closest[best])
    weights = np.clip(np.nan_to_num(weights, nan=1.0 / 3), 0.0, None)
    weights /= np.maximum(weights.sum(axis=1, keepdims=True), 1e-30)
    corners[found] = welded.corners[ids[best]]
    barycentric[found] = weights
    return corners, barycentric


@dataclass(frozen=True)
class _Nearby:
    """Dense samples of a mesh's surface in a KD-tree (scipy), each with its triangle [S]."""

    tree: Any
    face: np.ndarray

    @classmethod
    def of(cls, mesh: trimesh.Trimesh, count: int) -> _Nearby:
        """`count` area-weighted samples (seeded) and every triangle's centre."""
        import trimesh
        from scipy.spatial import cKDTree

        dense, face = trimesh.sample.sample_surface(mesh, count, seed=SEED + 1)
        dense = np.concatenate([dense, mesh.triangles_center])
        return cls(cKDTree(dense), np.concatenate([face, np.arange(mesh.faces.shape[0])]))


def _upper_bounds(
    mesh: trimesh.Trimesh, points: np.ndarray, nearby: _Nearby | None = None
) -> np.ndarray:
    """Distance [P] from each point to the triangles of its 4 nearest dense surface samples
    (`nearby`, made with 4 per point when not given): at least the distance to the mesh, and
    close to it."""
    import trimesh

    nearby = nearby or _Nearby.of(mesh, 4 * points.shape[0])
    nearest = nearby.face[nearby.tree.query(points, k=4)[1]]  # [P, 4]
    repeated = np.repeat(points, nearest.shape[1], axis=0)
    closest = trimesh.triangles.closest_point(mesh.triangles[nearest.ravel()], repeated)
    return np.linalg.norm(closest - repeated, axis=1).reshape(points.shape[0], -1).min(axis=1)


def _exact(mesh: trimesh.Trimesh, points: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Exact distance [P] given upper bounds [P]: every triangle whose bounding box meets
    the cube of the bound's half size around the point (the mesh's r-tree) is measured."""
    import trimesh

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
        import trimesh

        self.samples = samples
        self.original = trimesh.Trimesh(positions, triangles, process=False)
        self.points = self._points(self.original)
        self.nearby = _Nearby.of(self.original, 4 * self.points.shape[0])

    def _points(self, mesh: trimesh.Trimesh) -> np.ndarray:
        import trimesh

        random, _ = trimesh.sample.sample_surface(mesh, self.samples, seed=SEED)
        return np.concatenate([random, mesh.vertices[np.unique(mesh.faces)]])

    def to(self, positions: np.ndarray, triangles: np.ndarray, stop_above: float = np.inf) -> float:
        """The largest two-sided distance to the surface (positions [V, 3], triangles); once
        it is above `stop_above`, a distance above it (see `largest_distance`)."""
        import trimesh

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


@dataclass(frozen=True)
class Simplified:
    """A simplified primitive (`Unwelded`) with its deviation from the original: at rest and
    for every morph target at full weight (scene units; the largest), the diagonal of the
    original's bounding box, and, for a skinned primitive, the largest deviation at the
    animated poses relative to the posed primitive's diagonal (None without poses)."""

    result: Unwelded
    deviation: float
    diagonal: float
    posed_deviation_rel: float | None = None


def _skinned(blend: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """Positions [V, 3] moved by per-vertex blended skinning matrices [V, 3, 4]."""
    return np.einsum("vij,vj->vi", blend[..., :3], positions) + blend[..., 3]


def posed_collapses(
    welded: Welded, blend: np.ndarray, target: int, free_border: bool = False
) -> list[Collapsed]:
    """`collapse` the welded surface with its collapses chosen as one animated pose shows it
    (each vertex moved by its blended skinning matrix, blend [W, 3, 4]), so that they fall
    where the posed surface is flat, not only where the rest pose is (an elbow is flat at
    rest and folds when bent). Two placements of the survivors: replayed at rest, and where
    the simplifier put them in the pose, moved back through their blend's inverse (left out
    when a survivor's blend is degenerate)."""
    import dataclasses

    seen = _skinned(blend, welded.positions)
    done = collapse(welded, target, free_border, seen)
    moved = np.unique(done.triangles)
    moved = moved[np.any(done.seen_positions[moved] != seen[moved], axis=1)]  # the rest stay
    linear = blend[moved, :, :3]
    if moved.size and np.linalg.cond(linear).max() > MAX_BLEND_CONDITION:
        return [done]
    offset = done.seen_positions[moved] - blend[moved, :, 3]
    positions = welded.positions.copy()
    positions[moved] = np.linalg.solve(linear, offset[..., None])[..., 0]
    return [done, dataclasses.replace(done, positions=positions)]


def simplify_primitive(
    positions: np.ndarray,
    triangles: np.ndarray,
    weld_key: np.ndarray,
    wedge_key: np.ndarray,
    wedge_values: np.ndarray,
    ratio: float | None,
    max_error_rel: float | None,
    offsets: np.ndarray | None = None,
    poses: np.ndarray | None = None,
    free_border: bool = False,
) -> Simplified | None:
    """Simplify one primitive: positions [V, 3], triangles [T, 3]; the keys as in `weld`.

    ratio: keep this fraction of the triangles; max_error_rel: stop earlier, at the most
    collapses with which the deviation stays within this fraction of the bounding-box
    diagonal (without a ratio: as far as that allows). offsets [K, V, 3]: morph-target
    position offsets; the deviation is the largest of the base surface and every target at
    full weight, each against its own original. poses [P, V, 3, 4]: each vertex's blended
    skinning matrix (sum of weight × joint matrix) at P animated poses; the bound then holds
    at those poses too, relative to the posed diagonal. free_border: the open border may
    slide along itself when locked it stops short of the ratio (see `attempts`; not when
    welded vertices share a position). None when nothing was collapsed.
    """
    diagonal = float(np.linalg.norm(np.ptp(positions[np.unique(triangles)], axis=0)))
    welded = weld(positions, triangles, weld_key, wedge_key)
    total = welded.triangles.shape[0]
    if total == 0 or diagonal == 0.0:
        return None
    shapes = np.zeros((1, *welded.positions.shape))
    if offsets is not None and offsets.size:
        shapes = np.concatenate([shapes, offsets[:, welded.first]])  # equal per welded vertex
    # vertices at one position that did not weld (other skin or morph offsets) leave a
    # border inside the surface: it must stay locked, or it would open
    distinct = np.unique(welded.positions, axis=0).shape[0] == welded.positions.shape[0]
    free_border = free_border and distinct
    samples = sample_count(total)
    deviations = [Deviation(welded.positions + s, welded.triangles, samples) for s in shapes]
    blends = [] if poses is None else list(poses[:, welded.first])  # a welded vertex's skin
    posed = []
    for blend in blends:
        moved = _skinned(blend, welded.positions)
        size = float(np.linalg.norm(np.ptp(moved[np.unique(welded.triangles)], axis=0)))
        posed.append((Deviation(moved, welded.triangles, samples), max(size, 1e-30)))

    def measured(done: Collapsed, bound: float = np.inf) -> tuple[Collapsed, float, float | None]:
        """A collapse, its deviation (scene units) and the largest posed one (relative).
        Once one of them is above `bound` (relative), the rest are not measured and that one
        is only known to be above it: a collapse within the bound is measured exactly."""
        if not done.triangles.size:  # collapsed to nothing
            return done, np.inf, np.inf
        rest = 0.0
        for d, s in zip(deviations, shapes, strict=True):
            rest = max(rest, d.to(done.positions + s, done.triangles, bound * diagonal))
            if rest > bound * diagonal:
                return done, rest, None
        moved = []
        for blend, (d, size) in zip(blends, posed, strict=True):
            moved.append(d.to(_skinned(blend, done.positions), done.triangles, bound * size) / size)
            if moved[-1] > bound:
                break
        return done, rest, max(moved) if moved else None

    def worst(found: tuple[Collapsed, float, float | None]) -> float:
        return max(found[1] / diagonal, found[2] or 0.0)

    def candidates(target: int) -> Iterator[Collapsed]:
        """Collapses to `target` triangles: chosen at rest and, when skinned, at the most
        bent pose (`posed_collapses`)."""
        yield collapse(welded, target, free_border)
        if blends:
            yield from posed_collapses(welded, blends[0], target, free_border)

    def attempt(target: int) -> tuple[Collapsed, float, float | None]:
        """Of the `candidates` that reach the target, the one whose worst deviation, at rest
        or posed, is the smallest. With max_error_rel, the first within it (the others are
        not made), or when none is, one that is not."""
        bound = np.inf if max_error_rel is None else max_error_rel

        def rank(found: tuple[Collapsed, float, float | None]) -> tuple[bool, float]:
            """Those that reach the target first, then the smallest worst deviation."""
            return found[0].triangles.shape[0] > target + REACHED_REL * total, worst(found)

        found = []
        for done in candidates(target):
            found.append(measured(done, bound))
            if np.isfinite(bound) and rank(found[-1]) <= (False, bound):  # reached, within
                break
        return min(found, key=rank)

    def within(found: tuple[Collapsed, float, float | None]) -> bool:
        return worst(found) <= max_error_rel

    lowest = 0 if ratio is None else round(ratio * triangles.shape[0])
    found = attempt(lowest)
    if max_error_rel is not None and not within(found):
        # the largest reduction within the bound, by bisection on the target count
        failed, found = lowest, None
        passed = total
        step = max(1, round(SEARCH_STEP_REL * total))
        while passed - failed > step:
            middle = (failed + passed) // 2
            candidate = attempt(middle)
            if within(candidate):
                passed, found = middle, candidate
            else:
                failed = middle
    if found is None or found[0].kept.all() or not np.isfinite(found[1]):
        return None
    collapsed, distance, posed_rel = found
    return Simplified(unweld(welded, collapsed, wedge_values), distance, diagonal, posed_rel)


# --------------------------------------------------------------------------------------------
# the glTF side: primitives in, primitives out


@dataclass
class PrimitiveReport:
    """What decimation did to one primitive. deviation: the two-sided surface distance
    (`Deviation`) at rest and for every morph target at full weight, the largest, in the
    mesh's own units (scene units unless its node scales it); deviation_rel: that distance
    over the primitive's bounding-box diagonal; posed_deviation_rel: for a skinned primitive,
    the largest at the animated poses, over the posed primitive's diagonal."""

    mesh: int
    primitive: int
    name: str
    status: str  # "decimated" or "unchanged"
    triangles_before: int
    triangles_after: int
    vertices_before: int
    vertices_after: int
    deviation: float = 0.0
    deviation_rel: float = 0.0
    posed_deviation_rel: float | None = None  # skinned: largest at the animated poses
    note: str = ""


@dataclass(frozen=True)
class NewAccessor:
    """Accessor data to write: values [count, components] as stored (storage dtype)."""

    values: np.ndarray
    component_type: int
    normalized: bool = False
    bounds: bool = False  # write min and max
    name: str | None = None


@dataclass(frozen=True)
class NewPrimitive:
    """The accessors of a simplified primitive, by attribute name; targets as in glTF."""

    attributes: dict[str, NewAccessor]
    indices: NewAccessor
    targets: list[dict[str, NewAccessor]]


@dataclass
class Decimation:
    """Simplified primitives by (mesh, primitive) index, a report for every primitive of
    every mesh, and warnings. `apply` writes them into a document."""

    primitives: dict[tuple[int, int], NewPrimitive] = field(default_factory=dict)
    reports: list[PrimitiveReport] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def apply(self, doc: dict[str, Any], buffer_index: int) -> bytes:
        """Point the simplified primitives of `doc` at new accessors whose data goes in a new
        buffer `buffer_index` (returned; the caller adds the buffer). The old accessors stay
        until the repack prunes what is no longer used."""
        writer = _ViewWriter(doc, buffer_index)
        written: dict[int, tuple[dict[str, int], int, list[dict[str, int]]]] = {}
        for (mesh, index), new in self.primitives.items():
            if id(new) not in written:  # primitives with the same data share the result
                written[id(new)] = (
                    {k: writer.add(a, ARRAY_BUFFER) for k, a in new.attributes.items()},
                    writer.add(new.indices, ELEMENT_ARRAY_BUFFER),
                    [{k: writer.add(a, ARRAY_BUFFER) for k, a in t.items()} for t in new.targets],
                )
            attributes, indices, targets = written[id(new)]
            primitive = doc["meshes"][mesh]["primitives"][index]
            primitive["attributes"] = dict(attributes)
            primitive["indices"] = indices
            if targets:
                primitive["targets"] = [dict(t) for t in targets]
        return bytes(writer.data)


class _ViewWriter:
    """Appends accessors to a document, each in its own bufferView of one new buffer.
    Vertex elements are padded to a multiple of 4 bytes (byteStride) as glTF requires."""

    def __init__(self, doc: dict[str, Any], buffer_index: int) -> None:
        self.doc, self.buffer_index, self.data = doc, buffer_index, bytearray()

    def add(self, new: NewAccessor, target: int) -> int:
        values = np.ascontiguousarray(new.values, dtype=COMPONENT_DTYPES[new.component_type])
        count, components = values.shape
        size = values.itemsize * components
        stride = -(-size // 4) * 4 if target == ARRAY_BUFFER else size
        rows = np.zeros((count, stride), np.uint8)
        rows[:, :size] = values.view(np.uint8).reshape(count, size)
        self.data += b"\0" * (-len(self.data) % 4)
        view: dict[str, Any] = {
            "buffer": self.buffer_index,
            "byteOffset": len(self.data),
            "byteLength": rows.nbytes,
            "target": target,
        }
        if stride != size:
            view["byteStride"] = stride
        self.data += rows.tobytes()
        views = self.doc.setdefault("bufferViews", [])
        views.append(view)
        accessor: dict[str, Any] = {
            "bufferView": len(views) - 1,
            "componentType": new.component_type,
            "count": count,
            "type": ACCESSOR_TYPES[components],
        }
        if new.normalized:
            accessor["normalized"] = True
        if new.bounds and count:
            number = float if new.component_type == FLOAT else int
            accessor["min"] = [number(v) for v in values.min(axis=0)]
            accessor["max"] = [number(v) for v in values.max(axis=0)]
        if new.name:
            accessor["name"] = new.name
        accessors = self.doc.setdefault("accessors", [])
        accessors.append(accessor)
        return len(accessors) - 1


def primitive_triangles(gltf: dict[str, Any], primitive: dict[str, Any]) -> int:
    """Triangles a primitive draws (TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN; else 0)."""
    accessors = gltf.get("accessors", [])
    if "indices" in primitive:
        count = accessors[primitive["indices"]]["count"]
    elif "POSITION" in primitive.get("attributes", {}):
        count = accessors[primitive["attributes"]["POSITION"]]["count"]
    else:
        return 0
    mode = primitive.get("mode", TRIANGLES)
    if mode == TRIANGLES:
        return count // 3
    return max(count - 2, 0) if mode in (5, 6) else 0


def triangle_count(gltf: dict[str, Any]) -> int:
    """Triangles of every primitive of every mesh (each mesh counted once)."""
    return sum(
        primitive_triangles(gltf, p)
        for mesh in gltf.get("meshes", [])
        for p in mesh.get("primitives", [])
    )


def _vertex_count(gltf: dict[str, Any], primitive: dict[str, Any]) -> int:
    return gltf["accessors"][primitive["attributes"]["POSITION"]]["count"]


def _unsupported(gltf: dict[str, Any], primitive: dict[str, Any]) -> str:
    """Why a primitive passes through unchanged ('' when it can be simplified)."""
    mode = primitive.get("mode", TRIANGLES)
    if mode != TRIANGLES:
        return f"not a triangle list (mode {mode})"
    if "POSITION" not in primitive.get("attributes", {}):
        return "has no POSITION"
    unknown = set(primitive.get("extensions", {})) - KNOWN_PRIMITIVE_EXTENSIONS
    if unknown:
        return f"uses {', '.join(sorted(unknown))}"
    if primitive_triangles(gltf, primitive) < MIN_TRIANGLES:
        return f"fewer than {MIN_TRIANGLES} triangles"
    return ""


@dataclass(frozen=True)
class _Stored:
    """A primitive's accessors, read: raw [V, C] as stored and decoded float [V, C]."""

    accessor: dict[str, Any]
    raw: np.ndarray
    decoded: np.ndarray


def _read(asset: Asset, index: int, count: int) -> _Stored:
    stored = _Stored(
        asset.gltf["accessors"][index],
        read_accessor(asset, index, raw=True),
        read_accessor(asset, index),
    )
    if stored.raw.shape[0] != count:
        raise AssetError(
            asset.path, f"accessor {index} has {stored.raw.shape[0]} elements, not {count}"
        )
    return stored


def _numbered(attributes: dict[str, _Stored], prefix: str) -> list[str]:
    names = [n for n in attributes if n.startswith(prefix) and n[len(prefix) :].isdigit()]
    return sorted(names, key=lambda n: int(n[len(prefix) :]))


def _influence_key(attributes: dict[str, _Stored]) -> np.ndarray:
    """Skin influences as sorted codes [V, K]: joint and weight (to WEIGHT_QUANTUM), zero
    for a zero weight, so vertices with the same influences in another order agree."""
    pairs = list(
        zip(_numbered(attributes, "JOINTS_"), _numbered(attributes, "WEIGHTS_"), strict=False)
    )
    count = next(iter(attributes.values())).raw.shape[0]
    if not pairs:
        return np.zeros((count, 0), np.int64)
    joints = np.concatenate([attributes[j].raw.astype(np.int64) for j, _ in pairs], axis=1)
    weights = np.concatenate([attributes[w].decoded for _, w in pairs], axis=1)
    quanta = np.round(weights / WEIGHT_QUANTUM).astype(np.int64)
    return np.sort(np.where(quanta > 0, (joints << 20) | quanta, 0), axis=1)


def _is_skin(name: str) -> bool:
    return name.startswith(("JOINTS_", "WEIGHTS_"))


def _encode(values: np.ndarray, component_type: int, normalized: bool) -> np.ndarray:
    """Float values [V, C] in a component type's storage dtype (spec rounding, clipped)."""
    dtype = COMPONENT_DTYPES[component_type]
    if component_type == FLOAT:
        return values.astype(dtype)
    scale = NORMALIZED_DIVISOR[component_type] if normalized else 1.0
    info = np.iinfo(dtype)
    return np.clip(np.round(values * scale), info.min, info.max).astype(dtype)


def _weights(sets: list[_Stored], rows: np.ndarray) -> list[np.ndarray]:
    """The weights of `rows` over all WEIGHTS_n sets, renormalized to sum 1 and encoded as
    each set stores them. Normalized integers are rounded by largest remainder, so their
    integer sum is exactly the type's maximum."""
    widths = [s.raw.shape[1] for s in sets]
    weights = np.concatenate([s.decoded[rows] for s in sets], axis=1)
    total = weights.sum(axis=1, keepdims=True)
    weights = np.where(total > 0, weights / np.where(total > 0, total, 1.0), weights)
    types = {(s.accessor["componentType"], bool(s.accessor.get("normalized"))) for s in sets}
    kind = next(iter(types))
    if len(types) == 1 and kind[0] in NORMALIZED_DIVISOR and kind[1]:
        divisor = NORMALIZED_DIVISOR[kind[0]]
        scaled = weights * divisor
        units = np.floor(scaled)
        missing = np.where(total[:, 0] > 0, divisor - units.sum(axis=1), 0).astype(np.int64)
        rank = np.argsort(np.argsort(units - scaled, axis=1, kind="stable"), axis=1)
        units += rank < missing[:, None]
        encoded = [units.astype(COMPONENT_DTYPES[kind[0]])]
    else:
        encoded = [weights]
    flat = np.concatenate(encoded, axis=1)
    parts, start = [], 0
    for stored, width in zip(sets, widths, strict=True):
        block = flat[:, start : start + width]
        if block.dtype.kind == "f":
            block = _encode(
                block, stored.accessor["componentType"], bool(stored.accessor.get("normalized"))
            )
        parts.append(block)
        start += width
    return parts


def _new(stored: _Stored, values: np.ndarray, bounds: bool | None = None) -> NewAccessor:
    accessor = stored.accessor
    return NewAccessor(
        values,
        accessor["componentType"],
        bool(accessor.get("normalized", False)),
        ("min" in accessor and "max" in accessor) if bounds is None else bounds,
        accessor.get("name"),
    )


def _interpolated(
    name: str, stored: _Stored, result: Unwelded, offsets: bool = False
) -> np.ndarray:
    """An attribute's values [V', C] for the new vertices, in its own storage type: for
    INTERPOLATED attributes, blended at each vertex's place on its chart (`reproject`;
    normals and tangent directions renormalized unless they are morph-target `offsets`, a
    tangent's handedness from the source), everything else copied from the source vertex."""
    if result.corners is None or not name.startswith(INTERPOLATED):
        return stored.raw[result.source]
    moved = np.flatnonzero(np.any(result.corners != result.source[:, None], axis=1))
    values = stored.raw[result.source]
    if not moved.size:
        return values
    blended = np.einsum(
        "vk,vkc->vc", result.barycentric[moved], stored.decoded[result.corners[moved]]
    )
    if name in ("NORMAL", "TANGENT") and not offsets:
        length = np.linalg.norm(blended[:, :3], axis=1, keepdims=True)
        fallback = stored.decoded[result.source[moved], :3]
        blended[:, :3] = np.where(
            length > 1e-12, blended[:, :3] / np.maximum(length, 1e-30), fallback
        )
    if name == "TANGENT" and stored.decoded.shape[1] == 4:
        blended[:, 3] = stored.decoded[result.source[moved], 3]
    accessor = stored.accessor
    values[moved] = _encode(blended, accessor["componentType"], bool(accessor.get("normalized")))
    return values


def _new_primitive(
    attributes: dict[str, _Stored], targets: list[dict[str, _Stored]], result: Unwelded
) -> NewPrimitive:
    """The accessors of a simplified primitive: POSITION the new positions, skin influences
    and morph position offsets from the anchor vertex, everything else `_interpolated`."""
    anchor = result.anchor
    new: dict[str, NewAccessor] = {}
    for name, stored in attributes.items():
        if name == "POSITION":
            accessor = stored.accessor
            values = _encode(
                result.positions, accessor["componentType"], bool(accessor.get("normalized"))
            )
            new[name] = _new(stored, values, bounds=True)
        elif name.startswith("JOINTS_"):
            new[name] = _new(stored, stored.raw[anchor])
        elif not name.startswith("WEIGHTS_"):
            new[name] = _new(stored, _interpolated(name, stored, result))
    weight_names = _numbered(attributes, "WEIGHTS_")
    if weight_names:
        encoded = _weights([attributes[n] for n in weight_names], anchor)
        for name, values in zip(weight_names, encoded, strict=True):
            new[name] = _new(attributes[name], values)
    new = {name: new[name] for name in attributes if name in new}  # the original order
    morphs = [
        {
            name: _new(
                stored,
                stored.raw[anchor]
                if name == "POSITION"
                else _interpolated(name, stored, result, offsets=True),
                name == "POSITION" or None,
            )
            for name, stored in target.items()
        }
        for target in targets
    ]
    flat = result.triangles.ravel()
    wide = flat.size and int(flat.max()) >= 0xFFFF  # 65535 is the restart value, not an index
    indices = NewAccessor(
        flat.astype(np.uint32 if wide else np.uint16)[:, None],
        UNSIGNED_INT if wide else UNSIGNED_SHORT,
    )
    return NewPrimitive(new, indices, morphs)


def _blends(attributes: dict[str, _Stored], joint_matrices: np.ndarray) -> np.ndarray:
    """Each vertex's blended skinning matrix [P, V, 3, 4] at P poses: the sum over its
    influences of weight (normalized to sum 1) × joint matrix [P, J, 4, 4]."""
    pairs = list(
        zip(_numbered(attributes, "JOINTS_"), _numbered(attributes, "WEIGHTS_"), strict=False)
    )
    joints = np.concatenate([attributes[j].raw.astype(np.int64) for j, _ in pairs], axis=1)
    weights = np.concatenate([attributes[w].decoded for _, w in pairs], axis=1)
    weights = weights / np.maximum(weights.sum(axis=1, keepdims=True), 1e-12)
    joints = np.clip(joints, 0, joint_matrices.shape[1] - 1)
    return np.einsum("vk,pvkij->pvij", weights, joint_matrices[:, joints, :3, :])


def _simplify_stored(
    asset: Asset,
    primitive: dict[str, Any],
    ratio: float | None,
    max_error_rel: float | None,
    joint_matrices: np.ndarray | None = None,
    free_border: bool = False,
) -> tuple[NewPrimitive, Simplified] | None:
    """Read one primitive, simplify it, and build its new accessors (None: unchanged).
    joint_matrices [P, J, 4, 4]: its skin's joint matrices at P animated poses; free_border
    as in `simplify_primitive`."""
    gltf = asset.gltf
    count = _vertex_count(gltf, primitive)
    attributes = {n: _read(asset, i, count) for n, i in primitive["attributes"].items()}
    targets = [
        {n: _read(asset, i, count) for n, i in t.items()} for t in primitive.get("targets", [])
    ]
    if "indices" in primitive:
        flat = read_accessor(asset, primitive["indices"], raw=True).ravel().astype(np.int64)
    else:
        flat = np.arange(count, dtype=np.int64)
    if flat.size and (flat.max() >= count or flat.min() < 0):
        raise AssetError(asset.path, "primitive indices point past its vertices")
    triangles = flat[: flat.size - flat.size % 3].reshape(-1, 3)
    positions = attributes["POSITION"].decoded[:, :3]
    diagonal = float(np.linalg.norm(np.ptp(positions[np.unique(triangles)], axis=0)))
    grid = WELD_TOLERANCE_REL * diagonal if diagonal > 0 else 1.0
    weld_key = [np.round(positions / grid).astype(np.int64), _influence_key(attributes)]
    weld_key += [
        np.round(t["POSITION"].decoded / grid).astype(np.int64) for t in targets if "POSITION" in t
    ]
    wedge_names = [n for n in attributes if n != "POSITION" and not _is_skin(n)]
    wedge_key = [attributes[n].raw for n in wedge_names]
    wedge_key += [s.raw for t in targets for n, s in t.items() if n != "POSITION"]
    wedge_values = [attributes[n].decoded for n in wedge_names] or [np.zeros((count, 1))]
    simplified = simplify_primitive(
        positions,
        triangles,
        np.concatenate(
            [k.reshape(count, -1).view(np.uint8).reshape(count, -1) for k in weld_key], axis=1
        ),
        np.concatenate(
            [np.ascontiguousarray(k).view(np.uint8).reshape(count, -1) for k in wedge_key]
            or [np.zeros((count, 1), np.uint8)],
            axis=1,
        ),
        np.concatenate(wedge_values, axis=1),
        ratio,
        max_error_rel,
        np.stack([t["POSITION"].decoded for t in targets if "POSITION" in t])
        if any("POSITION" in t for t in targets)
        else None,
        None
        if joint_matrices is None or "JOINTS_0" not in attributes
        else _blends(attributes, joint_matrices),
        free_border,
    )
    if simplified is None:
        return None
    return _new_primitive(attributes, targets, simplified.result), simplified


def check_options(ratio: float | None, max_error_rel: float | None) -> None:
    """Raise ValueError unless 0 < ratio ≤ 1 and max_error_rel ≥ 0 (each may be None)."""
    if ratio is not None and not (isinstance(ratio, int | float) and 0.0 < ratio <= 1.0):
        raise ValueError(f"decimate must be in (0, 1], not {ratio!r}")
    if max_error_rel is not None and not (
        isinstance(max_error_rel, int | float) and 0.0 <= max_error_rel < float("inf")
    ):
        raise ValueError(f"decimate_error must be a non-negative number, not {max_error_rel!r}")


def animated_poses(
    asset: Asset, parents: np.ndarray, animations: list[int], count: int = POSES
) -> np.ndarray:
    """Every node's world matrix [P, N, 4, 4] at the P ≤ count most bent frames of the given
    animations: per animation the frame whose skin joints turn farthest, in total, from
    their rest rotations; then those frames, most bent first. Skinned primitives are
    measured there (`decimate_asset`)."""
    gltf = asset.gltf
    rest = rest_transforms(gltf)
    joints = skin_joints(gltf)
    if not joints.size or not animations:
        return np.zeros((0, len(gltf.get("nodes", [])), 4, 4))
    unit = rest.rotation[0, joints] / np.linalg.norm(rest.rotation[0, joints], axis=1)[:, None]
    found = []
    for index in animations:
        animation = gltf["animations"][index]
        samplers = read_samplers(asset, animation)
        frames = frame_grid([s.times for s in samplers.values()])
        local = local_transforms(gltf, samplers, channels(animation), frames)
        turned = local.rotation[:, joints]
        turned = turned / np.linalg.norm(turned, axis=2, keepdims=True)
        cosine = np.clip(np.abs(np.einsum("fjc,jc->fj", turned, unit)), 0.0, 1.0)
        bend = (2 * np.arccos(cosine)).sum(axis=1)
        frame = int(np.argmax(bend))
        found.append((float(bend[frame]), index, local, frame))
    found.sort(key=lambda f: -f[0])
    chosen = found[:count]
    local = LocalTransforms(
        np.concatenate([f[2].translation[f[3] : f[3] + 1] for f in chosen]),
        np.concatenate([f[2].rotation[f[3] : f[3] + 1] for f in chosen]),
        np.concatenate([f[2].scale[f[3] : f[3] + 1] for f in chosen]),
    )
    return world_matrices(asset, local, parents)


def _mesh_skins(gltf: dict[str, Any]) -> dict[int, int]:
    """The skin each mesh is drawn with (the first node that skins it)."""
    found: dict[int, int] = {}
    for node in gltf.get("nodes", []):
        if "mesh" in node and "skin" in node:
            found.setdefault(node["mesh"], node["skin"])
    return found


def decimate_asset(
    asset: Asset,
    ratio: float | None = None,
    max_error_rel: float | None = None,
    world: np.ndarray | None = None,
) -> Decimation:
    """Simplify every triangle primitive of `asset` (see `simplify_primitive` for ratio and
    max_error_rel). world [P, N, 4, 4]: every node's world matrix at P animated poses
    (`animated_poses`): skinned primitives are measured there too. Primitives that are not
    triangle lists, have fewer than MIN_TRIANGLES triangles, use an extension that may hold
    geometry, or cannot be read pass through unchanged (the last with a warning)."""
    gltf = asset.gltf
    done = Decimation()
    cache: dict[str, tuple[NewPrimitive, Simplified] | None] = {}
    skins = _mesh_skins(gltf) if world is not None and len(world) else {}
    matrices: dict[int, np.ndarray] = {}
    if skins:
        try:
            inverse_binds, joints = skin_data(asset)
            matrices = {s: world[:, joints[s]] @ inverse_binds[s] for s in set(skins.values())}
        except (AssetError, ValueError) as exc:
            done.warnings.append(f"the skins cannot be posed ({exc}); measured at rest")
    for mesh_index, mesh in enumerate(gltf.get("meshes", [])):
        name = mesh.get("name") or f"mesh {mesh_index}"
        skin = skins.get(mesh_index) if matrices else None
        for index, primitive in enumerate(mesh.get("primitives", [])):
            triangles = primitive_triangles(gltf, primitive)
            vertices = (
                _vertex_count(gltf, primitive)
                if "POSITION" in primitive.get("attributes", {})
                else 0
            )
            report = PrimitiveReport(
                mesh_index, index, name, "unchanged", triangles, triangles, vertices, vertices
            )
            done.reports.append(report)
            report.note = _unsupported(gltf, primitive)
            if report.note:
                continue
            free_border = len(mesh["primitives"]) == 1
            key = json.dumps(
                [
                    primitive["attributes"],
                    primitive.get("indices"),
                    primitive.get("targets"),
                    skin,
                    free_border,
                ],
                sort_keys=True,
            )
            try:
                if key not in cache:
                    cache[key] = _simplify_stored(
                        asset,
                        primitive,
                        ratio,
                        max_error_rel,
                        matrices.get(skin),
                        free_border,
                    )
            except AssetError as exc:
                report.note = f"cannot be read ({exc.problem})"
                done.warnings.append(f"{name} primitive {index} {report.note}; left unchanged")
                continue
            except RuntimeError as exc:  # the simplifier's result did not check out
                report.note = str(exc)
                done.warnings.append(f"{name} primitive {index}: {exc}; left unchanged")
                continue
            if cache[key] is None:
                report.note = (
                    "no collapse keeps the surface from folding"
                    if max_error_rel is None
                    else "no collapse stays within the error bound"
                )
                continue
            new, simplified = cache[key]
            done.primitives[(mesh_index, index)] = new
            report.status = "decimated"
            report.triangles_after = int(simplified.result.triangles.shape[0])
            report.vertices_after = int(simplified.result.positions.shape[0])
            report.deviation = simplified.deviation
            report.deviation_rel = simplified.deviation / simplified.diagonal
            report.posed_deviation_rel = simplified.posed_deviation_rel
    return done
