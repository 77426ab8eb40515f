"""The steps of `transform`, in order: prepare → plan → decimate → measure_and_repair
(build, write in memory, measure, restore frames) → summarize; `plan_and_measure` runs the
middle three, once, or with meshopt filters once per share of the bound the frames take.

Each step reads and fills one `Run`; each is short enough to read beside the pipeline.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Collection
from contextlib import suppress
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

from ..anim.pose import world_matrices
from ..anim.sample import frame_grid, keep_samplers
from ..anim.stack import rest_transforms
from ..fork import FORK_MIN_KEYS, spread, spreads
from ..gltf.accessors import decoded_once
from ..gltf.compress import Compression, compression_for
from ..gltf.document import Asset, AssetError, parse_asset, serialize
from ..gltf.primitives import triangle_count
from ..gltf.prune import animation_bytes
from ..gltf.record import NO_RECORD, stamp
from ..gltf.scene import input_counts, node_parents
from ..measure.metrics import PointError, keep_poses, kept_poses, vertex_error
from ..measure.probes import build_probes, model_size
from ..options import Options
from ..plan import perchannel
from ..plan.planner import plan_animation
from ..plan.state import (
    AnimationPlan,
    Geometry,
    drop_quantization,
    frames_to_restore,
    release_held,
    repair_fit,
    repeated_targets,
    unprocessable,
)
from ..results import AnimationReport, AnimationStatus, Report
from .build import Built, build
from .filters import choose_filters, refine_exponents, refine_levels, searches_filters
from .magnitude import check_measurable
from .passthrough import input_bytes

if TYPE_CHECKING:  # the mesh stage is loaded only to decimate
    from ..mesh import Decimation

# The animations are planned on forked copies where the work besides the largest one's
# (what a copy can take off this process's path) is this many frames (`planning_work`) or
# more: a fork, its copy's pickled plans and poses and the pages it makes this process copy
# cost 8-10 ms. Alternating runs, best of 9: the quad creature (149 frames besides its
# largest) 221 -> 204 ms forked; bird (100) and Fox (96) 3-7 ms slower forked.
FORK_MIN_MOVED_WORK = 120.0
MAX_REPAIRS = 4  # times the written file may be re-measured and frames restored
# With meshopt filters on the keys: the shares of the bound the frame selection is given
# (the rest is left to the filters' bits); the smallest file measured within the bound wins.
FRAME_SHARES = (1.0, 0.85, 0.7)


@dataclass(eq=False)
class Run:
    """One run of `transform`, filled by its steps in order."""

    original: Asset
    options: Options
    settings: dict
    why: str  # why the input is processed (gltf/record.py)
    started: float
    geometry: Geometry | None = None
    size: float = 0.0  # the model's rest bounding-box diagonal (scene units)
    bound: float | None = None  # scene units; None: no bound (the paper's modes)
    frame_share: float = 1.0  # of the bound, what the frame selection may use
    plans: list[AnimationPlan] = field(default_factory=list)
    reports: list[AnimationReport] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    decimation: Decimation | None = None
    built: Built | None = None
    stamp_warning: str = ""
    readback: Asset | None = None  # the output as parsed back from its GLB bytes
    glb: bytes = b""  # those bytes
    compression: Compression | None = None  # how the output is compressed (gltf/compress.py)
    errors: dict[int, PointError] = field(default_factory=dict)


def planning_work(gltf: dict[str, Any], indices: list[int]) -> list[float]:
    """The planning work of each animation, estimated in frames: its longest sampler's key
    count (the rows posed grow with the frames, whatever the samplers), a 40th of all its
    keys (their rewriting), and 15 for what every plan costs (on the quad creature a plan
    of 150 frames took 48 ms, one of 17 frames 10 ms, one of 2 frames 5 ms)."""
    work = []
    for index in indices:
        counts = input_counts(gltf, index)
        work.append(max(counts, default=0) + sum(counts) / 40 + 15.0)
    return work


def prepare(run: Run) -> None:
    """The geometry the bound is measured on: hierarchy, rest pose, model size, probes,
    lever arms (error-bounded mode only), and the bound in scene units."""
    original = run.original
    parents = node_parents(original)
    check_measurable(original, parents)
    rest = world_matrices(original, rest_transforms(original.gltf), parents)[0]
    run.size = model_size(original, rest)
    probes = build_probes(original, rest, run.size)
    check_measurable(original, parents, probes)
    run.bound = run.options.bound(run.size)
    if run.bound is not None and not math.isfinite(run.bound):  # 1e308 × the model size
        problem = f"the error bound, {run.options.max_error_rel:g} of the model size "
        raise AssetError(original.path, problem + f"{run.size:.4g}, is too large to compute")
    arms = perchannel.lever_arms(probes, rest, parents) if run.bound is not None else None
    run.geometry = Geometry(parents, rest, probes, arms)


def _matrix_targets(asset: Asset, index: int) -> None:
    """Refuse channels that animate a node given by `matrix` (glTF 2.0 §3.5.2 forbids it)."""
    nodes = asset.gltf.get("nodes", [])
    for j, channel in enumerate(asset.gltf["animations"][index]["channels"]):
        node = channel["target"].get("node")
        if node is not None and "matrix" in nodes[node]:
            where = f"/animations/{index}/channels/{j}/target"
            raise AssetError(asset.path, f"animates node {node}, which has a matrix", where)


def plan(run: Run) -> None:
    """A plan per animation that can be processed; a report (and warning) for every one.
    An animation the tool cannot decode refuses the file (AssetError), or with
    `keep_invalid` is left unchanged with a warning."""
    original = run.original
    animations = original.gltf.get("animations", [])
    parents, probes = run.geometry.parents, run.geometry.probes
    each = [i for i, animation in enumerate(animations) if not unprocessable(original, animation)]
    work = planning_work(original.gltf, each)
    pays = sum(work) - max(work, default=0.0) >= FORK_MIN_MOVED_WORK
    forks = spreads(len(each), pays)
    # Checked all at once here (and only when that fails, one by one, to name the one that
    # does); where the plans fork, each plan checks and decodes its own animation instead,
    # in the copy that makes it.
    measurable: set[int] = set()
    if not forks:
        with suppress(AssetError):
            check_measurable(original, parents, probes, each)
            measurable = set(each)
    bound = None if run.bound is None else run.bound * run.frame_share

    def planned_with_poses(index: int) -> tuple[AnimationPlan, dict]:
        """The plan, and the original's poses it made (which the final measure uses)."""
        _matrix_targets(original, index)
        if index not in measurable:
            check_measurable(original, parents, probes, index)
        found = plan_animation(original, index, run.options, run.geometry, bound)
        return found, kept_poses(original, index, probes)

    with spread(planned_with_poses, each, pays, work) as result:
        for index, animation in enumerate(animations):
            _plan_one(run, index, animation, result)


