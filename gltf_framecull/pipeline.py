"""The library entry points: `cull(src, dst, ...)` on files, `transform(asset, ...)` on a
document in memory. Both run the whole pipeline and report.

read → sample → pose → score → select → rewrite → repack → (decimate) → write; the bytes
that are written are parsed back (io.round_trip) and measured against the original
(metrics.py), and frames are restored until the bound holds.
"""

from __future__ import annotations

import copy
import os
import time
from collections import Counter
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from .anim import criteria
from .anim.pose import joint_positions, node_parents, pose, tracked_nodes, world_matrices
from .anim.rewrite import (
    AccessorWriter,
    NewSampler,
    drop_rest_channels,
    is_dense,
    keep_clip_span,
    rewrite_sampler,
    sign_continuous,
    write_samplers,
)
from .anim.sample import Sampler, channels, frame_grid, read_samplers, rest_transforms, sample
from .anim.select import (
    Selection,
    removal_rank,
    select_by_thresholds,
    select_fraction,
    select_within_bound,
)
from .gltf.accessors import COMPONENT_DTYPES, FLOAT
from .gltf.document import (
    Asset,
    AssetError,
    atomic_write,
    file_bytes,
    read_asset,
    round_trip,
    write_asset,
)
from .gltf.prune import animation_bytes, repack
from .gltf.record import NO_RECORD, output_settings, stamp, why_process
from .measure.metrics import AnimationEvaluator, PointError, joint_error, vertex_error
from .measure.probes import Probes, build_probes, model_size
from .mesh import (
    Decimation,
    PrimitiveReport,
    animated_poses,
    check_options,
    decimate_asset,
    triangle_count,
)
from .plan import perchannel

DEFAULT_MAX_ERROR_REL = 0.001
# Named sets of `cull` options (the CLI's --preset; explicit options override them).
# mobile: animation error 0.2% of the model's size (0.6 px on a character 300 px tall) and
# half the triangles of every primitive, where that moves its surface by at most 2% of its
# own size, at rest and in the most bent frames of its animations (6 px at that height for
# a part as tall as the character; at 1%, skinned characters keep three quarters).
PRESETS: dict[str, dict[str, float]] = {
    "mobile": {"max_error_rel": 0.002, "decimate": 0.5, "decimate_error": 0.02},
}
KEY_MODES = ("auto", "shared", "per-channel")
SELECTION_MARGIN = 0.995  # select against 99.5% of the bound: float32 storage costs a little
MAX_REPAIRS = 4  # times the written file may be re-measured and frames restored
SHARE_START, SHARE_STEP, SHARE_ATTEMPTS = 4.0, 4.0, 5  # per-channel share search
UNSUPPORTED_EXTENSIONS = {
    "EXT_meshopt_compression": "its compressed bufferViews cannot be read",
    "KHR_meshopt_compression": "its compressed bufferViews cannot be read",
}


@dataclass
class AnimationReport:
    """What happened to one animation. Errors in scene units; T_a, T_d in scene units."""

    index: int
    name: str
    status: str  # "culled" or "unchanged"
    frames_before: int
    frames_after: int
    keys_before: int
    keys_after: int
    max_joint_error: float = 0.0
    max_vertex_error: float = 0.0
    max_vertex_error_rel: float = 0.0
    ta: float | None = None
    td: float | None = None
    removed_by_sum: int = 0
    removed_by_deviation: int = 0
    keys: str = ""  # "shared" or "per-channel": how the kept keys were chosen
    note: str = ""


@dataclass
class Report:
    """Summary of one `cull` run; `to_dict()` is the CLI's `--json` object."""

    input: str
    output: str
    file_bytes_before: int
    file_bytes_after: int
    animation_bytes_before: int
    animation_bytes_after: int
    max_joint_error: float
    max_vertex_error: float = 0.0
    max_vertex_error_rel: float = 0.0
    model_size: float = 0.0
    error_bound: float | None = None
    probe_points: int = 0
    probe_stride: int = 1
    animations: list[AnimationReport] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    seconds: float = 0.0
    status: str = "processed"  # or "already processed": passed through unchanged (settings.py)
    settings: dict[str, Any] = field(default_factory=dict)  # the record written (settings.py)
    triangles_before: int = 0  # every primitive of every mesh (decimate.triangle_count)
    triangles_after: int = 0
    primitives: list[PrimitiveReport] = field(default_factory=list)  # with decimate options

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _file_bytes(asset: Asset) -> int:
    """Bytes of the file plus the external buffers it references."""
    external = [
        len(data)
        for buffer, data in zip(asset.gltf.get("buffers", []), asset.buffers, strict=True)
        if not buffer.get("uri", "data:").startswith("data:")
    ]
    return asset.path.stat().st_size + sum(external)


