"""Samplers that store the same output values share one output accessor, as samplers of the
same key times share one input accessor; an output accessor with a name keeps its own."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from conftest import assert_valid_output
from reference import vertex_error
from strict_cases import edited

from gltf_framecull import cull, read_asset
from gltf_framecull.anim.sample import read_samplers

HOLD = 4  # chain.glb's Hold: J1 (node 2) and J2 (node 3) rotations constant at the identity


def _unnamed(doc: dict) -> None:
    for accessor in doc["accessors"]:
        accessor.pop("name", None)


def _hold_outputs(path: Path) -> dict[int, int]:
    animation = read_asset(path).gltf["animations"][HOLD]
    return {
        c["target"]["node"]: animation["samplers"][c["sampler"]]["output"]
        for c in animation["channels"]
        if c["target"]["path"] == "rotation"
    }


def test_equal_outputs_share_one_accessor(synthetic: Path, tmp_path: Path) -> None:
    source = edited(synthetic / "chain.glb", tmp_path / "in.glb", _unnamed)
    out = tmp_path / "out.glb"
    report = cull(source, out)
    outputs = _hold_outputs(out)  # both still there: other animations drive those rotations
    assert outputs[2] == outputs[3]
    asset = read_asset(out)
    animation = asset.gltf["animations"][HOLD]
    samplers = read_samplers(asset, animation)
    for channel in animation["channels"]:
        if channel["target"]["node"] in (2, 3) and channel["target"]["path"] == "rotation":
            keys = samplers[channel["sampler"]].key_values  # what both channels play
            np.testing.assert_array_equal(keys, np.tile([0.0, 0.0, 0.0, 1.0], (len(keys), 1)))
    for index in range(len(report.animations)):
        assert vertex_error(source, out, index, per_interval=8) <= report.error_bound
    assert_valid_output(source, out)


def test_named_outputs_keep_their_own(synthetic: Path, tmp_path: Path) -> None:
    out = tmp_path / "out.glb"
    cull(synthetic / "chain.glb", out)
    outputs = _hold_outputs(out)
    assert outputs[2] != outputs[3]
    names = {read_asset(out).gltf["accessors"][i].get("name") for i in (outputs[2], outputs[3])}
    assert len(names) == 2 and None not in names