def _plan_one(
    run: Run, index: int, animation: dict[str, Any], planned: Callable[[int], tuple]
) -> None:
    """Plan one animation (planned(index) → the plan and the original's poses it made), or
    leave it unchanged, with its report and warnings."""
    name = animation.get("name") or f"animation {index}"
    reason = unprocessable(run.original, animation)
    if not reason:
        try:
            found, poses = planned(index)
            keep_samplers(run.original, animation, found.samplers)
            keep_poses(run.original, index, poses, run.geometry.probes)
            run.plans.append(found)
            if repeats := repeated_targets(animation):
                run.warnings.append(
                    f"animation {name!r} repeats {len(repeats)} targets with the same "
                    "keys (glTF forbids repeats): each written once"
                )
        except AssetError as exc:
            if not run.options.keep_invalid:
                raise
            reason = f"cannot be read ({exc.problem})"
    if reason:
        run.warnings.append(f"animation {name!r} {reason}; left unchanged")
    status = AnimationStatus.UNCHANGED if reason else AnimationStatus.CULLED
    run.reports.append(AnimationReport(index, name, status, 0, 0, 0, 0, note=reason))


def plan_and_measure(run: Run) -> Run:
    """plan → decimate → measure_and_repair. When meshopt filters will be searched (the
    keys compressed, in the error-bounded mode, quantization allowed), once per share of
    FRAME_SHARES: fewer frames leave less of the bound to the filters' bits, and which
    writes the smaller file depends on the keys; and where some animation chose per-channel
    keys (by their uncompressed bytes), once more with those on shared frames, which often
    compress smaller (one input and one filtered view per path). The run of the smallest
    GLB is returned (each measured within the bound by its own final measure), its
    QUATERNION levels lowered by quarter bits (`refine_levels`), then its EXPONENTIAL
    filter bits on their own (`refine_exponents`), where that holds and writes less."""
    best: Run | None = None
    filtered = searches_filters(run)
    for share in FRAME_SHARES if filtered else (1.0,):
        attempt = replace(run, frame_share=share, plans=[], reports=[], warnings=[*run.warnings])
        plan(attempt)
        if best is None:
            decimate(attempt)
        else:
            attempt.decimation = best.decimation  # the same meshes whatever the frames
        for each in _key_alternatives(attempt) if filtered else [attempt]:
            measure_and_repair(each)
            if best is None or len(each.glb) < len(best.glb):
                best = each
    if filtered:
        refine_levels(best, _build_and_measure)
        refine_exponents(best, _build_and_measure)
    return best