def _check_extensions(asset: Asset) -> None:
    for name in asset.gltf.get("extensionsUsed", []):
        if name in UNSUPPORTED_EXTENSIONS:
            raise AssetError(asset.path, f"{name} is not supported: {UNSUPPORTED_EXTENSIONS[name]}")


def unprocessable(asset: Asset, animation: dict[str, Any]) -> str:
    """Why an animation must be left as it is ('' when it can be processed)."""
    targets = [c.get("target", {}) for c in animation.get("channels", [])]
    if not targets:
        return "has no channels"
    if any("node" not in t for t in targets):
        return "has channels without a node target (e.g. KHR_animation_pointer)"
    repeated = [k for k, n in Counter((t["node"], t.get("path")) for t in targets).items() if n > 1]
    if repeated:
        node, path = repeated[0]
        return (
            f"animates the same target more than once ({len(repeated)} targets, e.g. node {node} "
            f"{path}), which glTF forbids"
        )
    nodes = asset.gltf.get("nodes", [])
    for t in targets:
        if not 0 <= t["node"] < len(nodes):
            return f"targets node {t['node']}, which does not exist"
    return ""


@dataclass(frozen=True)
class Mode:
    """How frames are chosen: the paper's `keep` fraction or thresholds, or an error bound."""

    keep: float | None = None
    ta: float | None = None
    td: float | None = None
    max_error: float | None = None
    max_error_rel: float | None = None
    keys: str = "auto"

    @classmethod
    def resolve(cls, keys: str = "auto", **options: float | None) -> Mode:
        """Check the options and fill in the default (max_error_rel = 0.001)."""
        if keys not in KEY_MODES:
            raise ValueError(f"keys must be one of {', '.join(KEY_MODES)}")
        given = {k for k, v in options.items() if v is not None}
        groups = [{"keep"}, {"ta", "td"}, {"max_error"}, {"max_error_rel"}]
        if sum(bool(given & g) for g in groups) > 1:
            raise ValueError("give one of keep, thresholds (ta, td), max_error or max_error_rel")
        keep = options.get("keep")
        if keep is not None and not 0.0 < keep <= 1.0:
            raise ValueError("keep must be in (0, 1]")
        for name in ("ta", "td", "max_error", "max_error_rel"):
            value = options.get(name)
            if value is not None and not value >= 0.0:
                raise ValueError(f"{name} must be a non-negative number")
        if not given:
            return cls(max_error_rel=DEFAULT_MAX_ERROR_REL, keys=keys)
        if keys != "auto" and not given & {"max_error", "max_error_rel"}:
            raise ValueError("keys applies to the error-bounded mode (max_error, max_error_rel)")
        return cls(**options, keys=keys)

    @property
    def bounded(self) -> bool:
        return self.max_error is not None or self.max_error_rel is not None

    def bound(self, size: float) -> float | None:
        """The error bound in scene units for a model of diagonal `size` (None: no bound)."""
        if self.max_error is not None:
            return self.max_error
        return None if self.max_error_rel is None else self.max_error_rel * size


@dataclass
class AnimationPlan:
    """One animation on its way through the pipeline: frames [F] (s), kept [F] bool."""

    index: int
    samplers: dict[int, Sampler]
    frames: np.ndarray
    kept: np.ndarray
    dense: set[int]
    selection: Selection | None = None
    per_channel: dict[int, NewSampler] | None = None  # own keys per sampler, when chosen
    sums: np.ndarray | None = None  # [F] the paper's scores: sum of accelerations (eq. 1)
    deviations: np.ndarray | None = None  # [F] deviation of the accelerations (eq. 2)


@dataclass(frozen=True)
class Geometry:
    """What the error bound is measured on: probes, rest pose [N, 4, 4], lever arms [N]."""

    parents: np.ndarray
    rest: np.ndarray
    probes: Probes
    arms: np.ndarray


