"""The selection's error oracle: what removing frames of one animation costs.

`AnimationEvaluator` poses the original (measure/metrics.py, `Poser`) and reconstructions
from kept frames (eq. 3) at the evaluation times, and answers the selection's question
"what error does removing this frame cost?" (`span_error`; `frame_error` and `rest_error`
for select_within_bound's screen), vectorized over every candidate's span and every probe
point.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .. import kernels
from ..anim.quantize import quantized as quantized_values
from ..anim.quantize import stored_values, stored_values_of
from ..anim.quaternion import normalize
from ..anim.sample import Sampler, evaluation_parts, subdivide
from ..anim.select import span_rows
from ..anim.stack import Stacked
from ..gltf.document import Asset
from .metrics import Poser, pose_errors, same_samplers
from .probes import Probes


class AnimationEvaluator(Poser):
    """Poses of one animation of the original, and of reconstructions from kept frames, at
    the evaluation times (frames and the times between them: frame i is row parts · i,
    `evaluation_parts`).

    `dense` samplers are the ones rebuilt from the kept frames (LINEAR interpolation between
    kept keys); all others are written losslessly and evaluate as in the original.
    `quantized` samplers {index: component type} are written as normalized integers
    (anim/quantize.py): their kept values, and the keys of those written losslessly, are
    seen as they decode. `held` samplers {index: value [C]} are written as that one value
    (plan/hold.py) and evaluate as it.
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
        held: dict[int, np.ndarray] | None = None,
    ) -> None:
        super().__init__(asset, animation_index, parents, probes)
        own = same_samplers(samplers, self.samplers)  # the poses of the original: cached
        self.samplers, self.frames, self.dense = samplers, frames, dense
        self.limit: float | None = None  # the bound span_error answers pass or fail against
        self.parts = evaluation_parts(samplers.values())
        self.times = subdivide(frames, self.parts)
        stack = self.stack
        self.eval_values = self.sampled(self.times) if own else stack.sample(samplers, self.times)
        self._slots = np.array([stack.slot[i] for i in sorted(dense) if i in stack.slot], int)
        spans = [stack.columns[i] for i in sorted(dense) if i in stack.columns]
        self._columns = np.array([c for s in spans for c in range(s.start, s.stop)], int)
        quantized = quantized or {}
        self.quantized = quantized
        held = held or {}
        as_stored = stored_values_of(
            {
                i: (s.path, s.values, quantized[i])
                for i, s in samplers.items()
                if i in quantized and s.interpolation != "CUBICSPLINE"
            }
        )
        stored = {
            i: replace(s, values=as_stored[i]) if i in as_stored else s for i, s in samplers.items()
        }
        for i, value in held.items():
            stored[i] = Sampler(samplers[i].times[:1], value[None], "LINEAR", samplers[i].path)
        written = quantized or held
        self.base_values = stack.sample(stored, self.times) if written else self.eval_values
        at_frames = self.eval_values.take(slice(0, None, self.parts))
        self._frame_rotation = at_frames.rotation[:, self._slots]
        turning = [i for i in sorted(dense) if i in stack.slot]  # in the order of _slots
        rounded = [k for k, i in enumerate(turning) if i in quantized]
        if rounded:
            self._frame_rotation[:, rounded] = quantized_values(self._frame_rotation[:, rounded])
        # normalized once here (slerp would normalize both keys of every row): the same bits
        self._frame_rotation = np.ascontiguousarray(normalize(self._frame_rotation))
        self._frame_other = np.ascontiguousarray(at_frames.other[:, self._columns])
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

    def reconstruct(self, rows: np.ndarray, before: np.ndarray, after: np.ndarray) -> Stacked:
        """Sampler values at evaluation rows [R] when each row's frame span is (before,
        after) [R]: the dense samplers interpolated between those frames (eq. 3)."""
        t0, t1 = self.frames[before], self.frames[after]
        u = (self.times[rows] - t0) / (t1 - t0)
        base = self.base_values
        rotation, other = kernels.rebuild_rows(
            (base.rotation, base.other),
            (self._frame_rotation, self._frame_other),
            self._slots,
            self._columns,
            rows,
            (before, after),
            u,
        )
        return Stacked(rotation, other)

    def error_at(
        self,
        rows: np.ndarray,
        values: Stacked,
        limit: float | None = None,
        pass_fail: bool = False,
    ) -> np.ndarray:
        """[R] the largest probe error at evaluation rows [R] of sampler values there (with
        `limit`: exact above it, a bound ≤ limit at or below it: the box corners' bound, or
        with `pass_fail`, for callers that only compare the errors with the limit, the
        cheaper one of bounding spheres where it is within the limit)."""
        posed = self.pose(values, joints=False)
        if self._target is not None:  # the original's poses, read at these rows
            return pose_errors(self.bones, self._target, posed, limit, rows, pass_fail)
        reference = self.pose(self.eval_values.take(rows), joints=False)
        return pose_errors(self.bones, reference, posed, limit, pass_fail=pass_fail)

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
        groups = self.stack.grouped(samplers)

        def errors(part: slice) -> np.ndarray:
            picked = rows[part]
            values = self.stack.sample_groups(groups, self.times[picked])
            return self.error_at(picked, values, limit, pass_fail=True)

        found = [e for _, e in self.per_slice(rows.size, errors)]
        return np.concatenate(found) if found else np.zeros(0)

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

        def errors(part: slice) -> np.ndarray:
            values = self.reconstruct(rows[part], before[part], after[part])
            return self.error_at(rows[part], values, limit, pass_fail=True)

        distance = np.empty(rows.size)
        for part, error in self.per_slice(rows.size, errors):
            distance[part] = error
        return distance
