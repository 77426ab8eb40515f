"""Issue 12's contract, property-based: the synthetic fixtures mutated (GLB bytes, JSON
values, indices, buffer URIs) give exit 0 with an output the glTF-Validator finds no new
error in, or exit 2 with one line and nothing written; never an internal error (exit 3),
a hang, or a read outside the asset's folder."""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import error_codes, validate
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from strict_cases import glb_parts, set_path, write_glb

from gltf_framecull.shell import cli

SECRET = b"SECRET-OUTSIDE-THE-ASSET-FOLDER" * 4
INDEX_KEYS = ("node", "mesh", "skin", "sampler", "input", "output", "bufferView", "buffer",
              "indices", "material", "inverseBindMatrices", "scene", "POSITION", "JOINTS_0")
URIS = [
    "../../outside/secret.bin", "..%2F..%2Foutside%2Fsecret.bin", "../layouts.bin",
    "..%2Foutside%2Fsecret.bin", "link.bin", "fifo.bin", "/etc/passwd", "layouts.bin",
    "layouts.bin?x", "%6Cayouts.bin", "data:,", "missing.bin", "sub/../layouts.bin",
    "data:application/octet-stream;base64,AAAA",
]  # fmt: skip
VALUES = st.one_of(
    st.integers(-3, 70_000), st.floats(allow_nan=False, allow_infinity=False), st.booleans(),
    st.none(), st.text(max_size=8), st.just([]), st.just({}), st.just([0, 1, 2]),
)  # fmt: skip


OPENED: list[str] = []
WATCH: list[str] = []  # while set: the folder no open() may reach


def _audit(event: str, args: tuple) -> None:
    if WATCH and event == "open" and isinstance(args[0], str | bytes | os.PathLike):
        name = os.path.realpath(os.fsdecode(args[0]))
        if name.startswith(WATCH[0]):
            OPENED.append(name)


sys.addaudithook(_audit)


def leaves(value: Any, parts: tuple = ()) -> list[str]:
    """JSON pointers of every value in `value` (objects and arrays included)."""
    found = ["/" + "/".join(map(str, parts))] if parts else []
    if isinstance(value, dict):
        for key, item in value.items():
            found += leaves(item, (*parts, key))
    elif isinstance(value, list) and len(value) < 20:
        for i, item in enumerate(value):
            found += leaves(item, (*parts, i))
    return found


@pytest.fixture(scope="module")
def world(synthetic: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The fixtures, a secret outside their folder, a symlink to it and a FIFO beside them."""
    root = tmp_path_factory.mktemp("contract")
    (root / "outside").mkdir()
    (root / "outside" / "secret.bin").write_bytes(SECRET * 2000)
    inside = root / "in"
    inside.mkdir()
    for name in ("chain.glb", "layouts.gltf", "layouts.bin"):
        shutil.copy(synthetic / name, inside / name)
    (inside / "link.bin").symlink_to(root / "outside" / "secret.bin")
    os.mkfifo(inside / "fifo.bin")
    doc, binary = glb_parts(inside / "chain.glb")
    return {"root": root, "in": inside, "doc": doc, "bin": binary, "pointers": leaves(doc),
            "layouts": json.loads((inside / "layouts.gltf").read_text()), "kept": []}  # fmt: skip


@st.composite
def mutation(draw: st.DrawFn, world: dict[str, Any]) -> tuple[str, Any]:
    """(kind, detail) of one mutation of one fixture."""
    kind = draw(st.sampled_from(["bytes", "value", "index", "uri"]))
    if kind == "bytes":
        size = len((world["in"] / "chain.glb").read_bytes())
        offsets = st.sampled_from(range(size))  # uniform: the BIN chunk is most of the file
        return kind, draw(st.lists(st.tuples(offsets, st.integers(0, 255)), min_size=1, max_size=4))
    if kind == "value":
        return kind, (draw(st.sampled_from(world["pointers"])), draw(VALUES))
    if kind == "index":
        pointers = [p for p in world["pointers"] if p.rsplit("/", 1)[-1] in INDEX_KEYS]
        return kind, (draw(st.sampled_from(pointers)), draw(st.integers(-2, 60)))
    return kind, (draw(st.sampled_from(URIS)), draw(st.sampled_from(["buffers", "images"])))


def make_input(world: dict[str, Any], kind: str, detail: Any, folder: Path) -> Path:
    if kind == "bytes":
        data = bytearray((world["in"] / "chain.glb").read_bytes())
        for offset, value in detail:
            data[offset] = value
        (folder / "m.glb").write_bytes(bytes(data))
        return folder / "m.glb"
    if kind in ("value", "index"):
        doc = json.loads(json.dumps(world["doc"]))
        set_path(doc, *detail)
        return write_glb(folder / "m.glb", doc, world["bin"])
    uri, where = detail
    doc = json.loads(json.dumps(world["layouts"]))
    doc.setdefault(where, [{}])[0]["uri"] = uri
    (folder / "m.gltf").write_text(json.dumps(doc))
    return folder / "m.gltf"


def test_mutated_fixtures_keep_the_contract(synthetic: Path, world: dict[str, Any], capsys) -> None:
    @settings(max_examples=300, deadline=None, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(data=st.data())
    def check(data: st.DataObject) -> None:
        kind, detail = data.draw(mutation(world))
        folder = Path(tempfile.mkdtemp(dir=world["in"]))
        source = make_input(world, kind, detail, folder)
        shutil.copy(world["in"] / "layouts.bin", folder / "layouts.bin")
        (folder / "link.bin").symlink_to(world["in"] / "link.bin")  # leads outside
        os.mkfifo(folder / "fifo.bin")
        out = world["root"] / f"out-{len(world['kept'])}.glb"
        started = time.monotonic()
        OPENED.clear()
        WATCH[:] = [str(world["root"] / "outside")]
        try:
            code = cli.main([str(source), str(out)])
        finally:
            WATCH.clear()
        assert time.monotonic() - started < 20
        assert not OPENED, OPENED  # no read outside the asset's folder
        err = capsys.readouterr().err.strip().splitlines()
        assert code in (0, 2), (kind, detail, err)
        if code == 2:
            assert len(err) == 1 and err[0].startswith("gltf-framecull: error: "), err
            assert not out.exists()
        else:
            assert SECRET[:16] not in out.read_bytes()
            world["kept"].append((source, out))

    check()
    assert world["kept"], "no mutation was processed: the property saw refusals only"
    pairs = world["kept"][:12]  # validated at once: one validator process
    if pairs:
        reports = validate(*[p for pair in pairs for p in pair])
        for before, after in zip(reports[::2], reports[1::2], strict=True):
            for code, count in error_codes(after).items():
                assert count <= error_codes(before).get(code, 0), (code, after["uri"])