def _bytes(new: dict[int, NewSampler]) -> int:
    """Accessor bytes these samplers take (shared input times counted once)."""
    times = {n.times.astype(np.float32).tobytes() for n in new.values()}
    outputs = sum(
        n.output_values.size * COMPONENT_DTYPES[n.component_type].itemsize for n in new.values()
    )
    return sum(len(t) for t in times) + outputs


def _per_channel_attempt(
    asset: Asset,
    plan: AnimationPlan,
    geometry: Geometry,
    rank: np.ndarray,
    share: float,
    lossless: dict[int, NewSampler],
) -> dict[int, NewSampler]:
    """Every LINEAR sampler simplified on its own tolerance: `share` of the bound (scene
    units) split along its chain and divided by how far its values move the probes."""
    chans = channels(asset.gltf["animations"][plan.index])
    depths = perchannel.chain_depths(asset.gltf, chans)
    groups: dict[tuple[str, int], list[tuple[int, np.ndarray, float]]] = {}
    for channel in chans:
        sampler = plan.samplers[channel.sampler]
        if (
            sampler.interpolation != "LINEAR"
            or lossless[channel.sampler].constant
            or sampler.times.size < 3
        ):
            continue
        scale = perchannel.displacement_scale(
            channel, geometry.probes, geometry.arms, geometry.rest, geometry.parents
        )
        tolerance = share / depths[channel.node] / max(scale, 1e-12)
        key_rank = rank[
            np.clip(np.searchsorted(plan.frames, sampler.times), 0, plan.frames.size - 1)
        ]
        width = sampler.values.shape[1]
        groups.setdefault((sampler.path, width), []).append(
            (channel.sampler, key_rank, tolerance)
        )
    new = dict(lossless)
    for members in groups.values():
        indices = [index for index, _, _ in members]
        kept_keys = perchannel.simplify(
            [plan.samplers[i] for i in indices],
            [key_rank for _, key_rank, _ in members],
            [tolerance for _, _, tolerance in members],
        )
        for index, kept in zip(indices, kept_keys, strict=True):
            sampler = plan.samplers[index]
            values = sampler.values[kept]
            if sampler.path == "rotation":
                values = sign_continuous(values)
            new[index] = replace(new[index], times=sampler.times[kept], values=values)
    return new


def _per_channel_samplers(
    asset: Asset,
    plan: AnimationPlan,
    geometry: Geometry,
    rank: np.ndarray,
    evaluator: AnimationEvaluator,
    bound: float,
    beat_bytes: int | None = None,
) -> dict[int, NewSampler] | None:
    """Per-channel keys within the bound, re-measured on the probes (None: none found, or
    none that writes fewer than `beat_bytes` bytes).

    The per-channel tolerances are only a model of how errors add up along the hierarchy,
    so the share of the bound they are given is searched: it starts at SHARE_START × the
    bound, is multiplied by SHARE_STEP while the result stays below 1/SHARE_STEP of the
    bound, or divided by it until the re-measured error meets the bound; one last attempt
    halfway (geometrically) between the largest passing and the smallest failing share.
    Going down, and halfway, an attempt that does not beat `beat_bytes` is not measured:
    going down it ends the search (smaller shares only keep more keys) but for the attempt
    halfway up to the failing share."""
    target = bound * SELECTION_MARGIN
    lossless = _new_samplers(asset, plan, bounded=True, lossless_all=True)

    def attempt(factor: float, bytes_first: bool) -> tuple[dict[int, NewSampler], float]:
        new = _per_channel_attempt(asset, plan, geometry, rank, target * factor, lossless)
        if bytes_first and beat_bytes is not None and _bytes(new) >= beat_bytes:
            return new, np.nan
        rebuilt = {
            i: sample(Sampler(n.times, n.values, n.interpolation, n.path), evaluator.times)
            for i, n in new.items()
        }
        return new, evaluator.error_of(rebuilt, stop_above=target)

    factor, best = SHARE_START, None
    low, high = 0.0, np.inf  # largest share that passed or cannot win; smallest that failed
    for _ in range(SHARE_ATTEMPTS):
        new, error = attempt(factor, bytes_first=high < np.inf)
        if np.isnan(error):  # too many bytes here: only a share above this one can win
            low = factor
            break
        if error <= target:
            best, low = new, factor
            if high < np.inf or error > target / SHARE_STEP:
                break
            factor *= SHARE_STEP
        else:
            high = factor
            if best is not None:
                break
            factor /= SHARE_STEP
    if low > 0 and high < np.inf:
        new, error = attempt(float(np.sqrt(low * high)), bytes_first=True)
        if error <= target:
            best = new
    return best


