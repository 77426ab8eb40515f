"""The paper's two frame-removal criteria (Yang, Joo & Oh, "An Efficient 3D Animation Data
Reduction Using Frame Removal").

Eq. (1): the acceleration of joint j at frame i is the length of the per-axis vector
    v = (p_i − p_{i−1}) − (p_{i+1} − p_i)
of its world positions p. On non-uniform key times we use its generalization
    v = 2 · (p_i − lerp(p_{i−1}, p_{i+1}, (t_i − t_{i−1}) / (t_{i+1} − t_{i−1}))),
twice the distance between p_i and the linear interpolation of its neighbours at t_i, which
equals eq. (1) exactly when the spacing is uniform (the lerp is then the midpoint). It is
also what removing frame i alone costs under linear interpolation, times two.

Eq. (2): the deviation of the joints' accelerations x_k at a frame, σ = Σ_k |x_k − m| / n,
with m their mean and n the number of joints.

Units are scene units (metres in glTF). The first and last frame have no acceleration
(NaN): they are always kept.
"""

from __future__ import annotations

import numpy as np


def joint_accelerations(positions: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Eq. (1): acceleration |v| of every joint at every frame, [F, J] (NaN at the ends).

    positions: [F, J, 3] world positions; times: [F] seconds, increasing.
    """
    frames = positions.shape[0]
    accelerations = np.full(positions.shape[:2], np.nan)
    if frames < 3:
        return accelerations
    fraction = (times[1:-1] - times[:-2]) / (times[2:] - times[:-2])
    before, here, after = positions[:-2], positions[1:-1], positions[2:]
    interpolated = before + (after - before) * fraction[:, None, None]
    v = 2.0 * (here - interpolated)
    accelerations[1:-1] = np.linalg.norm(v, axis=-1)
    return accelerations


def acceleration_sums(accelerations: np.ndarray) -> np.ndarray:
    """Criterion 1's score: the sum over joints of the accelerations per frame, [F]."""
    return accelerations.sum(axis=1)


def acceleration_deviations(accelerations: np.ndarray) -> np.ndarray:
    """Eq. (2), criterion 2's score: σ = Σ_k |x_k − m| / n per frame, [F]."""
    mean = accelerations.mean(axis=1, keepdims=True)
    return np.abs(accelerations - mean).mean(axis=1)
