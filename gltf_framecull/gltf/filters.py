"""meshopt filters on animation keys (EXT_meshopt_compression, Appendix B): lossy, so the
pipeline chooses their bits by measuring the written file (pipeline/filters.py).

- QUATERNION for rotation outputs stored as normalized SHORT VEC4 (the filter decodes to
  16-bit normalized integers): the three smallest components in K bits (4 ≤ K ≤ 16) and
  the largest rebuilt, so the decoded quaternions are unit. K is stored with every element,
  so each output gets its own (`rotation_bits`): fewer where the rotation moves less
  geometry;
- EXPONENTIAL for float translation, scale and weight outputs: a mantissa of K bits
  (1 ≤ K ≤ 24) with one exponent per vector (meshoptimizer's SharedVector mode).

Outputs of one filter share a bufferView whatever their bits: the decoding does not depend
on them (the extension's Appendix B leaves each element's parameters to the encoder).

CUBICSPLINE rotation outputs (their tangents are not unit quaternions), sparse accessors and
accessors with min/max are not filtered. `filtered` gives both sides of a filtered accessor:
the bytes the ATTRIBUTES codec compresses, and the bytes they decode to, which the
accessor then holds (also as fallback data), exactly as a decoder gives them back.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

QUATERNION, EXPONENTIAL = "QUATERNION", "EXPONENTIAL"
SHORT, FLOAT = 5122, 5126


def filter_kinds(doc: dict[str, Any]) -> dict[int, tuple[int, str]]:
    """The animation outputs a filter can hold: accessor index → (animation index, filter).
    An output that channels of different paths share is left out."""
    accessors, kinds, refused = doc.get("accessors", []), {}, set()
    for index, animation in enumerate(doc.get("animations", [])):
        samplers = animation.get("samplers", [])
        for channel in animation.get("channels", []):
            sampler = samplers[channel["sampler"]]
            output = sampler["output"]
            kind = _kind(accessors[output], channel["target"].get("path"), sampler)
            if kind is None or kinds.get(output, (index, kind)) != (index, kind):
                refused.add(output)
            kinds[output] = (index, kind)
    return {i: found for i, found in kinds.items() if i not in refused}


def _kind(accessor: dict[str, Any], path: str | None, sampler: dict[str, Any]) -> str | None:
    if "sparse" in accessor or "min" in accessor or "max" in accessor:
        return None
    ctype, vector = accessor["componentType"], accessor["type"]
    if path == "rotation" and ctype == SHORT and accessor.get("normalized") and vector == "VEC4":
        return QUATERNION if sampler.get("interpolation") != "CUBICSPLINE" else None
    if path in ("translation", "scale", "weights") and ctype == FLOAT:
        return EXPONENTIAL
    return None


def filtered(stored: bytes, size: int, kind: str, bits: int) -> tuple[bytes, bytes]:
    """(filter input, decoded bytes) of packed `stored` elements of `size` bytes under
    filter `kind` with `bits`: the decoded bytes are meshoptimizer's own decoding of the
    input. Each element is filtered on its own, so the elements of many accessors can be
    filtered in one call and cut apart after."""
    import meshopt as codec  # meshoptimizer's own filters and codec, loaded only to compress

    count = len(stored) // size
    if kind == QUATERNION:
        values = np.frombuffer(stored, "<i2").reshape(count, 4) / 32767.0
        values /= np.maximum(np.linalg.norm(values, axis=1, keepdims=True), 1e-12)
        rows = codec.encode_filter_quat(values, 8, bits)
    else:
        values = np.frombuffer(stored, "<f4").reshape(count, -1)
        rows = codec.encode_filter_exp(values, bits, "SharedVector")
    encoded = codec.encode_vertex_buffer_level(rows, 2, 0)
    decoded = codec.decode_vertex_buffer(encoded, count, rows.shape[1], kind)
    return rows.tobytes(), decoded.tobytes()


def rotation_bits(level: float, arm: float, top: float) -> int:
    """QUATERNION bits K of a rotation output whose node has lever arm `arm` (scene units,
    plan/perchannel.lever_arms: how far the rotation can move a vertex per radian) in an
    animation whose largest rotation arm is `top`: K = ⌊level + log2(arm / top)⌋ within the
    filter's 4 ≤ K ≤ 16. A K-bit component errs by up to 2^−K of its range, and an angle
    error δ at the node moves a vertex by at most arm · δ; so every rotation output's
    rounding moves the vertices by about the same distance, 2^−level · top (for outputs of
    as many keys, the allocation that minimizes the bits for a sum of such errors), instead
    of the short arms' rotations
    being stored as finely as the longest's. The final measure of the written file judges
    the result, as for every other bit."""
    if not (top > 0.0 and arm < top):  # the longest arm, or no arm to compare (NaN too)
        return int(min(max(math.floor(level), 4), 16))
    ratio = arm / top
    if not ratio > 0.0:  # no arm, or none next to an unbounded one
        return 4
    return int(min(max(math.floor(level + math.log2(ratio)), 4), 16))


def filter_plan(
    doc: dict[str, Any], bits: dict[int, tuple[float, int]], arms: np.ndarray | None = None
) -> dict[int, Any]:
    """id(accessor) → (filter, bits) for the outputs of the animations that `bits` gives
    (animation index → (QUATERNION level, EXPONENTIAL bits); 0: no filter). With per-node
    lever `arms` [N], each rotation output gets `rotation_bits` of its nodes' largest arm;
    without, the level's whole bits."""
    accessors, kinds, plan = doc.get("accessors", []), filter_kinds(doc), {}
    reach = _output_arms(doc, arms) if arms is not None else {}
    top: dict[int, float] = {}
    for index, (animation, kind) in kinds.items():
        if kind == QUATERNION and index in reach:
            top[animation] = max(top.get(animation, 0.0), reach[index])
    for index, (animation, kind) in kinds.items():
        chosen = bits.get(animation, (0, 0))[0 if kind == QUATERNION else 1]
        if chosen and kind == QUATERNION:
            arm = reach.get(index, top.get(animation, 0.0))
            plan[id(accessors[index])] = (kind, rotation_bits(chosen, arm, top.get(animation, 0.0)))
        elif chosen:
            plan[id(accessors[index])] = (kind, int(chosen))
    return plan


def _output_arms(doc: dict[str, Any], arms: np.ndarray) -> dict[int, float]:
    """Output accessor → the largest lever arm of the nodes its rotation channels turn."""
    reach: dict[int, float] = {}
    for animation in doc.get("animations", []):
        samplers = animation.get("samplers", [])
        for channel in animation.get("channels", []):
            target = channel["target"]
            if target.get("path") == "rotation" and isinstance(target.get("node"), int):
                output = samplers[channel["sampler"]]["output"]
                reach[output] = max(reach.get(output, 0.0), float(arms[target["node"]]))
    return reach