def _plan_animation(
    asset: Asset, index: int, mode: Mode, geometry: Geometry, bound: float | None
) -> AnimationPlan:
    """Score the frames of one animation (eq. 1, eq. 2) and choose the ones to keep."""
    animation = asset.gltf["animations"][index]
    samplers = read_samplers(asset, animation)
    frames = frame_grid([s.times for s in samplers.values()])
    parents, probes = geometry.parents, geometry.probes
    world = pose(asset, animation, frames, parents, samplers)
    positions = joint_positions(world, tracked_nodes(asset.gltf, channels(animation)))
    accelerations = criteria.joint_accelerations(positions, frames)  # eq. (1)
    sums = criteria.acceleration_sums(accelerations)
    deviations = criteria.acceleration_deviations(accelerations)  # eq. (2)
    if bound is None:
        selection = (
            select_by_thresholds(sums, deviations, mode.ta, mode.td)
            if mode.keep is None
            else select_fraction(sums, deviations, mode.keep)
        )
        return AnimationPlan(
            index,
            samplers,
            frames,
            selection.kept,
            set(samplers),
            selection,
            sums=sums,
            deviations=deviations,
        )
    dense = {i for i, s in samplers.items() if is_dense(s, frames.size)}
    evaluator = AnimationEvaluator(asset, index, parents, probes, samplers, frames, dense)
    splines = {i for i in dense if samplers[i].interpolation == "CUBICSPLINE"}
    if splines and evaluator.all_frames_error() > bound * SELECTION_MARGIN:
        # LINEAR keys cannot follow these curves within the bound: keep them CUBICSPLINE.
        dense -= splines
        evaluator = AnimationEvaluator(asset, index, parents, probes, samplers, frames, dense)
    rank = removal_rank(sums, deviations)
    plan = AnimationPlan(
        index,
        samplers,
        frames,
        np.ones(frames.size, bool),
        dense,
        sums=sums,
        deviations=deviations,
    )
    if mode.keys != "per-channel":
        plan.kept = select_within_bound(rank, evaluator.span_error, bound * SELECTION_MARGIN)
    if mode.keys != "shared":
        beat = None if mode.keys == "per-channel" else _bytes(_new_samplers(asset, plan, True))
        own = _per_channel_samplers(asset, plan, geometry, rank, evaluator, bound, beat)
        if own is not None and (beat is None or _bytes(own) < beat):
            plan.per_channel = own
    return plan


def _new_samplers(
    asset: Asset, plan: AnimationPlan, bounded: bool, lossless_all: bool = False
) -> dict[int, NewSampler]:
    animation = asset.gltf["animations"][plan.index]
    kept_times = plan.frames[plan.kept]
    new = {}
    for sampler_index, sampler in plan.samplers.items():
        output = asset.gltf["accessors"][animation["samplers"][sampler_index]["output"]]
        new[sampler_index] = rewrite_sampler(
            sampler,
            kept_times,
            output.get("componentType", FLOAT),
            bool(output.get("normalized", False)),
            lossless=lossless_all or (bounded and sampler_index not in plan.dense),
        )
    return new


