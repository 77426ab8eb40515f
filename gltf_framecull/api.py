"""The library entry point: `cull(src, dst, ...)` runs the whole pipeline and reports.

read → sample → pose → score → select → rewrite → repack → write, then the written file is
read back from disk and measured against the original (metrics.py).
"""

from __future__ import annotations

import copy
import os
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import criteria
from .accessors import FLOAT
from .animation import Sampler, channels, frame_grid, read_samplers
from .io import Asset, AssetError, read_asset, write_asset
from .metrics import joint_error
from .repack import animation_bytes, repack
from .rewrite import AccessorWriter, NewSampler, rewrite_sampler, write_samplers
from .select import Selection, select_by_thresholds, select_fraction
from .skeleton import joint_positions, node_parents, pose, tracked_nodes

DEFAULT_KEEP = 0.7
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
    ta: float | None = None
    td: float | None = None
    removed_by_sum: int = 0
    removed_by_deviation: int = 0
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
    animations: list[AnimationReport] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    seconds: float = 0.0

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


def _select(
    sums: np.ndarray, deviations: np.ndarray, keep: float | None, ta: float | None, td: float | None
) -> Selection:
    if ta is None and td is None:
        return select_fraction(sums, deviations, DEFAULT_KEEP if keep is None else keep)
    return select_by_thresholds(sums, deviations, ta, td)


def _cull_animation(
    asset: Asset,
    index: int,
    parents: np.ndarray,
    options: dict[str, float | None],
) -> tuple[Selection, dict[int, Sampler], dict[int, NewSampler], np.ndarray]:
    """Score and select the frames of one animation, and build its new samplers."""
    animation = asset.gltf["animations"][index]
    samplers = read_samplers(asset, animation)
    times = frame_grid([s.times for s in samplers.values()])
    world = pose(asset, animation, times, parents, samplers)
    positions = joint_positions(world, tracked_nodes(asset.gltf, channels(animation)))
    accelerations = criteria.joint_accelerations(positions, times)  # eq. (1)
    sums = criteria.acceleration_sums(accelerations)
    deviations = criteria.acceleration_deviations(accelerations)  # eq. (2)
    selection = _select(sums, deviations, **options)
    kept_times = times[selection.kept]
    new = {}
    for sampler_index, sampler in samplers.items():
        output = asset.gltf["accessors"][animation["samplers"][sampler_index]["output"]]
        component_type = output.get("componentType", FLOAT)
        normalized = bool(output.get("normalized", False))
        new[sampler_index] = rewrite_sampler(sampler, kept_times, component_type, normalized)
    return selection, samplers, new, times


def cull(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str],
    *,
    keep: float | None = None,
    ta: float | None = None,
    td: float | None = None,
) -> Report:
    """Remove animation frames from `src` and write the result to `dst`.

    keep: fraction of each animation's frames to keep (default 0.7 when no threshold is
    given). ta, td: the paper's thresholds T_a (sum of joint accelerations) and T_d
    (their deviation, eq. 2), scene units; either or both, instead of `keep`.
    Raises `AssetError` for bad input; then nothing is written.
    """
    started = time.perf_counter()
    if keep is not None and not 0.0 < keep <= 1.0:
        raise ValueError("keep must be in (0, 1]")
    if (ta is not None or td is not None) and keep is not None:
        raise ValueError("give either keep or thresholds (ta, td), not both")
    original = read_asset(src)
    _check_extensions(original)
    parents = node_parents(original)
    doc = copy.deepcopy(original.gltf)
    writer = AccessorWriter(doc, buffer_index=len(original.buffers))
    reports: list[AnimationReport] = []
    warnings: list[str] = []
    for index, animation in enumerate(original.gltf.get("animations", [])):
        name = animation.get("name") or f"animation {index}"
        reason = unprocessable(original, animation)
        samplers: dict[int, Sampler] = {}
        if not reason:
            try:
                selection, samplers, new, times = _cull_animation(
                    original, index, parents, {"keep": keep, "ta": ta, "td": td}
                )
            except AssetError as exc:
                reason = f"cannot be read ({exc.problem})"
        if reason:
            warnings.append(f"animation {name!r} {reason}; left unchanged")
            reports.append(AnimationReport(index, name, "unchanged", 0, 0, 0, 0, note=reason))
            continue
        write_samplers(doc, index, new, writer)
        reports.append(
            AnimationReport(
                index,
                name,
                "culled",
                frames_before=int(times.size),
                frames_after=int(frame_grid([n.times for n in new.values()]).size),
                keys_before=sum(s.times.size for s in samplers.values()),
                keys_after=sum(n.times.size for n in new.values()),
                ta=selection.ta,
                td=selection.td,
                removed_by_sum=selection.removed_by_sum,
                removed_by_deviation=selection.removed_by_deviation,
            )
        )
    new_data = writer.finish()
    buffers = list(original.buffers)
    if new_data:
        doc.setdefault("buffers", []).append({"byteLength": len(new_data)})
        buffers.append(new_data)
    merged, repack_warnings = repack(doc, buffers)
    warnings += repack_warnings
    result = Asset(
        Path(dst),
        doc,
        [merged] if merged else [],
        original.source_dir,
        pretty_json=original.pretty_json,
        embedded_buffers=original.embedded_buffers,
    )
    write_asset(result, dst)
    written = read_asset(dst)
    for report in reports:
        if report.status == "culled":
            report.max_joint_error = joint_error(original, written, report.index).maximum
    return Report(
        input=str(src),
        output=str(dst),
        file_bytes_before=_file_bytes(original),
        file_bytes_after=_file_bytes(written),
        animation_bytes_before=animation_bytes(original.gltf),
        animation_bytes_after=animation_bytes(written.gltf),
        max_joint_error=max((r.max_joint_error for r in reports), default=0.0),
        animations=reports,
        warnings=warnings,
        seconds=time.perf_counter() - started,
    )