def _key_alternatives(run: Run) -> list[Run]:
    """The planned run, and where some animation chose per-channel keys, a copy with every
    animation on its shared frames."""
    if not any(p.per_channel for p in run.plans):
        return [run]
    return [run, _on_shared_frames(run)]


def _on_shared_frames(run: Run) -> Run:
    """A copy of a planned run with every animation on its shared frames (no per-channel
    keys); the plans copied, since measure_and_repair changes them."""
    plans = [
        replace(
            p,
            kept=p.kept.copy(),
            dense=set(p.dense),
            quantized=dict(p.quantized),
            held=dict(p.held),
            per_channel=None,
            pinned=None if p.pinned is None else p.pinned.copy(),
        )
        for p in run.plans
    ]
    reports = [replace(r) for r in run.reports]
    return replace(run, plans=plans, reports=reports, warnings=[*run.warnings])


def decimate(run: Run) -> None:
    """Simplified primitives, when asked for (mesh/)."""
    if not run.options.decimating:
        return
    from ..mesh import animated_poses, decimate_asset

    poses = animated_poses(run.original, run.geometry.parents, [p.index for p in run.plans])
    run.decimation = decimate_asset(
        run.original, run.options.decimate, run.options.decimate_error, poses
    )


def _build_and_measure(run: Run, trial: Collection[int] = ()) -> None:
    """Build the output, stamp its record, serialize it once as GLB and measure what a
    reader of those bytes sees against the original; for a `trial` of filter bits, only the
    animations it names, each only as far as whether it is within the bound
    (vertex_error's `limit`): a trial's errors are never reported."""
    run.built = build(run.original, run.plans, run.options.bounded, run.decimation, run.compression)
    with decoded_once(run.built.asset):  # samplers share their key times: each read once
        run.stamp_warning = stamp(run.built.asset, run.settings)
    path = run.built.asset.path.with_suffix(".glb")
    run.glb = serialize(run.built.asset, path)[path]
    try:
        run.readback = parse_asset(path, run.glb)
    except AssetError as exc:  # the tool's own output: a bug, not bad input
        raise RuntimeError(f"the output fails the strict reader: {exc.problem}") from exc
    run.readback.source_dir = run.built.asset.source_dir
    probes = run.geometry.probes
    with decoded_once(run.readback):

        def measured(index: int) -> PointError:
            limit = run.bound if trial else None
            return vertex_error(run.original, run.readback, index, probes, limit)

        indices = [p.index for p in run.plans if not trial or p.index in trial]
        keys = [sum(input_counts(run.original.gltf, i)) for i in indices]
        with spread(measured, indices, sum(keys) >= FORK_MIN_KEYS, keys) as result:
            run.errors = {i: result(i) for i in indices}


def measure_and_repair(run: Run) -> None:
    """Build and measure; in the error-bounded mode restore the removed frames next to
    where the written file exceeds the bound (or give up per-channel keys that exceed
    it), up to MAX_REPAIRS times; then the bits of the meshopt filters on its keys, when
    compressed (pipeline/filters.py)."""
    run.compression = compression_for(run.original.gltf, run.options)
    for attempt in range(MAX_REPAIRS + 1):
        _build_and_measure(run)
        if run.bound is None or attempt == MAX_REPAIRS:
            break
        errors, bound = run.errors, run.bound
        restore = {
            p.index: frames_to_restore(p, errors[p.index].per_time, bound) for p in run.plans
        }
        over = [p for p in run.plans if errors[p.index].maximum > bound]
        if not any(r.size for r in restore.values()) and not over:
            break
        for p in over:
            per_time = errors[p.index].per_time
            if p.per_channel:
                p.per_channel = None  # fall back to the verified shared frames
            elif p.fitted and attempt < MAX_REPAIRS - 1 and repair_fit(p, per_time, bound):
                pass  # frames restored or keys pinned where the fitted keys exceed it
            elif (p.held or p.quantized) and (
                not restore[p.index].size or attempt == MAX_REPAIRS - 1
            ):  # over at its kept frames, or at the last repair: held channels, then floats
                if not release_held(p) or attempt == MAX_REPAIRS - 1:
                    drop_quantization(p)
            else:
                p.kept[restore[p.index]] = True
    choose_filters(run, _build_and_measure)