def _frames_to_restore(plan: AnimationPlan, per_time: np.ndarray, bound: float) -> np.ndarray:
    """Removed frames next to the evaluation times [2F − 1] whose error exceeds the bound."""
    rows = np.flatnonzero(per_time > bound)
    frames = np.unique(np.concatenate([rows // 2, (rows + 1) // 2]))
    return frames[~plan.kept[frames]]


def _driven_elsewhere(doc: dict[str, Any], animation_index: int) -> set[tuple[int, str]]:
    """(node, path) pairs that animations other than `animation_index` drive."""
    return {
        (c["target"]["node"], c["target"].get("path"))
        for i, a in enumerate(doc.get("animations", []))
        if i != animation_index
        for c in a.get("channels", [])
        if "node" in c.get("target", {})
    }


def _build(
    original: Asset,
    plans: list[AnimationPlan],
    bounded: bool,
    decimation: Decimation | None = None,
) -> tuple:
    """The rewritten document and its merged buffer; (asset, new samplers, warnings).
    `decimation`: simplified mesh primitives to write too (the old geometry is pruned)."""
    doc = copy.deepcopy(original.gltf)
    writer = AccessorWriter(doc, buffer_index=len(original.buffers))
    written = {}
    for plan in plans:
        new = (
            plan.per_channel.copy() if plan.per_channel else _new_samplers(original, plan, bounded)
        )
        new = drop_rest_channels(doc, plan.index, new, _driven_elsewhere(doc, plan.index))
        keep_clip_span(new, float(plan.frames[0]), float(plan.frames[-1]))
        write_samplers(doc, plan.index, new, writer)
        written[plan.index] = new
    new_data = writer.finish()
    buffers = list(original.buffers)
    if new_data:
        doc.setdefault("buffers", []).append({"byteLength": len(new_data)})
        buffers.append(new_data)
    mesh_data = decimation.apply(doc, buffer_index=len(buffers)) if decimation else b""
    if mesh_data:
        doc.setdefault("buffers", []).append({"byteLength": len(mesh_data)})
        buffers.append(mesh_data)
    merged, warnings = repack(doc, buffers)
    result = Asset(
        original.path,
        doc,
        [merged] if merged else [],
        original.source_dir,
        pretty_json=original.pretty_json,
        embedded_buffers=original.embedded_buffers,
    )
    return result, written, warnings


_ALREADY = "already processed with these settings"


def _same_file(a: Path, b: Path) -> bool:
    return a.exists() and b.exists() and os.path.samefile(a, b)


def _in_place_buffer_uri(original: Asset, dst: Path) -> str | None:
    """A .gltf written over itself keeps its external buffer's name (None: `dst`-stem.bin)."""
    if dst.suffix.lower() != ".gltf" or not _same_file(original.path, dst):
        return None
    uris = [b.get("uri", "") for b in original.gltf.get("buffers", [])]
    return next((u for u in uris if u and not u.startswith("data:")), None)


def _pass_through(original: Asset, dst: Path) -> None:
    """Give `dst` the already processed input unchanged: a .glb byte for byte, a .gltf
    re-serialized with its buffer as `dst`-stem.bin; nothing is written when `dst` is it."""
    if _same_file(original.path, dst):
        return
    if original.path.suffix.lower() == dst.suffix.lower() == ".glb":
        atomic_write({dst: original.path.read_bytes()})
    else:
        write_asset(original, dst)


def _passed_report(original: Asset, settings: dict[str, Any], started: float) -> Report:
    """The report of an input already processed with these settings."""
    size = _file_bytes(original) if original.path.exists() else 0
    reports = []
    for index, animation in enumerate(original.gltf.get("animations", [])):
        try:
            samplers = read_samplers(original, animation).values()
        except (AssetError, KeyError, TypeError, IndexError):
            samplers = []
        frames = int(frame_grid([s.times for s in samplers]).size) if samplers else 0
        keys = sum(s.times.size for s in samplers)
        name = animation.get("name") or f"animation {index}"
        reports.append(
            AnimationReport(index, name, "unchanged", frames, frames, keys, keys, note=_ALREADY)
        )
    return Report(
        input=str(original.path),
        output=str(original.path),
        file_bytes_before=size,
        file_bytes_after=size,
        animation_bytes_before=animation_bytes(original.gltf),
        animation_bytes_after=animation_bytes(original.gltf),
        max_joint_error=0.0,
        animations=reports,
        seconds=time.perf_counter() - started,
        status="already processed",
        settings=settings,
        triangles_before=triangle_count(original.gltf),
        triangles_after=triangle_count(original.gltf),
    )


@dataclass
class Result:
    """What `transform` gives: the new document (in memory), its report, and for the HTML
    report the plans and errors [per animation index] behind it."""

    asset: Asset
    report: Report
    plans: list[AnimationPlan] = field(default_factory=list)
    errors: dict[int, PointError] = field(default_factory=dict)
    measured: Asset | None = None  # `asset` as parsed back from its bytes (io.round_trip)


@threadpool_limits.wrap(limits=1, user_api="blas")  # small products: threads only spin
def transform(
    asset: Asset,
    *,
    keep: float | None = None,
    ta: float | None = None,
    td: float | None = None,
    max_error: float | None = None,
    max_error_rel: float | None = None,
    keys: str = "auto",
    decimate: float | None = None,
    decimate_error: float | None = None,
    force: bool = False,
) -> Result:
    """The whole pipeline on a document in memory; `asset` itself is not changed.

    The options are `cull`'s (see there). The result is measured as a reader sees it: it is
    serialized to GLB bytes and parsed back (`io.round_trip`), and frames are restored
    until the bound holds. An asset already processed with the same settings comes back as
    it is, with `report.status == "already processed"` (unless `force`).
    Raises `AssetError` for bad input and `ValueError` for bad options.
    """
    options = dict(locals())  # first: the arguments only; every keyword option is recorded
    started = time.perf_counter()
    settings = output_settings(options)
    mode = Mode.resolve(
        keys=keys, keep=keep, ta=ta, td=td, max_error=max_error, max_error_rel=max_error_rel
    )
    check_options(decimate, decimate_error)
    original = asset
    why = "processed again from scratch (force)" if force else why_process(original, settings)
    if not why:
        return Result(original, _passed_report(original, settings, started), measured=original)
    _check_extensions(original)
    parents = node_parents(original)
    rest = world_matrices(original, rest_transforms(original.gltf), parents)[0]
    size = model_size(original, rest)
    probes = build_probes(original, rest, size)
    bound = mode.bound(size)
    per_channel = bound is not None and mode.keys != "shared"
    arms = perchannel.lever_arms(original.gltf, probes, rest) if per_channel else None
    geometry = Geometry(parents, rest, probes, arms)
    plans: list[AnimationPlan] = []
    reports: list[AnimationReport] = []
    warnings: list[str] = []
    for index, animation in enumerate(original.gltf.get("animations", [])):
        name = animation.get("name") or f"animation {index}"
        reason = unprocessable(original, animation)
        if not reason:
            try:
                plans.append(_plan_animation(original, index, mode, geometry, bound))
            except AssetError as exc:
                reason = f"cannot be read ({exc.problem})"
        if reason:
            warnings.append(f"animation {name!r} {reason}; left unchanged")
        reports.append(
            AnimationReport(
                index, name, "unchanged" if reason else "culled", 0, 0, 0, 0, note=reason
            )
        )
    decimation = None
    if decimate is not None or decimate_error is not None:
        poses = animated_poses(original, parents, [p.index for p in plans])
        decimation = decimate_asset(original, decimate, decimate_error, poses)
    for attempt in range(MAX_REPAIRS + 1):
        result, written, build_warnings = _build(original, plans, mode.bounded, decimation)
        stamp_warning = stamp(result, settings)
        readback = round_trip(result)
        errors = {p.index: vertex_error(original, readback, p.index, probes) for p in plans}
        if bound is None or attempt == MAX_REPAIRS:
            break
        restore = {p.index: _frames_to_restore(p, errors[p.index].per_time, bound) for p in plans}
        over = [p for p in plans if p.per_channel and errors[p.index].maximum > bound]
        if not any(r.size for r in restore.values()) and not over:
            break
        for plan in plans:
            if plan.per_channel and errors[plan.index].maximum > bound:
                plan.per_channel = None  # fall back to the verified shared frames
            elif not plan.per_channel:
                plan.kept[restore[plan.index]] = True
    warnings += (decimation.warnings if decimation else []) + build_warnings
    if why != NO_RECORD:
        warnings.append(f"{why}; errors are measured against this input")
    warnings += [stamp_warning] if stamp_warning else []
    for plan in plans:
        animation_report = reports[plan.index]
        _fill_animation_report(animation_report, plan, written[plan.index])
        animation_report.max_joint_error = joint_error(original, readback, plan.index).maximum
        animation_report.max_vertex_error = errors[plan.index].maximum
        animation_report.max_vertex_error_rel = animation_report.max_vertex_error / size
        if bound is not None and animation_report.max_vertex_error > bound:
            warnings.append(
                f"animation {animation_report.name!r}: error "
                f"{animation_report.max_vertex_error:.3g} exceeds the bound {bound:.3g} "
                "(quantized output)"
            )
    culled = [r for r in reports if r.status == "culled"]
    glb = readback.path
    summary = Report(
        input=str(original.path),
        output=str(glb),
        file_bytes_before=_file_bytes(original) if original.path.exists() else 0,
        file_bytes_after=sum(len(b) for b in file_bytes(result, glb).values()),
        animation_bytes_before=animation_bytes(original.gltf),
        animation_bytes_after=animation_bytes(readback.gltf),
        max_joint_error=max((r.max_joint_error for r in culled), default=0.0),
        max_vertex_error=max((r.max_vertex_error for r in culled), default=0.0),
        max_vertex_error_rel=max((r.max_vertex_error_rel for r in culled), default=0.0),
        model_size=size,
        error_bound=bound,
        probe_points=probes.count,
        probe_stride=probes.stride,
        animations=reports,
        warnings=warnings,
        seconds=time.perf_counter() - started,
        settings=settings,
        triangles_before=triangle_count(original.gltf),
        triangles_after=triangle_count(readback.gltf),
        primitives=decimation.reports if decimation else [],
    )
    return Result(result, summary, plans, errors, readback)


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


def cull(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str] | None = None,
    *,
    keep: float | None = None,
    ta: float | None = None,
    td: float | None = None,
    max_error: float | None = None,
    max_error_rel: float | None = None,
    keys: str = "auto",
    decimate: float | None = None,
    decimate_error: float | None = None,
    report: str | os.PathLike[str] | None = None,
    force: bool = False,
) -> Report:
    """Remove animation frames from `src` and write the result to `dst` (default: `src`,
    in place; a .gltf keeps its .bin's name).

    Give one mode (default: max_error_rel=0.001):
    - max_error: keep the fewest frames with which no probe point (skinned vertex, rigid
      vertex, virtual point) moves more than this from the original (scene units);
    - max_error_rel: the same bound as a fraction of the model's rest bounding-box diagonal;
    - keep: the paper's criteria keep this fraction of each animation's frames;
    - ta, td: the paper's thresholds T_a and T_d (scene units), either or both.
    keys (error-bounded mode): "shared" frames for all samplers of an animation (the
    paper), "per-channel" keys, or "auto": whichever writes fewer bytes within the bound.
    decimate: also simplify every triangle primitive to this fraction (0 < F ≤ 1) of its
    triangles (decimate.py: skin, texture seams and every attribute kept); decimate_error:
    stop earlier where the surface would move more than this fraction of the primitive's
    bounding-box diagonal (alone: simplify as far as that allows).
    report: also write a self-contained HTML report of the run to this path (report.py;
    needs matplotlib, the `report` extra).
    The output records these settings in `asset.extras["gltf-framecull"]` (settings.py):
    every keyword option but force and report counts. An input that already carries a record
    with the same settings is passed through unchanged (copied to `dst`, nothing to do when
    `dst` is `src`) and the report says "already processed"; force: process it again, from
    the file as it is.
    Raises `AssetError` for bad input (then nothing is written), `ValueError` for bad options.
    """
    report_path = None if report is None else Path(report)
    if report_path is not None:
        from .shell.report import write_report  # needs matplotlib: fails before anything is written
    started = time.perf_counter()
    original = read_asset(src)
    dst = Path(src if dst is None else dst)
    done = transform(  # its report's byte counts are taken before `dst` (maybe `src`) changes
        original,
        keep=keep,
        ta=ta,
        td=td,
        max_error=max_error,
        max_error_rel=max_error_rel,
        keys=keys,
        decimate=decimate,
        decimate_error=decimate_error,
        force=force,
    )
    summary = done.report
    if summary.status == "already processed":
        _pass_through(original, dst)
    else:
        buffer_uri = _in_place_buffer_uri(original, dst)
        summary.file_bytes_after = write_asset(done.asset, dst, buffer_uri=buffer_uri)
    summary.input, summary.output = str(src), str(dst)
    summary.seconds = time.perf_counter() - started
    if report_path is not None:
        write_report(report_path, summary, original, done.measured, done.plans, done.errors)
    return summary
