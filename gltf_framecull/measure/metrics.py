"""Errors of a result against the original, measured the way a runtime plays the files.

Both assets are evaluated with the project's one sampler (`anim.sample`, every sampler of
an animation at once through `anim.stack`), one FK (`anim.pose.world_matrices`) and one
skinning: the original's animation and the written file's animation with the same index, at
every frame of the original and at the times between frames (`evaluation_times`).

A pose is what the probes see (`Posed`): the matrix of every bone that moves static probe
points alone (their error comes from the matrix change, measure/bones.py) and the positions
of the probes that morph or blend. `AnimationEvaluator` also answers the selection's
question "what error does removing this frame cost?" (`span_error`), vectorized over every
candidate's span and every probe point.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..anim.pose import joint_positions, tracked_nodes, world_matrices
from ..anim.quantize import quantized as quantized_values
from ..anim.quantize import stored_values
from ..anim.quaternion import normalize, slerp
from ..anim.sample import (
    Sampler,
    channels,
    evaluation_parts,
    frame_grid,
    read_samplers,
    subdivide,
)
from ..anim.select import span_rows
from ..anim.stack import ChannelStack, Stacked
from ..gltf.document import Asset
from ..gltf.scene import node_parents
from .bones import BonePoints, largest_errors
from .groups import bone_points, position_probes
from .probes import Probes

ROW_FLOATS = 1 << 22  # floats of pose data evaluated at once (bounds memory)
CACHE_BYTES = 1 << 29  # cache the original's poses up to this size
POSES_KEY = "poses"  # Asset.decoded[POSES_KEY]: {(animation, renormalize): (times, probes, Posed)}


@dataclass(frozen=True)
class PointError:
    """Error of one animation over a set of points (joints or probe points), scene units.

    times: [T] the original frames and the times between them (s); per_time: [T] the largest
    distance over the points at each time; maximum: its largest value.
    """

    times: np.ndarray
    per_time: np.ndarray
    maximum: float
    joint_maximum: float = 0.0  # the largest distance of the tracked joints (vertex_error)


@dataclass(frozen=True)
class Posed:
    """What the probes see at R times: bone matrices [R, B, 3, 4] (bones.BonePoints) and
    the positions [R, P, 3] of the probes measured as positions (probes.position_probes);
    joints: [R, J, 3] the world positions of the tracked nodes (`anim.pose.tracked_nodes`)."""

    bones: np.ndarray
    points: np.ndarray
    joints: np.ndarray

    def take(self, rows: np.ndarray | slice, joints: bool = True) -> Posed:
        """The poses at some rows (joints=False: without the tracked joints)."""
        tracked = self.joints[rows] if joints else self.joints[:0]
        return Posed(self.bones[rows], self.points[rows], tracked)


def evaluation_times(asset: Asset, animation_index: int) -> np.ndarray:
    """The original frames of an animation and the times between them (s): the midpoints
    [2F − 1], or SPLINE_PARTS per interval for a CUBICSPLINE animation (`evaluation_parts`)."""
    animation = asset.gltf["animations"][animation_index]
    samplers = read_samplers(asset, animation).values()
    frames = frame_grid([s.times for s in samplers])
    return subdivide(frames, evaluation_parts(samplers))


class Poser:
    """Poses one animation (its index) of one asset for the probes (`Posed`) from stacked
    sampler values (anim/stack.py)."""

    def __init__(self, asset: Asset, index: int, parents: np.ndarray, probes: Probes):
        animation = asset.gltf["animations"][index]
        self.asset, self.index, self.parents, self.probes = asset, index, parents, probes
        self.animation = animation
        self.samplers = read_samplers(asset, animation)
        self.stack = ChannelStack.of(asset.gltf, self.samplers, channels(animation))
        self.bones = bone_points(probes)
        self.tracked = tracked_nodes(asset.gltf, channels(animation))
        nodes = len(asset.gltf.get("nodes", []))
        largest = max((f.shape[0] for f in self.bones.forms), default=0)
        width = 16 * nodes + 40 * self.bones.size + 6 * position_probes(probes).count + largest
        self.step = max(1, ROW_FLOATS // max(width, 1))  # rows posed at once

    def slices(self, rows: int) -> list[slice]:
        """Slices of `rows` evaluation rows small enough to pose at once."""
        return [slice(start, min(start + self.step, rows)) for start in range(0, rows, self.step)]

    def fits_cache(self, rows: int) -> bool:
        """The poses of `rows` evaluation rows fit CACHE_BYTES."""
        position_floats = position_probes(self.probes).count * 3
        return rows * (self.bones.size * 12 + position_floats) * 8 <= CACHE_BYTES

    def poses_at(
        self, times: np.ndarray, renormalize: bool = True, values: Stacked | None = None
    ) -> Posed | None:
        """The poses of this animation's own samplers at times [T] (s), computed once per
        asset, animation, probes and times (kept in `Asset.decoded[POSES_KEY]`: the
        selection and every re-measure of a written file pose the original at the same
        times); None when they do not fit CACHE_BYTES. `values`: the samplers already
        sampled at those times, when the caller has them."""
        if not self.fits_cache(times.size):
            return None
        cache = self.asset.decoded.setdefault(POSES_KEY, {})
        hit = cache.get((self.index, renormalize))
        if hit is not None and hit[1] is self.probes and np.array_equal(hit[0], times):
            return hit[2]
        if values is None:
            values = self.stack.sample(self.samplers, times, renormalize)
        whole = self.pose_all(values, renormalize)
        cache[(self.index, renormalize)] = (times.copy(), self.probes, whole)
        return whole

    def frame_joints(self, frames: np.ndarray) -> np.ndarray | None:
        """World positions [F, J, 3] of the tracked nodes at the animation's frames [F] (s),
        taken from its poses at every evaluation time (`poses_at`, which the selection and
        the re-measure then find computed); None when those do not fit CACHE_BYTES."""
        parts = evaluation_parts(self.samplers.values())
        posed = self.poses_at(subdivide(frames, parts))
        return None if posed is None else posed.joints[::parts]

    def pose_all(self, values: Stacked, renormalize: bool = True) -> Posed:
        """`pose` of every row of `values`, a slice of rows at a time."""
        posed = [self.pose(values.take(part), renormalize) for part in self.slices(values.rows)]
        fields = Posed.__dataclass_fields__
        return Posed(*(np.concatenate([getattr(p, k) for p in posed]) for k in fields))

    def pose(self, values: Stacked, renormalize: bool = True, joints: bool = True) -> Posed:
        """What the probes see at sampler values [R rows] (renormalize=False: rotations as
        three.js composes them, anim/pose.trs_matrices)."""
        local = self.stack.local(values)
        world = world_matrices(self.asset, local, self.parents, renormalize)
        points = position_probes(self.probes).positions(world, local.weights)
        tracked = self.tracked if joints else self.tracked[:0]
        return Posed(self.bones.matrices(world), points, joint_positions(world, tracked))


def pose_errors(
    bones: BonePoints, reference: Posed, posed: Posed, limit: float | None = None
) -> np.ndarray:
    """[R] the largest probe error at each row between two poses of the same probes (with
    `limit`: rows within it may report a bound ≤ limit, bones.largest_errors)."""
    error = largest_errors(bones, reference.bones, posed.bones, limit)
    if posed.points.shape[1]:
        change = posed.points - reference.points
        moved = np.einsum("rpi,rpi->rp", change, change).max(axis=1)  # squared: one sqrt a row
        error = np.maximum(error, np.sqrt(moved))
    return error


def vertex_error(
    original: Asset, result: Asset, animation_index: int, probes: Probes
) -> PointError:
    """Largest probe error (every vertex through its hull points, virtual points) between
    the two files, at every frame of the original and the times between frames, and the
    largest distance of the tracked joints (the original's skin joints and animated nodes).
    Where rotation keys are not unit (quantized), both files are also posed as three.js
    plays them, which does not renormalize, and the larger error is kept.

    Both sides pose the same `probes`, built from the original (its vertices, skin
    influences, inverse bind matrices and morph offsets); the result gives only its nodes
    and its animation. This is the animation's error alone: a result whose meshes were
    decimated is measured on the original's geometry, as the selection was."""
    times = evaluation_times(original, animation_index)
    per_time = np.zeros(times.size)
    sides = [
        Poser(asset, animation_index, node_parents(asset), probes) for asset in (original, result)
    ]
    sides[1].tracked = sides[0].tracked  # the original's joints, on both sides
    differ = [_unit_keys_differ(s.samplers) for s in sides]
    modes = [True] + ([False] if any(differ) else [])
    joints = 0.0
    # unit keys pose the same both ways: the original posed once unless its own keys differ
    cached = {m: sides[0].poses_at(times, m if differ[0] else True) for m in modes}
    for part in sides[0].slices(times.size):
        t = times[part]
        reference = None
        for renormalize in modes:
            whole = cached[renormalize]
            if whole is not None:
                reference = whole.take(part)
            elif reference is None or differ[0]:
                reference = _pose_at(sides[0], t, renormalize)
            posed = _pose_at(sides[1], t, renormalize)
            per_time[part] = np.maximum(
                per_time[part], pose_errors(sides[0].bones, reference, posed)
            )
            if reference.joints.shape[1]:
                moved = np.linalg.norm(posed.joints - reference.joints, axis=-1)
                joints = max(joints, float(moved.max()))
    return PointError(times, per_time, float(per_time.max(initial=0.0)), joints)


def _pose_at(poser: Poser, t: np.ndarray, renormalize: bool) -> Posed:
    """The pose of `poser`'s animation at times t [R] (s)."""
    return poser.pose(poser.stack.sample(poser.samplers, t, renormalize), renormalize)


def _same_samplers(a: dict[int, Sampler], b: dict[int, Sampler]) -> bool:
    """The two decoded sampler sets are equal (indices, times, values, interpolation)."""
    return a.keys() == b.keys() and all(
        a[i].interpolation == b[i].interpolation
        and np.array_equal(a[i].times, b[i].times)
        and np.array_equal(a[i].values, b[i].values)
        for i in a
    )


UNIT_TOLERANCE = 1e-6  # rotation keys longer or shorter than this play differently in three.js


def _unit_keys_differ(samplers: dict[int, Sampler]) -> bool:
    """Some rotation key is not unit to UNIT_TOLERANCE (quantized keys): runtimes that
    renormalize and three.js, which does not, then show different poses."""
    for sampler in samplers.values():
        if sampler.path == "rotation":
            lengths = np.sqrt(np.einsum("ki,ki->k", sampler.key_values, sampler.key_values))
            if np.abs(lengths - 1.0).max() > UNIT_TOLERANCE:
                return True
    return False


class AnimationEvaluator(Poser):
    """Poses of one animation of the original, and of reconstructions from kept frames, at
    the evaluation times (frames and the times between them: frame i is row parts · i,
    `evaluation_parts`).

    `dense` samplers are the ones rebuilt from the kept frames (LINEAR interpolation between
    kept keys); all others are written losslessly and evaluate as in the original.
    `quantized` samplers {index: component type} are written as normalized integers
    (anim/quantize.py): their kept values, and the keys of those written losslessly, are
    seen as they decode.
    """

    def __init__(
        self,
        asset: Asset,
        animation_index: int,
        parents: np.ndarray,
        probes: Probes,
        samplers: dict[int, Sampler],
        frames: np.ndarray,
        dense: set[int],
        quantized: dict[int, int] | None = None,
    ) -> None:
        super().__init__(asset, animation_index, parents, probes)
        own = _same_samplers(samplers, self.samplers)  # the poses of the original: cached
        self.samplers, self.frames, self.dense = samplers, frames, dense
        self.limit: float | None = None  # the bound span_error answers pass or fail against
        self.parts = evaluation_parts(samplers.values())
        self.times = subdivide(frames, self.parts)
        stack = self.stack
        self.eval_values = stack.sample(samplers, self.times)
        self._slots = np.array([stack.slot[i] for i in sorted(dense) if i in stack.slot], int)
        spans = [stack.columns[i] for i in sorted(dense) if i in stack.columns]
        self._columns = np.array([c for s in spans for c in range(s.start, s.stop)], int)
        quantized = quantized or {}
        self.quantized = quantized
        stored = {
            i: replace(s, values=stored_values(s.path, s.values, quantized[i]))
            if i in quantized and s.interpolation != "CUBICSPLINE"
            else s
            for i, s in samplers.items()
        }
        self.base_values = stack.sample(stored, self.times) if quantized else self.eval_values
        at_frames = self.eval_values.take(slice(0, None, self.parts))
        self._frame_rotation = at_frames.rotation[:, self._slots]
        turning = [i for i in sorted(dense) if i in stack.slot]  # in the order of _slots
        rounded = [k for k, i in enumerate(turning) if i in quantized]
        if rounded:
            self._frame_rotation[:, rounded] = quantized_values(self._frame_rotation[:, rounded])
        # normalized once here (slerp would normalize both keys of every row): the same bits
        self._frame_rotation = normalize(self._frame_rotation)
        self._frame_other = at_frames.other[:, self._columns]
        start = 0
        for index in sorted(dense):
            if index in stack.columns:
                width = stack.columns[index].stop - stack.columns[index].start
                if index in quantized:
                    block = self._frame_other[:, start : start + width]
                    block[...] = stored_values("weights", block, quantized[index])
                start += width
        self._target = self.poses_at(self.times, values=self.eval_values) if own else None
        if self._target is None and self.fits_cache(self.times.size):
            self._target = self.pose_all(self.eval_values)

    def original(self, rows: np.ndarray) -> Posed:
        """The original's pose at evaluation rows [R] (without the tracked joints)."""
        if self._target is not None:
            return self._target.take(rows, joints=False)
        return self.pose(self.eval_values.take(rows), joints=False)

    def reconstruct(self, rows: np.ndarray, before: np.ndarray, after: np.ndarray) -> Stacked:
        """Sampler values at evaluation rows [R] when each row's frame span is (before,
        after) [R]: the dense samplers interpolated between those frames (eq. 3)."""
        t0, t1 = self.frames[before], self.frames[after]
        u = (self.times[rows] - t0) / (t1 - t0)
        values = self.base_values.take(rows)
        if self._slots.size:
            a, b = self._frame_rotation[before], self._frame_rotation[after]
            values.rotation[:, self._slots] = slerp(a, b, u[:, None], unit=True)
        if self._columns.size:
            a, b = self._frame_other[before], self._frame_other[after]
            values.other[:, self._columns] = a + (b - a) * u[:, None]
        return values

    def error_at(
        self, rows: np.ndarray, values: Stacked, limit: float | None = None
    ) -> np.ndarray:
        """[R] the largest probe error at evaluation rows [R] of sampler values there (with
        `limit`: exact above it, a bound ≤ limit at or below it)."""
        posed = self.pose(values, joints=False)
        return pose_errors(self.bones, self.original(rows), posed, limit)

    def error_of(
        self, values: Stacked, stop_above: float = np.inf, limit: float | None = None
    ) -> float:
        """Largest probe error over all evaluation times of sampler values [E rows]; it
        stops at the first slice of times whose error exceeds `stop_above` and returns it.
        With `limit`: exact above it, a bound ≤ limit at or below it (`error_at`)."""
        worst = 0.0
        for part in self.slices(self.times.size):
            rows = np.arange(self.times.size)[part]
            error = self.error_at(rows, values.take(part), limit)
            worst = max(worst, float(error.max(initial=0.0)))
            if worst > stop_above:
                break
        return worst

    def errors_of(
        self,
        samplers: dict[int, Sampler],
        limit: float | None = None,
        rows: np.ndarray | None = None,
    ) -> np.ndarray:
        """[R] the largest probe error at evaluation rows [R] (default: every one) when the
        animation plays `samplers` (with `limit`: exact above it, a bound ≤ limit at or
        below it), sampled a slice of rows at a time."""
        rows = np.arange(self.times.size) if rows is None else rows
        errors = [
            self.error_at(rows[part], self.stack.sample(samplers, self.times[rows[part]]), limit)
            for part in self.slices(rows.size)
        ]
        return np.concatenate(errors) if errors else np.zeros(0)

    def all_frames_error(self, limit: float | None = None) -> float:
        """The error when every frame is kept: what LINEAR keys at every frame cost (zero
        unless a CUBICSPLINE sampler is among the dense ones or keys are quantized; with
        `limit`: exact above it, a bound ≤ limit at or below it)."""
        frames = np.arange(self.frames.size)
        if frames.size < 2:
            return 0.0
        return float(self.interval_error(frames[:-1], frames[1:], limit).max())

    def span_error(self, frames: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
        """For each candidate frame, the largest probe error over the evaluation times
        strictly between its neighbours `before` and `after` once it is removed; with
        `self.limit` (the selection's bound) only the answer to "within it?" is exact: a
        candidate that fails reports a value above the limit, one that passes a bound ≤ it.

        Most candidates that fail do so at their own frame, where the interpolation is
        furthest from the key it drops: every candidate is measured there first
        (`frame_error`), and only those within the limit there over the rest of their span
        (`rest_error`). The selection calls the two itself (select_within_bound's screen)."""
        if self.limit is None:
            return self.interval_error(before, after)
        error = self.frame_error(frames, before, after)
        within = np.flatnonzero(error <= self.limit)
        if within.size:
            rest = self.rest_error(frames[within], before[within], after[within])
            error[within] = np.maximum(error[within], rest)
        return error

    def frame_error(self, frames: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
        """[C] the probe error at each candidate's own frame once it is removed (with
        `self.limit`: exact above it, a bound ≤ it at or below it)."""
        return self._row_errors(self.parts * frames, before, after, self.limit)

    def rest_error(self, frames: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
        """[C] the largest probe error over the evaluation times strictly between each
        candidate's neighbours but its own frame (`frame_error`), once it is removed (with
        `self.limit`: exact above it, a bound ≤ it at or below it; 0 for a span whose only
        inner time is the frame, which parts ≥ 2 never gives)."""
        rows, owner, offsets = span_rows(before, after, self.parts)
        others = np.flatnonzero(rows != self.parts * frames[owner])
        distance = np.zeros(rows.size)
        distance[others] = self._row_errors(
            rows[others], before[owner[others]], after[owner[others]], self.limit
        )
        return np.maximum.reduceat(distance, offsets)

    def interval_error(
        self, before: np.ndarray, after: np.ndarray, limit: float | None = None
    ) -> np.ndarray:
        """For each pair of kept frames, the largest probe error strictly between them when
        the dense samplers are interpolated linearly from those two frames (with `limit`:
        exact above it, a bound ≤ limit at or below it)."""
        rows, owner, offsets = span_rows(before, after, self.parts)
        distance = self._row_errors(rows, before[owner], after[owner], limit)
        return np.maximum.reduceat(distance, offsets)

    def _row_errors(
        self, rows: np.ndarray, before: np.ndarray, after: np.ndarray, limit: float | None
    ) -> np.ndarray:
        """[R] the probe error at evaluation rows [R], each interpolated between its kept
        frames before [R] and after [R] (`reconstruct`), a slice of rows at a time."""
        distance = np.empty(rows.size)
        for part in self.slices(rows.size):
            values = self.reconstruct(rows[part], before[part], after[part])
            distance[part] = self.error_at(rows[part], values, limit)
        return distance
