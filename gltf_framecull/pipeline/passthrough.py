"""An input already processed with the same settings: passed through, with its report."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from ..anim.sample import frame_grid, read_samplers
from ..gltf.document import Asset, AssetError, atomic_write, serialize, write_asset
from ..gltf.primitives import triangle_count
from ..gltf.prune import animation_bytes
from ..gltf.source import relative_file
from ..results import AnimationReport, AnimationStatus, Report, RunStatus

ALREADY_NOTE = "already processed with these settings"


def input_bytes(asset: Asset) -> int:
    """Bytes of the file plus the external buffers it references."""
    external = [
        len(data)
        for buffer, data in zip(asset.gltf.get("buffers", []), asset.buffers, strict=True)
        if not buffer.get("uri", "data:").startswith("data:")
    ]
    return asset.path.stat().st_size + sum(external)


def same_file(a: Path, b: Path) -> bool:
    return a.exists() and b.exists() and os.path.samefile(a, b)


def refuse_overwriting_inputs(original: Asset, dst: Path, targets: list[Path]) -> None:
    """Refuse (AssetError, before anything is written) to write a file the input reads, its
    external buffer or an image (`a.gltf` written as `b.gltf` would replace `b.bin`, which
    `a.gltf` may use), unless the output is the input itself (rewritten in place)."""
    if same_file(original.path, dst):
        return
    read: dict[Path, str] = {}
    for kind in ("buffers", "images"):
        for index, item in enumerate(original.gltf.get(kind, [])):
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and uri and not uri.startswith("data:"):
                where = f"/{kind}/{index}/uri"
                relative = relative_file(original.path, uri, where)
                read[Path(os.path.realpath(original.source_dir / relative))] = where
    for target in targets:
        where = read.get(Path(os.path.realpath(target)))
        if where is not None:
            problem = f"writing {target} would overwrite a file the input reads ({where})"
            raise AssetError(original.path, problem)


def in_place_buffer_uri(original: Asset, dst: Path) -> str | None:
    """A .gltf written over itself keeps its external buffer's name (None: `dst`-stem.bin)."""
    if dst.suffix.lower() != ".gltf" or not same_file(original.path, dst):
        return None
    uris = [b.get("uri", "") for b in original.gltf.get("buffers", [])]
    return next((u for u in uris if u and not u.startswith("data:")), None)


def pass_through(original: Asset, dst: Path) -> None:
    """Give `dst` the already processed input unchanged: a .glb byte for byte, a .gltf
    re-serialized with its buffer as `dst`-stem.bin; nothing is written when `dst` is it."""
    if same_file(original.path, dst):
        return
    if original.path.suffix.lower() == dst.suffix.lower() == ".glb":
        files = {dst: original.path.read_bytes()}
        refuse_overwriting_inputs(original, dst, list(files))
        atomic_write(files)
    else:
        files = serialize(original, dst)
        refuse_overwriting_inputs(original, dst, list(files))
        write_asset(original, dst, files=files)


def passed_report(original: Asset, settings: dict[str, Any], started: float) -> Report:
    """The report of an input already processed with these settings."""
    size = input_bytes(original) if original.path.exists() else 0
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
            AnimationReport(
                index, name, AnimationStatus.UNCHANGED, frames, frames, keys, keys,
                note=ALREADY_NOTE,
            )
        )
    return Report(
        input=str(original.path),
        output=None,
        file_bytes_before=size,
        file_bytes_after=size,
        animation_bytes_before=animation_bytes(original.gltf),
        animation_bytes_after=animation_bytes(original.gltf),
        max_joint_error=0.0,
        animations=reports,
        seconds=time.perf_counter() - started,
        status=RunStatus.ALREADY,
        settings=settings,
        triangles_before=triangle_count(original.gltf),
        triangles_after=triangle_count(original.gltf),
    )
