"""The Python API: `cull` on files, `transform` on a document in memory."""

from __future__ import annotations

import copy
import shutil
from pathlib import Path

from gltf_framecull import cull, read_asset, transform, write_asset


def test_transform_in_memory_writes_what_cull_writes(synthetic: Path, tmp_path: Path) -> None:
    source = synthetic / "multi.glb"
    by_file = cull(source, tmp_path / "cull.glb", max_error_rel=0.002)
    asset = read_asset(source)
    before = (copy.deepcopy(asset.gltf), list(asset.buffers))
    done = transform(asset, max_error_rel=0.002)
    assert (asset.gltf, asset.buffers) == before  # the input document is left alone
    write_asset(done.asset, tmp_path / "memory.glb")
    assert (tmp_path / "memory.glb").read_bytes() == (tmp_path / "cull.glb").read_bytes()
    assert done.report.max_vertex_error == by_file.max_vertex_error
    assert done.report.file_bytes_after == (tmp_path / "cull.glb").stat().st_size


def test_edits_made_in_memory_reach_the_output(synthetic: Path, tmp_path: Path) -> None:
    asset = read_asset(synthetic / "chain.glb")
    asset.gltf["nodes"][0].setdefault("extras", {})["pipeline"] = "step 1"
    done = transform(asset, keep=0.5)
    write_asset(done.asset, tmp_path / "out.glb")
    written = read_asset(tmp_path / "out.glb")
    assert written.gltf["nodes"][0]["extras"]["pipeline"] == "step 1"
    assert done.report.animations[0].frames_after < done.report.animations[0].frames_before


def test_cull_without_dst_rewrites_in_place(synthetic: Path, tmp_path: Path) -> None:
    path = tmp_path / "chain.glb"
    shutil.copyfile(synthetic / "chain.glb", path)
    original = path.read_bytes()
    first = cull(path)
    assert first.status == "processed" and first.output == str(path)
    assert path.read_bytes() != original
    assert first.file_bytes_before == len(original)
    assert first.file_bytes_after == path.stat().st_size
    processed = path.read_bytes()
    second = cull(path)
    assert second.status == "already processed" and path.read_bytes() == processed
