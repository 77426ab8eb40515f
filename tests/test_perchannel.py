"""Per-channel curve simplification (perchannel.simplify) against hand-built curves."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from gltf_framecull.anim.sample import Sampler
from gltf_framecull.plan.perchannel import simplify


def polyline(breaks: list[float], values: list[list[float]], keys: int) -> Sampler:
    """A LINEAR translation sampler with `keys` uniform keys on the polyline through
    (breaks[i], values[i]): keys off the corners lie exactly on straight segments."""
    times = np.linspace(breaks[0], breaks[-1], keys)
    points = np.stack([np.interp(times, breaks, np.array(values)[:, c]) for c in range(3)], 1)
    return Sampler(times, points, "LINEAR", "translation")


def test_a_polyline_keeps_exactly_its_corners() -> None:
    # 0..4 s sampled at 0.25 s; corners at 1 s and 3 s (keys 4 and 12).
    curve = polyline([0, 1, 3, 4], [[0, 0, 0], [1, 0, 0], [1, 2, 0], [0, 2, 1]], 17)
    (kept,) = simplify([curve], [np.arange(17)], [1e-9])
    assert np.flatnonzero(kept).tolist() == [0, 4, 12, 16]


def test_the_tolerance_is_a_distance_in_scene_units() -> None:
    # A bump of height 0.1 at the middle key of a straight line.
    times = np.linspace(0.0, 1.0, 5)
    values = np.zeros((5, 3))
    values[2, 1] = 0.1
    curve = Sampler(times, values, "LINEAR", "translation")
    (tight,) = simplify([curve], [np.arange(5)], [0.099])
    (loose,) = simplify([curve], [np.arange(5)], [0.101])
    assert tight[2] and not loose[2]


def test_rotations_are_checked_by_angle_on_the_slerp() -> None:
    # A rotation about z sweeping 0°, 10°, 20°, 45°: the first three lie on one slerp.
    angles = np.radians([0.0, 10.0, 20.0, 45.0])
    quats = Rotation.from_euler("z", angles[:, None]).as_quat()  # x, y, z, w like glTF
    curve = Sampler(np.arange(4.0), quats, "LINEAR", "rotation")
    (kept,) = simplify([curve], [np.arange(4)], [1e-6])
    assert kept.tolist() == [True, False, True, True]
    # Removing key 2 as well costs the slerp from 0° to 45° at t = 2 s (30°) vs 20°, and
    # at the midpoints in between: at most 10° (found at t = 2).
    check = Slerp([0.0, 3.0], Rotation.from_quat(quats[[0, 3]]))
    worst = np.degrees(
        (check([1.5, 2.0, 2.5]) * Rotation.from_euler("z", np.radians([[15], [20], [32.5]])).inv())
        .magnitude()
        .max()
    )
    (loose,) = simplify([curve], [np.arange(4)], [np.radians(worst + 0.01)])
    assert loose.tolist() == [True, False, False, True]


def test_curves_simplified_together_get_what_each_gets_alone() -> None:
    rng = np.random.default_rng(3)
    curves, ranks, tolerances = [], [], []
    for keys in (5, 40, 3, 17):
        times = np.sort(rng.uniform(0, 2, keys))
        values = np.cumsum(rng.normal(0, 0.05, (keys, 3)), axis=0)
        curves.append(Sampler(times, values, "LINEAR", "translation"))
        ranks.append(rng.permutation(keys))
        tolerances.append(float(rng.uniform(0.01, 0.1)))
    together = simplify(curves, ranks, tolerances)
    alone = [simplify([c], [r], [t])[0] for c, r, t in zip(curves, ranks, tolerances, strict=True)]
    for a, b in zip(together, alone, strict=True):
        assert a.tolist() == b.tolist()
    assert sum(int((~a).sum()) for a in alone) > 0  # the test removes something
