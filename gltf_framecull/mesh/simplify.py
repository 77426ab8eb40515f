"""One primitive simplified within its error bound: weld, collapse, unweld, measured.

A skinned primitive is also collapsed as its most bent pose shows it (`posed_collapses`);
`simplify_primitive` keeps whichever candidate deviates least at rest and posed, and with an
error bound searches the largest reduction within it (`_Search`). `simplify_stored` does
this for a glTF primitive, from its accessors to its new ones.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..anim.pose import transform_points
from ..gltf.document import Asset
from .collapse import REACHED_REL, Collapsed, collapse
from .deviation import Deviation, sample_count
from .primitive_io import (
    NewPrimitive,
    blends,
    new_primitive,
    read_primitive,
    wedges_of,
    weld_key_of,
)
from .unweld import Unwelded, unweld
from .weld import Welded, weld

MAX_BLEND_CONDITION = 1e6  # a blended skinning matrix worse conditioned is not inverted
SEARCH_STEP_REL = 0.02  # decimate_error: target counts are searched to 2% of the triangles

# a candidate collapse measured: (it, its deviation in scene units, the largest posed one
# relative to the posed diagonal, or None without poses)
Found = tuple[Collapsed, float, float | None]


@dataclass(frozen=True, eq=False)
class Simplified:
    """A simplified primitive (`Unwelded`) with its deviation from the original: at rest and
    for every morph target at full weight (scene units; the largest), the diagonal of the
    original's bounding box, and, for a skinned primitive, the largest deviation at the
    animated poses relative to the posed primitive's diagonal (None without poses)."""

    result: Unwelded
    deviation: float
    diagonal: float
    posed_deviation_rel: float | None = None


def posed_collapses(
    welded: Welded, blend: np.ndarray, target: int, free_border: bool = False
) -> list[Collapsed]:
    """`collapse` the welded surface with its collapses chosen as one animated pose shows it
    (each vertex moved by its blended skinning matrix, blend [W, 3, 4]), so that they fall
    where the posed surface is flat, not only where the rest pose is (an elbow is flat at
    rest and folds when bent). Two placements of the survivors: replayed at rest, and where
    the simplifier put them in the pose, moved back through their blend's inverse (left out
    when a survivor's blend is degenerate)."""
    seen = transform_points(blend, welded.positions)
    done = collapse(welded, target, free_border, seen)
    moved = np.unique(done.triangles)
    moved = moved[np.any(done.seen_positions[moved] != seen[moved], axis=1)]  # the rest stay
    linear = blend[moved, :, :3]
    if moved.size and np.linalg.cond(linear).max() > MAX_BLEND_CONDITION:
        return [done]
    offset = done.seen_positions[moved] - blend[moved, :, 3]
    positions = welded.positions.copy()
    positions[moved] = np.linalg.solve(linear, offset[..., None])[..., 0]
    return [done, replace(done, positions=positions)]


