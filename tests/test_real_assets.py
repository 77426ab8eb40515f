"""The paper's mode on every real and motion-capture asset in ../shared/fixtures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import MOCAP_ASSETS, REAL_ASSETS, assert_valid_output
from reference import Reference, joint_error

from gltf_framecull import cull
from gltf_framecull.anim.select import kept_count


def tracked(source: Path, animation: int) -> list[int]:
    """Skin joints plus the nodes the animation drives, read by the reference reader."""
    gltf = Reference(source).gltf
    joints = {j for skin in gltf.skins for j in skin.joints}
    joints |= {c.target.node for c in gltf.animations[animation].channels}
    return sorted(joints)


@pytest.mark.parametrize("source", REAL_ASSETS + MOCAP_ASSETS)
def test_keep_half(source: Path, tmp_path: Path) -> None:
    out = tmp_path / source.name
    report = cull(source, out, keep=0.5)
    culled = [a for a in report.animations if a.status == "culled"]
    assert culled
    for a in culled:
        kept = a.frames_before - a.removed_by_sum - a.removed_by_deviation
        assert kept == kept_count(a.frames_before, 0.5)
    before = sum(a.frames_before for a in culled)
    after = sum(a.frames_before - a.removed_by_sum - a.removed_by_deviation for a in culled)
    written = sum(a.frames_after for a in culled)
    if not has_step_samplers(source):  # STEP keys that change the value are all kept
        assert written == pytest.approx(after, rel=0.02)
    floor = sum(kept_count(a.frames_before, 0.5) for a in culled) / before
    if floor <= 0.52:  # clips of 3 frames must keep 2: 0.5 is out of reach there
        assert abs(after / before - 0.5) <= 0.02
    else:
        assert after / before == pytest.approx(floor, abs=0.02)
    assert report.file_bytes_after < report.file_bytes_before
    assert report.animation_bytes_after < report.animation_bytes_before
    assert_valid_output(source, out)
    worst = max(culled, key=lambda a: a.max_joint_error)
    independent = joint_error(source, out, worst.index, tracked(source, worst.index))
    assert worst.max_joint_error == pytest.approx(independent, rel=1e-5, abs=1e-9)


@pytest.mark.parametrize("source", REAL_ASSETS + MOCAP_ASSETS)
def test_keep_all_is_lossless(source: Path, tmp_path: Path) -> None:
    """--keep 1 removes no frame: the written animation plays exactly as the original."""
    out = tmp_path / source.name
    report = cull(source, out, keep=1.0)
    tolerance = 1e-6 * max(1.0, scene_size(source))
    for a in report.animations:
        if a.status == "culled":
            assert a.max_joint_error <= tolerance
    assert_valid_output(source, out)


def has_step_samplers(source: Path) -> bool:
    gltf = Reference(source).gltf
    return any(s.interpolation == "STEP" for a in gltf.animations for s in a.samplers or [])


def scene_size(source: Path) -> float:
    """Rough size of the asset: the spread of its node translations (for tolerances)."""
    gltf = Reference(source).gltf
    t = np.array([n.translation or [0, 0, 0] for n in gltf.nodes])
    return float(np.ptp(t, axis=0).max()) if t.size else 1.0
