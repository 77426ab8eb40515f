"""Step 2 of decimating a primitive: collapse edges of the welded surface.

fast-simplification's quadric edge collapse (Forstmann's Fast Quadric Mesh Simplification) on
the welded surface, with its collapse history. Open borders are locked (`preserve_border`):
an open border of a primitive is often where it meets another one (a head on a neck) or
where vertices with other skin influences touch it, and moving it would open a crack. Each
welded vertex follows its collapses to the vertex that survives; that vertex takes
fast-simplification's quadric-optimal position. Collapses that fold two triangles onto the
same three vertices, same winding, keep one. When that stops short of the target,
`attempts` lists the next tries: the bounding box's unit cube (long thin triangles block
every collapse otherwise) and, for the only primitive of its mesh, borders that slide along
themselves (`border_walls`).
"""

from __future__ import annotations

from dataclasses import dataclass

import fast_simplification
import numpy as np

from .weld import Welded, row_ids

# fast-simplification's aggressiveness, tried in this order: lower is closer to collapsing
# the cheapest edge first, but can stall before the target; the first that reaches it is
# kept. Against its default 7 alone, at half the triangles of the real assets: CesiumMan
# 0.09% → 0.01% of its size at rest (2.1% → 1.3% posed), RobotExpressive's worst part
# 13.7% → 6.8%.
AGGRESSIVENESS = (3.0, 5.0, 7.0)
REACHED_REL = 0.02  # a target is reached within 2% of its triangles


@dataclass(frozen=True, eq=False)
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


@dataclass(frozen=True, eq=False)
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


@dataclass(frozen=True, eq=False)
class _Run:
    """One fast-simplification run on points [N, 3] and faces [F, 3]: result [A, 3] (the
    surviving points, in the order of `alive` [A]), kept_faces [F', 3] (its faces),
    collapses [C, 2] (vertex i1 went into vertex i0), survivor [N] (the point each one
    collapsed into), mapped [F, 3] (the faces over survivors) and kept [F] (not degenerate)."""

    result: np.ndarray
    kept_faces: np.ndarray
    collapses: np.ndarray
    survivor: np.ndarray
    mapped: np.ndarray
    kept: np.ndarray
    alive: np.ndarray


def _run(
    points: np.ndarray, faces: np.ndarray, goal: int, aggressiveness: float, size: int
) -> _Run:
    """fast-simplification to `goal` triangles with locked borders, its collapse history
    followed to every survivor and checked against its result. size: points after the first
    `size` (the walls' tops) must not take in any collapse."""
    result, kept_faces, collapses = fast_simplification.simplify(
        points,
        faces,
        target_count=max(goal, 1),
        agg=aggressiveness,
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
    return _Run(result, kept_faces, collapses, survivor, mapped, kept, alive)


def _replayed(welded: Welded, attempt: Attempt, run: _Run, moved: np.ndarray) -> np.ndarray:
    """Welded positions [W, 3] with the survivors `moved` [M] placed where
    fast-simplification's replay of the run's collapses on the welded positions (at the real
    scale) puts them."""
    positions = welded.positions.copy()
    if not len(run.collapses):
        return positions
    rest, rest_faces = _with_walls(welded.positions, welded.triangles, attempt.walls)
    replayed, replayed_faces, mapping = fast_simplification.replay_simplification(
        rest, rest_faces, run.collapses
    )
    if replayed_faces.shape != run.kept_faces.shape:
        raise RuntimeError("fast-simplification's replay does not match its collapses")
    positions[moved] = replayed[mapping[moved]]
    return positions


def _first_of_folds(mapped: np.ndarray) -> np.ndarray:
    """Which triangles [T, 3] are the first with their three vertices in their winding:
    collapses can fold two triangles onto the same ones, and only the first is kept."""
    turned = np.argmin(mapped, axis=1)[:, None]
    canonical = np.take_along_axis(mapped, (turned + np.arange(3)) % 3, axis=1)
    first = np.zeros(mapped.shape[0], bool)
    first[np.unique(row_ids(canonical), return_index=True)[1]] = True
    return first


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
    size, surface = welded.positions.shape[0], welded.triangles.shape[0]
    as_is = seen is None and np.all(attempt.scale == 1.0)
    seen = welded.positions if seen is None else seen
    points, faces = _with_walls(seen * attempt.scale, welded.triangles, attempt.walls)
    goal = target + faces.shape[0] - surface
    for _ in range(rounds):
        run = _run(points, faces, goal, attempt.aggressiveness, size)
        missed = int(run.kept[:surface].sum()) - target
        if not attempt.walls or missed <= 0 or len(run.collapses) == 0:
            break
        goal -= missed
    moved = run.alive[run.alive < size]  # the walls' tops come after
    placed = seen.copy()
    placed[moved] = run.result[run.alive < size] / attempt.scale
    positions = placed if as_is else _replayed(welded, attempt, run, moved)
    mapped = run.mapped[:surface]
    kept = run.kept[:surface] & _first_of_folds(mapped)
    return Collapsed(run.survivor[:size], positions, kept, mapped[kept], placed)
