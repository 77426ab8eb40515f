"""Errors of a result against the original, measured the way a runtime plays the files.

Both assets are evaluated with the project's one sampler (`animation.sample`), one FK
(`skeleton.world_matrices`) and one skinning (`probes.probe_positions`): the original's
animation and the written file's animation with the same index, at every frame of the
original and at the midpoint between consecutive frames.

`AnimationEvaluator` also answers the selection's question "what error does removing this
frame cost?" (`span_error`), vectorized over every candidate's span and every probe point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..anim.pose import joint_positions, pose, tracked_nodes, world_matrices
from ..anim.sample import (
    Sampler,
    channels,
    evaluation_parts,
    frame_grid,
    interpolate,
    read_samplers,
    sample,
    subdivide,
    transforms_from_values,
)
from ..anim.select import span_rows
from ..gltf.document import Asset
from ..gltf.scene import node_parents
from .probes import Probes, probe_positions

ROWS_TIMES_PROBES = 1 << 19  # times × probe points evaluated at once (bounds memory)
JOINT_ROWS_TIMES_NODES = 1 << 18  # times × nodes posed at once by joint_error
CACHE_BYTES = 1 << 29  # cache the original's probe positions (float32) up to this size


@dataclass(frozen=True)
class PointError:
    """Error of one animation over a set of points (joints or probe points), scene units.

    times: [T] the original frames and the times between them (s); per_time: [T] the largest
    distance over the points at each time; maximum: its largest value.
    """

    times: np.ndarray
    per_time: np.ndarray
    maximum: float


def evaluation_times(asset: Asset, animation_index: int) -> np.ndarray:
    """The original frames of an animation and the times between them (s): the midpoints
    [2F − 1], or SPLINE_PARTS per interval for a CUBICSPLINE animation (`evaluation_parts`)."""
    animation = asset.gltf["animations"][animation_index]
    samplers = read_samplers(asset, animation).values()
    frames = frame_grid([s.times for s in samplers])
    return subdivide(frames, evaluation_parts(samplers))


def joint_error(original: Asset, result: Asset, animation_index: int) -> PointError:
    """Largest world-position distance of the tracked joints between the two files."""
    times = evaluation_times(original, animation_index)
    nodes = tracked_nodes(original.gltf, channels(original.gltf["animations"][animation_index]))
    per_time = np.zeros(times.size)
    sides = [
        (asset, asset.gltf["animations"][animation_index], node_parents(asset))
        for asset in (original, result)
    ]
    step = max(1, JOINT_ROWS_TIMES_NODES // max(len(original.gltf.get("nodes", [])), 1))
    for start in range(0, times.size, step):
        t = times[start : start + step]
        positions = [
            joint_positions(pose(asset, animation, t, parents), nodes)
            for asset, animation, parents in sides
        ]
        distance = np.linalg.norm(positions[0] - positions[1], axis=-1)
        per_time[start : start + step] = distance.max(axis=1, initial=0.0)
    return PointError(times, per_time, float(per_time.max(initial=0.0)))


def _row_slices(rows: int, probes: Probes) -> list[slice]:
    """Slices of `rows` evaluation times small enough to pose all probes at once."""
    step = max(1, ROWS_TIMES_PROBES // max(probes.count, 1))
    return [slice(start, min(start + step, rows)) for start in range(0, rows, step)]


def _probe_positions(
    asset: Asset,
    animation: dict,
    parents: np.ndarray,
    probes: Probes,
    values: dict[int, np.ndarray],
    rows: int,
) -> np.ndarray:
    local = transforms_from_values(asset.gltf, channels(animation), values, rows)
    world = world_matrices(asset, local, parents)
    return probe_positions(probes, world, local.weights)


def vertex_error(
    original: Asset, result: Asset, animation_index: int, probes: Probes
) -> PointError:
    """Largest probe-point distance (skinned vertices, rigid vertices, virtual points)
    between the two files, at every frame of the original and every midpoint.

    Both sides pose the same `probes`, built from the original (its vertices, skin
    influences, inverse bind matrices and morph offsets); the result gives only its nodes
    and its animation. This is the animation's error alone: a result whose meshes were
    decimated is measured on the original's geometry, as the selection was."""
    times = evaluation_times(original, animation_index)
    per_time = np.zeros(times.size)
    sides = []
    for asset in (original, result):
        animation = asset.gltf["animations"][animation_index]
        sides.append((asset, animation, node_parents(asset), read_samplers(asset, animation)))
    for part in _row_slices(times.size, probes):
        t = times[part]
        points = [
            _probe_positions(
                asset,
                animation,
                parents,
                probes,
                {i: sample(s, t) for i, s in samplers.items()},
                t.size,
            )
            for asset, animation, parents, samplers in sides
        ]
        distance = np.linalg.norm(points[0] - points[1], axis=-1)
        per_time[part] = distance.max(axis=1, initial=0.0)
    return PointError(times, per_time, float(per_time.max(initial=0.0)))


