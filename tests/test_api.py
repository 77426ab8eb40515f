"""The Python API: `cull` on files, `transform` on a document in memory."""

from __future__ import annotations

import copy
import gc
import shutil
import weakref
from pathlib import Path

from gltf_framecull import PRESETS, Options, cull, cull_many, read_asset, transform, write_asset
from gltf_framecull.shell.cli import main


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


def test_transform_reports_the_document_it_returns_not_a_file(
    synthetic: Path, tmp_path: Path
) -> None:
    """A .gltf in memory: nothing is written, so no output path; the byte count is that of
    the returned document as a GLB (what write_asset gives a .glb), and cull's report counts
    the .gltf and .bin it wrote."""
    asset = read_asset(synthetic / "layouts.gltf")
    done = transform(asset)
    assert done.report.output is None
    glb = tmp_path / "memory.glb"
    assert done.report.file_bytes_after == write_asset(done.asset, glb) == glb.stat().st_size
    assert not (synthetic / "layouts.glb").exists()
    by_file = cull(synthetic / "layouts.gltf", tmp_path / "out.gltf")
    written = (tmp_path / "out.gltf").stat().st_size + (tmp_path / "out.bin").stat().st_size
    assert by_file.output == str(tmp_path / "out.gltf")
    assert by_file.file_bytes_after == written


def test_a_preset_from_python_is_the_preset_on_the_command_line(
    synthetic: Path, tmp_path: Path
) -> None:
    """`preset="mobile"` reaches cull, transform and cull_many, and writes the same bytes as
    the command line's --preset mobile; an option given beside it wins."""
    source = synthetic / "chain.glb"
    assert main([str(source), str(tmp_path / "cli.glb"), "--preset", "mobile"]) == 0
    report = cull(source, tmp_path / "api.glb", preset="mobile")
    assert (tmp_path / "api.glb").read_bytes() == (tmp_path / "cli.glb").read_bytes()
    assert report.settings["decimate"] == PRESETS["mobile"]["decimate"]
    assert report.error_bound == PRESETS["mobile"]["max_error_rel"] * report.model_size
    [batch] = cull_many([source], tmp_path / "many", preset="mobile")
    assert (tmp_path / "many" / "chain.glb").read_bytes() == (tmp_path / "cli.glb").read_bytes()
    assert batch.report["settings"] == report.settings
    tighter = transform(read_asset(source), preset="mobile", max_error_rel=0.0005)
    assert tighter.report.settings["max_error_rel"] == 0.0005
    assert tighter.report.settings["decimate"] == PRESETS["mobile"]["decimate"]
    paper = transform(read_asset(source), Options.make(preset="mobile", keep=0.5))
    assert paper.report.error_bound is None and paper.report.settings["decimate"] == 0.5


def _containers(value: object) -> list[int]:
    """The ids of every dict and list in a JSON document (each time it is met)."""
    found, stack = [], [value]
    while stack:
        item = stack.pop()
        if isinstance(item, dict | list):
            found.append(id(item))
            stack.extend(item.values() if isinstance(item, dict) else item)
    return found


def test_the_output_document_is_a_copy_that_shares_nothing(synthetic: Path) -> None:
    """A document made in memory may hold one object in two places (here a primitive, in a
    second mesh): the output holds two objects there, none of them the input's, so that
    renumbering its accessors renumbers each place once."""
    asset = read_asset(synthetic / "chain.glb")
    primitive = asset.gltf["meshes"][0]["primitives"][0]
    asset.gltf["meshes"].append({"primitives": [primitive]})
    done = transform(asset, max_error_rel=0.002)
    output = _containers(done.asset.gltf)
    assert len(output) == len(set(output))
    assert not set(output) & set(_containers(asset.gltf))
    meshes = done.asset.gltf["meshes"]
    assert meshes[0]["primitives"][0] == meshes[1]["primitives"][0]


def test_the_public_names_are_listed_alike() -> None:
    """The package's three lists of its public names agree: `__all__`, the modules they are
    imported from at first use, and the imports type checkers read; each name resolves."""
    import ast

    import gltf_framecull

    tree = ast.parse(Path(gltf_framecull.__file__).read_text())
    checked = next(n for n in tree.body if isinstance(n, ast.If))  # if TYPE_CHECKING:
    typed = {
        alias.name: "." + node.module
        for node in checked.body
        if isinstance(node, ast.ImportFrom)
        for alias in node.names
    }
    assert typed == gltf_framecull._EXPORTS
    assert sorted(gltf_framecull.__all__) == sorted([*gltf_framecull._EXPORTS, "__version__"])
    for name in gltf_framecull.__all__:
        assert getattr(gltf_framecull, name) is not None


def test_only_the_command_leaves_its_last_run_for_the_exit(
    synthetic: Path, tmp_path: Path, monkeypatch
) -> None:
    """A library's runs are freed as `cull` returns; after `leave_last_run_for_exit` (the
    command, which ends with os._exit) the last run's input stays, and the one before it
    is freed, so that a batch does not grow."""
    from gltf_framecull import pipeline

    inputs: list[weakref.ref] = []
    reader = pipeline.read_asset
    monkeypatch.setattr(pipeline, "read_asset", lambda p: _noted(reader(p), inputs))
    for leave in (False, True):
        monkeypatch.setattr(pipeline, "_left_for_exit", None)
        if leave:
            pipeline.leave_last_run_for_exit()
        inputs.clear()
        for name in ("chain.glb", "multi.glb"):
            cull(synthetic / name, tmp_path / name)
        gc.collect()
        alive = [ref() is not None for ref in inputs]
        assert alive == ([False, True] if leave else [False, False])


def _noted(asset, refs: list) -> object:
    refs.append(weakref.ref(asset))
    return asset
