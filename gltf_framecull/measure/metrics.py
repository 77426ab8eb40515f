"""Errors of a result against the original, measured the way a runtime plays the files.

Both assets are evaluated with the project's one sampler (`anim.sample`, every sampler of
an animation at once through `anim.stack`), one FK (`anim.pose.world_matrices`) and one
skinning: the original's animation and the written file's animation with the same index, at
every frame of the original and at the times between frames (`evaluation_times`).

A pose is what the probes see (`Posed`): the matrix of every bone that moves static probe
points alone (their error comes from the matrix change, measure/bones.py) and the positions
of the probes that morph or blend. The selection's own question, "what error does removing
this frame cost?", is answered on the same poses by measure/evaluator.py.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from itertools import pairwise
from typing import TypeVar

import numpy as np

from ..anim.pose import stacked_pose, tracked_nodes
from ..anim.quaternion import are_unit
from ..anim.sample import (
    Sampler,
    channels,
    evaluation_parts,
    frame_grid,
    read_samplers,
    subdivide,
)
from ..anim.stack import ChannelStack, Stacked
from ..fork import on_threads
from ..gltf.document import Asset
from ..gltf.scene import node_parents
from .bones import BonePoints, largest_errors
from .groups import bone_points, position_probes
from .probes import Probes

ROW_FLOATS = 1 << 22  # floats of pose data evaluated at once (bounds memory)
CACHE_BYTES = 1 << 29  # cache the original's poses up to this size
SLICE_GROUPS = 4  # more than one slice of rows: a multiple of this many
# Asset.decoded[POSES_KEY]: {(animation, renormalize): (times, probes, Posed, Stacked values)}
POSES_KEY = "poses"
Result = TypeVar("Result")


@dataclass(frozen=True, eq=False)
class PointError:
    """Error of one animation over a set of points (joints or probe points), scene units.

    times: [T] the original frames and the times between them (s); per_time: [T] the largest
    distance over the points at each time; maximum: its largest value.
    """

    times: np.ndarray
    per_time: np.ndarray
    maximum: float
    joint_maximum: float = 0.0  # the largest distance of the tracked joints (vertex_error)


@dataclass(frozen=True, eq=False)
class Posed:
    """What the probes see at R times: bone matrices [R, B, 3, 4] (bones.BonePoints) and
    the positions [R, P, 3] of the probes measured as positions (probes.position_probes);
    joints: [R, J, 3] the world positions of the tracked nodes (`anim.pose.tracked_nodes`)."""

    bones: np.ndarray
    points: np.ndarray
    joints: np.ndarray

    def take(self, rows: np.ndarray | slice) -> Posed:
        """The poses at some rows."""
        return Posed(self.bones[rows], self.points[rows], self.joints[rows])


def evaluation_times(asset: Asset, animation_index: int) -> np.ndarray:
    """The original frames of an animation and the times between them (s): the midpoints
    [2F − 1], or SPLINE_PARTS per interval for a CUBICSPLINE animation (`evaluation_parts`)."""
    animation = asset.gltf["animations"][animation_index]
    samplers = read_samplers(asset, animation).values()
    frames = frame_grid([s.times for s in samplers])
    return subdivide(frames, evaluation_parts(samplers))


def kept_poses(asset: Asset, index: int, probes: Probes) -> dict[bool, tuple]:
    """The original's poses of one animation that `Poser.poses_at` keeps in `asset` for
    these probes, by renormalize, without the probes (to be carried to another process:
    `keep_poses`)."""
    kept = asset.decoded.get(POSES_KEY, {})
    return {
        mode: (e[0], e[2], e[3]) for (i, mode), e in kept.items() if i == index and e[1] is probes
    }


def keep_poses(asset: Asset, index: int, poses: dict[bool, tuple], probes: Probes) -> None:
    """Keep the poses of animation `index` that `kept_poses` took, for these probes, from a
    copy of `asset`, as `Poser.poses_at` would have kept them (ones it keeps already are
    left as they are)."""
    cache = asset.decoded.setdefault(POSES_KEY, {})
    for mode, (times, whole, values) in poses.items():
        held = cache.get((index, mode))
        if held is None or held[1] is not probes or not np.array_equal(held[0], times):
            for array in (values.rotation, values.other):
                array.setflags(write=False)
            cache[(index, mode)] = (times, probes, whole, values)


class Poser:
    """Poses one animation (its index) of one asset for the probes (`Posed`) from stacked
    sampler values (anim/stack.py)."""

    def __init__(self, asset: Asset, index: int, parents: np.ndarray, probes: Probes):
        animation = asset.gltf["animations"][index]
        self.asset, self.index, self.parents, self.probes = asset, index, parents, probes
        self.animation = animation
        self.samplers = read_samplers(asset, animation)
        chans = channels(animation)
        self.stack = ChannelStack.of(asset.gltf, self.samplers, chans)
        self._groups: list | None = None  # self.samplers grouped, at the first sampling
        self.bones = bone_points(probes)
        self.tracked = tracked_nodes(asset.gltf, chans)
        nodes = len(asset.gltf.get("nodes", []))
        largest = max((f.shape[0] for f in self.bones.forms), default=0)
        width = 16 * nodes + 40 * self.bones.size + 6 * position_probes(probes).count + largest
        self.step = max(1, ROW_FLOATS // max(width, 1))  # rows posed at once

    def slices(self, rows: int) -> list[slice]:
        """Slices of `rows` evaluation rows small enough to pose at once: one, or a multiple
        of SLICE_GROUPS of about equal size (so that they share evenly between 2 or 4
        threads, `per_slice`; the number does not depend on the machine)."""
        if rows <= self.step:
            return [slice(0, rows)] if rows else []
        count = -(-rows // self.step)
        count += -count % SLICE_GROUPS
        bounds = [rows * k // count for k in range(count + 1)]
        return [slice(a, b) for a, b in pairwise(bounds) if b > a]

    def per_slice(self, rows: int, task: Callable[[slice], Result]) -> list[tuple[slice, Result]]:
        """(slice, task(slice)) for each of `slices(rows)`, in order: on two threads where
        there are several slices (`fork.on_threads`: the tasks pose and measure in compiled
        code that releases the GIL)."""
        parts = self.slices(rows)
        found = on_threads(lambda k: task(parts[k]), len(parts), pays=len(parts) > 1)
        return list(zip(parts, found, strict=True))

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
        hit = self._cached(times, renormalize)
        if hit is not None:
            return hit[2]
        if values is None:
            values = self.sample(times, renormalize)
        whole = self.pose_all(values, renormalize)
        for array in (values.rotation, values.other):
            array.setflags(write=False)  # shared from here on
        cache = self.asset.decoded.setdefault(POSES_KEY, {})
        cache[(self.index, renormalize)] = (times.copy(), self.probes, whole, values)
        return whole

    def sampled(self, times: np.ndarray, renormalize: bool = True) -> Stacked:
        """This animation's own samplers at times [T] (s): the values `poses_at` posed, when
        it did at those times (read-only), else sampled here."""
        hit = self._cached(times, renormalize)
        return self.sample(times, renormalize) if hit is None else hit[3]

    def sample(self, times: np.ndarray, renormalize: bool = True) -> Stacked:
        """This animation's own samplers at times [T] (s), grouped once (`ChannelStack`)."""
        if self._groups is None:
            self._groups = self.stack.grouped(self.samplers)
        return self.stack.sample_groups(self._groups, times, renormalize)

    def _cached(self, times: np.ndarray, renormalize: bool) -> tuple | None:
        """The `poses_at` cache entry of these probes at these times, if there is one."""
        hit = self.asset.decoded.get(POSES_KEY, {}).get((self.index, renormalize))
        if hit is not None and hit[1] is self.probes and np.array_equal(hit[0], times):
            return hit
        return None

    def frame_joints(self, frames: np.ndarray) -> np.ndarray | None:
        """World positions [F, J, 3] of the tracked nodes at the animation's frames [F] (s),
        taken from its poses at every evaluation time (`poses_at`, which the selection and
        the re-measure then find computed); None when those do not fit CACHE_BYTES."""
        parts = evaluation_parts(self.samplers.values())
        posed = self.poses_at(subdivide(frames, parts))
        return None if posed is None else posed.joints[::parts]

    def pose_all(self, values: Stacked, renormalize: bool = True) -> Posed:
        """`pose` of every row of `values`, a slice of rows at a time (`slices`), the slices
        on two threads where there are several (`fork.on_threads`), each written straight
        into the whole arrays. Measured inside a run (best of 10, the original's poses at
        every evaluation time): jumps 7.0-8.2 ms on one thread, 5.7-6.6 ms on two; forked
        into shared memory, before the slices were written in place, it took 32 ms."""
        parts = self.slices(values.rows)
        if len(parts) < 2:
            return self.pose(values, renormalize)
        rows, points = values.rows, position_probes(self.probes).count
        whole = Posed(
            np.empty((rows, self.bones.size, 3, 4)),
            np.empty((rows, points, 3)),
            np.empty((rows, self.tracked.size, 3)),
        )

        def fill(index: int) -> None:
            part = parts[index]
            into = whole.take(part)
            self.pose(values.take(part), renormalize, into=into)

        on_threads(fill, len(parts), pays=True)
        return whole

    def pose(
        self,
        values: Stacked,
        renormalize: bool = True,
        joints: bool = True,
        into: Posed | None = None,
    ) -> Posed:
        """What the probes see at sampler values [R rows] (renormalize=False: rotations as
        three.js composes them, anim/pose.trs_matrices); written into `into` (C-contiguous
        arrays of the same shapes, with the joints) when given."""
        probes = position_probes(self.probes)
        bones, tracked, world = stacked_pose(
            self.asset,
            self.stack,
            values,
            self.parents,
            self.bones.nodes,
            self.tracked if joints else self.tracked[:0],
            whole=probes.count > 0,
            renormalize=renormalize,
            out=None if into is None else (into.bones, into.joints),
        )
        points = np.zeros((values.rows, 0, 3))
        if world is not None:
            points = probes.positions(world, self.stack.weights(values))
        if into is None:
            return Posed(bones, points, tracked)
        into.points[...] = points
        return into