def _fill_animation_report(report: AnimationReport, plan: AnimationPlan, new: dict) -> None:
    """Frames, keys and the selection's thresholds of one planned animation."""
    report.frames_before = int(plan.frames.size)
    report.frames_after = int(frame_grid([n.times for n in new.values()]).size)
    report.keys_before = sum(s.times.size for s in plan.samplers.values())
    report.keys_after = sum(n.times.size for n in new.values())
    report.keys = "per-channel" if plan.per_channel else "shared"
    if plan.selection is not None:
        report.ta, report.td = plan.selection.ta, plan.selection.td
        report.removed_by_sum = plan.selection.removed_by_sum
        report.removed_by_deviation = plan.selection.removed_by_deviation


def _report_animations(run: Run) -> None:
    """Each planned animation's report, with a warning where the written file exceeds the
    bound."""
    for plan_ in run.plans:
        report = run.reports[plan_.index]
        _fill_animation_report(report, plan_, run.built.written[plan_.index])
        report.max_joint_error = run.errors[plan_.index].joint_maximum
        report.max_vertex_error = run.errors[plan_.index].maximum
        report.max_vertex_error_rel = report.max_vertex_error / run.size
        if run.bound is not None and report.max_vertex_error > run.bound:
            run.warnings.append(
                f"animation {report.name!r}: error {report.max_vertex_error:.3g} exceeds the "
                f"bound {run.bound:.3g} (quantized output)"
            )


def summarize(run: Run) -> Report:
    """The report of the document `transform` returns (`output` None: nothing written)."""
    original, readback = run.original, run.readback
    run.warnings += (run.decimation.warnings if run.decimation else []) + run.built.warnings
    if run.why != NO_RECORD:
        run.warnings.append(f"{run.why}; errors are measured against this input")
    run.warnings += [run.stamp_warning] if run.stamp_warning else []
    _report_animations(run)
    culled = [r for r in run.reports if r.status == AnimationStatus.CULLED]
    report = Report(
        input=str(original.path),
        output=None,
        file_bytes_before=input_bytes(original) if original.path.exists() else 0,
        file_bytes_after=len(run.glb),
        animation_bytes_before=animation_bytes(original.gltf),
        animation_bytes_after=animation_bytes(readback.gltf),
        max_joint_error=max((r.max_joint_error for r in culled), default=0.0),
        max_vertex_error=max((r.max_vertex_error for r in culled), default=0.0),
        max_vertex_error_rel=max((r.max_vertex_error_rel for r in culled), default=0.0),
        model_size=run.size,
        error_bound=run.bound,
        probe_points=run.geometry.probes.count,
        probe_stride=run.geometry.probes.stride,
        vertices_covered=run.geometry.probes.vertices,
        virtual_points=4 * run.geometry.probes.virtual_nodes.size,
        animations=run.reports,
        warnings=run.warnings,
        seconds=time.perf_counter() - run.started,
        settings=run.settings,
        triangles_before=triangle_count(original.gltf),
        triangles_after=triangle_count(readback.gltf),
        primitives=run.decimation.reports if run.decimation else [],
    )
    return _finite(report)


def _finite(report: Report) -> Report:
    """The report, every number in it finite: values too large to measure are refused
    before (magnitude.py), so a NaN or an infinity here is a bug (RuntimeError), never a
    result printed with exit 0."""
    stack: list[tuple[str, Any]] = [("", report.to_dict())]
    while stack:
        where, value = stack.pop()
        if isinstance(value, float) and not math.isfinite(value):
            raise RuntimeError(f"the report's {where.lstrip('/')} is {value}")
        if isinstance(value, dict):
            stack += [(f"{where}/{k}", v) for k, v in value.items()]
        elif isinstance(value, list):
            stack += [(f"{where}/{i}", v) for i, v in enumerate(value)]
    return report