@dataclass(frozen=True, eq=False)
class _Search:
    """The candidate collapses of one welded primitive, measured against its original.

    diagonal: the original's bounding-box diagonal (scene units); total: its welded
    triangles; shapes [1 + K, W, 3]: zero and every morph target's position offsets, all
    measured by one `Deviation` (rest, every target at full weight); blends: each
    pose's blended skinning matrices [W, 3, 4], with the posed `Deviation` and posed
    diagonal each.
    """

    welded: Welded
    diagonal: float
    free_border: bool
    max_error_rel: float | None
    shapes: np.ndarray
    deviation: Deviation
    blends: list[np.ndarray]
    posed: list[tuple[Deviation, float]]

    @classmethod
    def of(
        cls,
        welded: Welded,
        diagonal: float,
        offsets: np.ndarray | None,
        poses: np.ndarray | None,
        free_border: bool,
        max_error_rel: float | None,
    ) -> _Search:
        """The search of `simplify_primitive` (its offsets, poses and free_border)."""
        shapes = np.zeros((1, *welded.positions.shape))
        if offsets is not None and offsets.size:
            shapes = np.concatenate([shapes, offsets[:, welded.first]])  # equal per welded vertex
        # vertices at one position that did not weld (other skin or morph offsets) leave a
        # border inside the surface: it must stay locked, or it would open
        distinct = np.unique(welded.positions, axis=0).shape[0] == welded.positions.shape[0]
        samples = sample_count(welded.triangles.shape[0])
        deviation = Deviation(welded.positions, welded.triangles, samples, shapes)
        blends = [] if poses is None else list(poses[:, welded.first])  # a welded vertex's skin
        posed = []
        for blend in blends:
            moved = transform_points(blend, welded.positions)
            size = float(np.linalg.norm(np.ptp(moved[np.unique(welded.triangles)], axis=0)))
            posed.append((Deviation(moved, welded.triangles, samples), max(size, 1e-30)))
        free = free_border and distinct
        return cls(welded, diagonal, free, max_error_rel, shapes, deviation, blends, posed)

    @property
    def total(self) -> int:
        """The welded primitive's triangles."""
        return self.welded.triangles.shape[0]

    def measured(self, done: Collapsed, bound: float = np.inf) -> Found:
        """A collapse, its deviation (scene units) and the largest posed one (relative).
        Once one of them is above `bound` (relative), the rest are not measured and that one
        is only known to be above it: a collapse within the bound is measured exactly."""
        if not done.triangles.size:  # collapsed to nothing
            return done, np.inf, np.inf
        if not np.isfinite(done.positions[done.triangles]).all():
            return done, np.inf, np.inf  # the simplifier's quadrics failed (degenerate faces)
        limit = bound * self.diagonal
        rest = self.deviation.to(done.positions, done.triangles, limit)
        if rest > limit:
            return done, rest, None
        moved = []
        for blend, (d, size) in zip(self.blends, self.posed, strict=True):
            posed = transform_points(blend, done.positions)
            moved.append(d.to(posed, done.triangles, bound * size) / size)
            if moved[-1] > bound:
                break
        return done, rest, max(moved) if moved else None

    def worst(self, found: Found) -> float:
        """The larger of a candidate's relative deviations, at rest and posed."""
        return max(found[1] / self.diagonal, found[2] or 0.0)

    def within(self, found: Found) -> bool:
        """Whether a candidate is within max_error_rel."""
        return self.worst(found) <= self.max_error_rel

    def candidates(self, target: int) -> Iterator[Collapsed]:
        """Collapses to `target` triangles: chosen at rest and, when skinned, at the most
        bent pose (`posed_collapses`)."""
        yield collapse(self.welded, target, self.free_border)
        if self.blends:
            yield from posed_collapses(self.welded, self.blends[0], target, self.free_border)

    def rank(self, found: Found, target: int) -> tuple[bool, float]:
        """Those that reach the target first, then the smallest worst deviation."""
        reached = found[0].triangles.shape[0] <= target + REACHED_REL * self.total
        return not reached, self.worst(found)

    def attempt(self, target: int) -> Found:
        """Of the `candidates` that reach the target, the one whose worst deviation, at rest
        or posed, is the smallest. With max_error_rel, the first within it (the others are
        not made), or when none is, one that is not."""
        bound = np.inf if self.max_error_rel is None else self.max_error_rel
        found = []
        for done in self.candidates(target):
            found.append(self.measured(done, bound))
            if np.isfinite(bound) and self.rank(found[-1], target) <= (False, bound):
                break  # reached, within
        return min(found, key=lambda f: self.rank(f, target))

    def bisect(self, failed: int) -> Found | None:
        """The largest reduction within max_error_rel, by bisection on the target count from
        `failed` (a target count whose attempt is not within it); None when none is."""
        found, passed = None, self.total
        step = max(1, round(SEARCH_STEP_REL * self.total))
        while passed - failed > step:
            middle = (failed + passed) // 2
            candidate = self.attempt(middle)
            if self.within(candidate):
                passed, found = middle, candidate
            else:
                failed = middle
        return found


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
    if welded.triangles.shape[0] == 0 or diagonal == 0.0:
        return None
    search = _Search.of(welded, diagonal, offsets, poses, free_border, max_error_rel)
    lowest = 0 if ratio is None else round(ratio * triangles.shape[0])
    found: Found | None = search.attempt(lowest)
    if max_error_rel is not None and not search.within(found):
        found = search.bisect(lowest)
    if found is None or found[0].kept.all() or not np.isfinite(found[1]):
        return None
    collapsed, distance, posed_rel = found
    return Simplified(unweld(welded, collapsed, wedge_values), distance, diagonal, posed_rel)


def simplify_stored(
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
    read = read_primitive(asset, primitive)
    wedge_key, wedge_values = wedges_of(read)
    poses = None
    if joint_matrices is not None and read.skinned:
        poses = blends(read.attributes, joint_matrices)
    simplified = simplify_primitive(
        read.positions,
        read.triangles,
        weld_key_of(read),
        wedge_key,
        wedge_values,
        ratio,
        max_error_rel,
        read.offsets,
        poses,
        free_border,
    )
    if simplified is None:
        return None
    return new_primitive(read.attributes, read.targets, simplified.result), simplified
