"""Rotation and morph-weight keys as normalized 16-bit integers, as every runtime decodes them.

glTF 2.0 lets a rotation sampler's output be normalized SHORT (Animations, the accessor
table of `output`): a component c ∈ [−32767, 32767] decodes to max(c / 32767, −1). Half the
bytes of float, in core glTF, read by every runtime.

Each unit quaternion is stored as round(32767 · q) (`quantize_rotations`): within half a
code (1 / 65534) per component, about 6e-5 rad at most. The decoded quaternion is unit only
to about 5e-5; runtimes that renormalize (the spec's slerp) and runtimes that do not
(three.js) then differ by that much, and the final measure poses both ways
(measure/metrics.py). What decodes is what the selection and the final measure see
(`dequantize_rotations`).

Morph weights in [0, 1] are stored as normalized UNSIGNED_SHORT (c = round(65535 · w),
decoded c / 65535), and weights in [−1, 1] as normalized SHORT; other weights stay float
(`weight_component`, `stored_weights`).
"""

from __future__ import annotations

import numpy as np

SHORT, UNSIGNED_SHORT = 5122, 5123  # componentTypes of 16-bit integers
SHORT_DIVISOR, UNSIGNED_SHORT_DIVISOR = 32767.0, 65535.0


def quantize_rotations(q: np.ndarray) -> np.ndarray:
    """Codes [..., 4] (int16) of quaternions [..., 4], normalized first."""
    unit = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.clip(np.round(unit * SHORT_DIVISOR), -SHORT_DIVISOR, SHORT_DIVISOR).astype(np.int16)


def dequantize_rotations(codes: np.ndarray) -> np.ndarray:
    """Quaternions [..., 4] as glTF decodes normalized SHORT codes: max(c / 32767, −1)."""
    return np.maximum(codes.astype(np.float64) / SHORT_DIVISOR, -1.0)


def quantized(q: np.ndarray) -> np.ndarray:
    """Quaternions [..., 4] as they come back from normalized SHORT storage."""
    return dequantize_rotations(quantize_rotations(q))


def weight_component(weights: np.ndarray) -> int | None:
    """The normalized type that holds morph weights (any shape): UNSIGNED_SHORT for [0, 1],
    SHORT for [−1, 1], None (float) otherwise."""
    if weights.size == 0 or not np.isfinite(weights).all():
        return None
    if weights.min() >= 0.0 and weights.max() <= 1.0:
        return UNSIGNED_SHORT
    if weights.min() >= -1.0 and weights.max() <= 1.0:
        return SHORT
    return None


def stored_weights(weights: np.ndarray, component_type: int) -> np.ndarray:
    """Weights as they come back from normalized `component_type` storage (spec decoding)."""
    if component_type == UNSIGNED_SHORT:
        return np.round(weights * UNSIGNED_SHORT_DIVISOR) / UNSIGNED_SHORT_DIVISOR
    return np.maximum(np.round(weights * SHORT_DIVISOR) / SHORT_DIVISOR, -1.0)


def stored_values(path: str, values: np.ndarray, component_type: int) -> np.ndarray:
    """Key values of a sampler of `path` as they decode from `component_type` storage."""
    return quantized(values) if path == "rotation" else stored_weights(values, component_type)


def stored_values_of(keys: dict[int, tuple[str, np.ndarray, int]]) -> dict[int, np.ndarray]:
    """`stored_values` of many samplers {index: (path, values [K, C], component type)}, the
    rotations of all of them decoded in one call (each quaternion row is on its own)."""
    rotations = [i for i, (path, _, _) in keys.items() if path == "rotation"]
    found = {}
    if rotations:
        values = [keys[i][1] for i in rotations]
        rows = np.cumsum([v.shape[0] for v in values])[:-1]
        decoded = np.split(quantized(np.concatenate(values)), rows)
        found = dict(zip(rotations, decoded, strict=True))
    for index, (path, values, kind) in keys.items():
        if path != "rotation":
            found[index] = stored_weights(values, kind)
    return found
