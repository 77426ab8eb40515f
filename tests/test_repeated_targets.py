"""An animation that drives one node property twice (glTF forbids it; runtimes read the
repeat differently): processed, each target written once, when every repeat plays the same
keys; left as it is when the repeats differ."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
from conftest import REAL_DIR, assert_valid_output
from reference import vertex_error
from strict_cases import edited

from gltf_framecull import cull, read_asset
from gltf_framecull.gltf.scene import animation_targets

WAVE, J1_ROTATION = 0, {"node": 2, "path": "rotation"}  # chain.glb's Wave, its sampler 0


def _targets(path: Path, animation: int) -> list[tuple[int, str]]:
    channels = read_asset(path).gltf["animations"][animation]["channels"]
    return [(c["target"]["node"], c["target"]["path"]) for c in channels]


def _repeat_sampler_0(doc: dict) -> None:
    """Wave's sampler 0 used by a second channel of the same target."""
    doc["animations"][WAVE]["channels"].append({"sampler": 0, "target": dict(J1_ROTATION)})


def _repeat_as_copy(doc: dict) -> None:
    """Wave's sampler 0 copied (the same accessors) and a second channel of its target."""
    samplers = doc["animations"][WAVE]["samplers"]
    samplers.append(copy.deepcopy(samplers[0]))
    channel = {"sampler": len(samplers) - 1, "target": dict(J1_ROTATION)}
    doc["animations"][WAVE]["channels"].append(channel)


def _repeat_other_keys(doc: dict) -> None:
    """A second channel of J1's rotation playing J2's rotation (sampler 1): other keys."""
    doc["animations"][WAVE]["channels"].append({"sampler": 1, "target": dict(J1_ROTATION)})


@pytest.mark.parametrize("edit", [_repeat_sampler_0, _repeat_as_copy], ids=["same", "copy"])
def test_repeats_with_the_same_keys_are_written_once(synthetic, tmp_path, edit) -> None:
    source = edited(synthetic / "chain.glb", tmp_path / "in.glb", edit)
    out = tmp_path / "out.glb"
    assert len(_targets(source, WAVE)) == 6
    report = cull(source, out)
    wave = report.animations[WAVE]
    assert wave.status == "culled" and wave.keys_after < wave.keys_before
    assert any("repeats 1 targets with the same keys" in w for w in report.warnings)
    targets = _targets(out, WAVE)
    assert len(targets) == len(set(targets))
    assert set(targets) <= animation_targets(read_asset(source).gltf["animations"][WAVE])
    assert vertex_error(source, out, WAVE, per_interval=8) <= report.error_bound
    assert_valid_output(source, out)  # the input's duplicate-target error is gone


def test_repeats_with_other_keys_are_left_alone(synthetic, tmp_path) -> None:
    source = edited(synthetic / "chain.glb", tmp_path / "in.glb", _repeat_other_keys)
    out = tmp_path / "out.glb"
    report = cull(source, out)
    assert report.animations[WAVE].status == "unchanged"
    expected = "animates the same target more than once with different keys"
    assert any(expected in w for w in report.warnings)
    assert _targets(out, WAVE) == _targets(source, WAVE)  # unchanged, both channels
    assert_valid_output(source, out)


def test_a_real_clip_that_repeats_its_targets(tmp_path) -> None:
    """The shared quad creature's T-Pose drives 87 targets twice, with the same keys."""
    source = REAL_DIR / "Mesh2Motion_quad_creature" / "quad-creature-animations.glb"
    if not source.exists():
        pytest.skip(f"{source} is not on this machine")
    out = tmp_path / "out.glb"
    report = cull(source, out)
    pose = next(a for a in report.animations if a.name == "T-Pose")
    assert pose.status == "culled"
    assert any("'T-Pose' repeats 87 targets" in w for w in report.warnings)
    targets = _targets(out, pose.index)
    assert len(targets) == len(set(targets))
    assert vertex_error(source, out, pose.index, per_interval=8) <= report.error_bound
    assert_valid_output(source, out)
