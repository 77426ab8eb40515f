"""Quaternions (x, y, z, w), the one implementation of the project: normalizing, slerp
(glTF 2.0 Appendix C), the angle between two rotations and sign continuity of a key
sequence (rotation matrices: `kernels.trs`). Batched over leading axes; plain numpy.
"""

from __future__ import annotations

import numpy as np

from .. import kernels


def normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternions [..., 4]; zero-length input stays zero."""
    norm = np.sqrt(np.einsum("...i,...i->...", q, q))[..., None]
    if norm.all():
        return q / norm
    return np.divide(q, norm, out=np.zeros_like(q), where=norm > 0)


def are_unit(q: np.ndarray, tolerance: float) -> bool:
    """Every quaternion of q [..., 4] has length 1 to `tolerance`."""
    lengths = np.sqrt(np.einsum("...i,...i->...", q, q))
    return bool(np.all(np.abs(lengths - 1.0) <= tolerance))


def slerp(
    q0: np.ndarray,
    q1: np.ndarray,
    u: np.ndarray,
    renormalize: bool = True,
    unit: bool = False,
) -> np.ndarray:
    """Spherical linear interpolation [..., 4] along the shortest path (Appendix C).

    q0, q1: [..., 4] quaternions, normalized here (quantized keys are only nearly unit)
    unless the caller says they are `unit` already; u: fractions in [0, 1], broadcastable
    to q0.shape[:-1]. Where the angle is close to zero the spec's note applies: slerp turns
    into linear interpolation (then normalized). renormalize=False: as three.js plays them
    (`slerp_as_threejs`). A compiled loop: `kernels.slerp_pairs`.
    """
    shape = np.broadcast_shapes(q0.shape[:-1], q1.shape[:-1], np.shape(u))
    q0, q1 = (np.broadcast_to(q, (*shape, 4)).reshape(-1, 4) for q in (q0, q1))
    u = np.broadcast_to(u, shape).reshape(-1)
    pairs = kernels.slerp_pairs(q0, q1, u, normalize=not unit, threejs=not renormalize)
    return pairs.reshape(*shape, 4)


def slerp_as_threejs(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """three.js's `Quaternion.slerpFlat` [..., 4]: the keys as stored, not normalized; the
    angle from their raw dot product; below 0.9995 a slerp that keeps their length, above
    it a normalized lerp; equal keys are returned as they are."""
    return slerp(q0, q1, u, renormalize=False)


def angle_between(a: np.ndarray, b: np.ndarray, unit: bool = False) -> np.ndarray:
    """Rotation angle [...] in radians, in [0, π], between quaternions a, b [..., 4] (not
    necessarily unit unless the caller says they are `unit`; q and -q are the same
    rotation)."""
    dot = np.abs(np.einsum("...i,...i->...", a, b))
    if unit:
        return 2.0 * np.arccos(np.minimum(dot, 1.0))
    norms = np.sqrt(np.einsum("...i,...i->...", a, a) * np.einsum("...i,...i->...", b, b))
    return 2.0 * np.arccos(np.clip(dot / np.maximum(norms, 1e-300), 0.0, 1.0))


def sign_continuous(q: np.ndarray) -> np.ndarray:
    """Flip quaternions [K, 4] so that neighbouring keys have a non-negative dot product."""
    if q.shape[0] < 2:
        return q
    flips = np.sum(q[1:] * q[:-1], axis=-1) < 0
    signs = np.concatenate([[1.0], np.where(np.cumsum(flips) % 2, -1.0, 1.0)])
    return q * signs[:, None]
