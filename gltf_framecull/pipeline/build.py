"""Build the output document: the plans' new samplers written (eq. 3), the decimated
primitives written, then everything no longer referenced pruned into one buffer."""

from __future__ import annotations

import marshal
from collections import Counter
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..anim.rewrite import (
    AccessorWriter,
    NewSampler,
    drop_redundant_channels,
    keep_clip_span,
    write_samplers,
)
from ..gltf.compress import Compression, regroup_animation
from ..gltf.document import Asset
from ..gltf.prune import hidden_reference_extensions, repack
from ..gltf.scene import animation_targets
from ..plan.state import AnimationPlan, new_samplers

if TYPE_CHECKING:
    from ..mesh import Decimation


# The document is copied with marshal's format 2, which writes every object anew (later
# formats keep what is shared shared): a deep copy, in C like the JSON round trip it
# replaces, of the JSON types only, at twice its speed (Knight: 33 against 75 ms).
COPY_MARSHAL_VERSION = 2


@dataclass(eq=False)
class Built:
    """The rewritten document (one merged buffer), the samplers written per animation
    index, and the pruning's warnings."""

    asset: Asset
    written: dict[int, dict[int, NewSampler]]
    warnings: list[str]


def build(
    original: Asset,
    plans: list[AnimationPlan],
    bounded: bool,
    decimation: Decimation | None = None,
    compression: Compression | None = None,
) -> Built:
    """The rewritten document and its merged buffer. `decimation`: simplified mesh
    primitives to write too (the old geometry is pruned); `compression`: the bufferViews
    to compress (gltf/compress.py), the animation keys first regrouped by element size."""
    doc = marshal.loads(marshal.dumps(original.gltf, COPY_MARSHAL_VERSION))
    writer = AccessorWriter(doc, buffer_index=len(original.buffers))
    written = {}
    animations = doc.get("animations", [])
    drivers = Counter(t for a in animations for t in animation_targets(a))  # animations per target
    for plan in plans:
        new = plan.per_channel.copy() if plan.per_channel else new_samplers(original, plan, bounded)
        own = animation_targets(animations[plan.index])
        elsewhere = {target for target in own if drivers[target] > 1}
        new = drop_redundant_channels(doc, plan.index, new, elsewhere)
        drivers.subtract(own - animation_targets(animations[plan.index]))  # dropped here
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
    if compression is not None and not hidden_reference_extensions(doc):
        regroup_animation(doc, buffers, compression)
    packed, warnings = repack(doc, buffers, compression)
    result = Asset(
        original.path,
        doc,
        packed,
        original.source_dir,
        pretty_json=original.pretty_json,
        embedded_buffers=original.embedded_buffers,
    )
    return Built(result, written, warnings)