class AnimationEvaluator:
    """Probe positions of one animation of the original, and of reconstructions from kept
    frames, at the evaluation times (frames and the times between them: frame i is row
    parts · i, `evaluation_parts`).

    `dense` samplers are the ones rebuilt from the kept frames (LINEAR interpolation between
    kept keys); all others are written losslessly and evaluate as in the original.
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
    ) -> None:
        self.asset, self.parents, self.probes = asset, parents, probes
        self.animation = asset.gltf["animations"][animation_index]
        self.samplers, self.frames, self.dense = samplers, frames, dense
        self.parts = evaluation_parts(samplers.values())
        self.times = subdivide(frames, self.parts)
        self.eval_values = {i: sample(s, self.times) for i, s in samplers.items()}
        self.frame_values = {i: self.eval_values[i][0 :: self.parts] for i in dense}
        self._target: np.ndarray | None = None
        if self.times.size * probes.count * 3 * 4 <= CACHE_BYTES:
            self._target = np.empty((self.times.size, probes.count, 3), dtype=np.float32)
            for part in _row_slices(self.times.size, probes):
                self._target[part] = self._positions(
                    {i: v[part] for i, v in self.eval_values.items()}
                )

    def _positions(self, values: dict[int, np.ndarray]) -> np.ndarray:
        rows = next(iter(values.values())).shape[0] if values else 0
        return _probe_positions(self.asset, self.animation, self.parents, self.probes, values, rows)

    def _original(self, rows: np.ndarray) -> np.ndarray:
        if self._target is not None:
            return self._target[rows]
        return self._positions({i: v[rows] for i, v in self.eval_values.items()})

    def reconstruct(self, rows: np.ndarray, before: np.ndarray, after: np.ndarray) -> dict:
        """Sampler values at evaluation rows when each row's frame span is (before, after)."""
        t0, t1 = self.frames[before], self.frames[after]
        u = (self.times[rows] - t0) / (t1 - t0)
        values = {}
        for index, sampler in self.samplers.items():
            if index not in self.dense:
                values[index] = self.eval_values[index][rows]
                continue
            a, b = self.frame_values[index][before], self.frame_values[index][after]
            values[index] = interpolate(sampler.path, a, b, u)
        return values

    def error_of(self, values: dict[int, np.ndarray], stop_above: float = np.inf) -> float:
        """Largest probe error over all evaluation times of sampler values {i: [E, C]}; it
        stops at the first slice of times whose error exceeds `stop_above` and returns it."""
        worst = 0.0
        for part in _row_slices(self.times.size, self.probes):
            rows = np.arange(self.times.size)[part]
            got = self._positions({i: v[rows] for i, v in values.items()})
            worst = max(
                worst, float(np.linalg.norm(got - self._original(rows), axis=-1).max(initial=0.0))
            )
            if worst > stop_above:
                break
        return worst

    def all_frames_error(self) -> float:
        """The error when every frame is kept: what LINEAR keys at every frame cost (zero
        unless a CUBICSPLINE sampler is among the dense ones)."""
        frames = np.arange(self.frames.size)
        if frames.size < 2:
            return 0.0
        return float(self.interval_error(frames[:-1], frames[1:]).max())

    def span_error(self, frames: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
        """For each candidate frame, the largest probe error over the evaluation times
        strictly between its neighbours `before` and `after` once it is removed."""
        return self.interval_error(before, after)

    def interval_error(self, before: np.ndarray, after: np.ndarray) -> np.ndarray:
        """For each pair of kept frames, the largest probe error strictly between them when
        the dense samplers are interpolated linearly from those two frames."""
        rows, owner, offsets = span_rows(before, after, self.parts)
        distance = np.empty(rows.size)
        for part in _row_slices(rows.size, self.probes):
            values = self.reconstruct(rows[part], before[owner[part]], after[owner[part]])
            got = self._positions(values)
            distance[part] = np.linalg.norm(got - self._original(rows[part]), axis=-1).max(
                axis=1, initial=0.0
            )
        return np.maximum.reduceat(distance, offsets)
