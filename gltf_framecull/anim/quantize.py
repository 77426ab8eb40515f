"""Rotation keys as normalized 16-bit integers, the way every glTF runtime decodes them.

glTF 2.0 lets a rotation sampler's output be normalized SHORT (Animations, the accessor
table of `output`): a component c ∈ [−32767, 32767] decodes to max(c / 32767, −1). Half the
bytes of float, in core glTF, read by every runtime.

Each unit quaternion is stored as round(32767 · q) (`quantize_rotations`): within half a
code (1 / 65534) per component, about 6e-5 rad at most. The decoded quaternion is unit only
to about 5e-5; runtimes that renormalize (the spec's slerp) and runtimes that do not
(three.js) then differ by that much, and the final measure poses both ways
(measure/metrics.py). What decodes is what the selection and the final measure see
(`dequantize_rotations`).
"""

from __future__ import annotations

import numpy as np

SHORT = 5122  # componentType of a signed 16-bit integer
SHORT_DIVISOR = 32767.0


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