def pose_errors(
    bones: BonePoints,
    reference: Posed,
    posed: Posed,
    limit: float | None = None,
    rows: np.ndarray | None = None,
    pass_fail: bool = False,
) -> np.ndarray:
    """[R] the largest probe error at each row between two poses of the same probes (with
    `limit`: rows within it may report a bound ≤ limit, a looser one with `pass_fail`,
    bones.largest_errors); with `rows` [R], `reference` holds more rows and row r of `posed`
    is compared with its row rows[r] (so that they are not copied out first)."""
    error = largest_errors(bones, reference.bones, posed.bones, limit, rows, pass_fail)
    if posed.points.shape[1]:
        change = posed.points - (reference.points if rows is None else reference.points[rows])
        moved = np.einsum("rpi,rpi->rp", change, change).max(axis=1)  # squared: one sqrt a row
        error = np.maximum(error, np.sqrt(moved))
    return error


def vertex_error(
    original: Asset,
    result: Asset,
    animation_index: int,
    probes: Probes,
    limit: float | None = None,
) -> PointError:
    """Largest probe error (every vertex through its hull points, virtual points) between
    the two files, at every frame of the original and the times between frames, and the
    largest distance of the tracked joints (the original's skin joints and animated nodes).
    Where rotation keys are not unit (quantized), both files are also posed as three.js
    plays them, which does not renormalize, and the larger error is kept.

    Both sides pose the same `probes`, built from the original (its vertices, skin
    influences, inverse bind matrices and morph offsets); the result gives only its nodes
    and its animation. This is the animation's error alone: a result whose meshes were
    decimated is measured on the original's geometry, as the selection was. With `limit`
    (scene units), a time within it may report a looser bound ≤ limit (pose_errors'
    pass_fail): for callers that only ask whether the animation is within the limit."""
    times = evaluation_times(original, animation_index)
    asks_limit = limit is not None  # pass or fail only: pose_errors' pass_fail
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

    def errors(part: slice) -> tuple[np.ndarray, float]:
        """The largest probe error at each time of the slice, and of the tracked joints."""
        t, worst, joint = times[part], np.zeros(part.stop - part.start), 0.0
        reference = None
        for renormalize in modes:
            whole = cached[renormalize]
            if whole is not None:
                reference = whole.take(part)
            elif reference is None or differ[0]:
                reference = _pose_at(sides[0], t, renormalize)
            posed = _pose_at(sides[1], t, renormalize)
            error = pose_errors(sides[0].bones, reference, posed, limit, pass_fail=asks_limit)
            worst = np.maximum(worst, error)
            if reference.joints.shape[1]:
                moved = np.linalg.norm(posed.joints - reference.joints, axis=-1)
                joint = max(joint, float(moved.max()))
        return worst, joint

    for part, (worst, joint) in sides[0].per_slice(times.size, errors):
        per_time[part], joints = worst, max(joints, joint)
    return PointError(times, per_time, float(per_time.max(initial=0.0)), joints)


def _pose_at(poser: Poser, t: np.ndarray, renormalize: bool) -> Posed:
    """The pose of `poser`'s animation at times t [R] (s)."""
    return poser.pose(poser.sample(t, renormalize), renormalize)


def same_samplers(a: dict[int, Sampler], b: dict[int, Sampler]) -> bool:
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
    return any(
        s.path == "rotation" and not are_unit(s.key_values, UNIT_TOLERANCE)
        for s in samplers.values()
    )
