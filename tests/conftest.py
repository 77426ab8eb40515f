"""Shared test fixtures: generated synthetic assets, the real and mocap assets from
../shared (skipped with a visible reason when absent), and the Khronos glTF-Validator."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared" / "fixtures"
REAL_DIR, MOCAP_DIR = SHARED / "real", SHARED / "mocap"
JS_DIR = ROOT / "tests" / "js"


def shared_assets(folder: Path) -> list[Path]:
    """Every .glb / .gltf below `folder` (empty when the folder does not exist)."""
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.rglob("*") if p.suffix in (".glb", ".gltf"))


def asset_params(folder: Path) -> list:
    """pytest params for the assets of a shared folder, or one skipped param saying why."""
    assets = shared_assets(folder)
    if not assets:
        reason = f"{folder} does not exist: shared third-party fixtures are not on this machine"
        return [pytest.param(None, marks=pytest.mark.skip(reason=reason), id="missing")]
    return [pytest.param(p, id=p.name) for p in assets]


# the synthetic fixtures with animations (fixtures/generate.py; textured.glb is for decimation)
ANIMATED_SYNTHETIC = [
    "chain.glb",
    "quantized.glb",
    "layouts.gltf",
    "rigid.gltf",
    "multi.glb",
    "face.glb",
    "spline_zero.glb",
]

REAL_ASSETS = asset_params(REAL_DIR)
MOCAP_ASSETS = asset_params(MOCAP_DIR)


def real_asset(name: str) -> Path:
    """The shared real asset of that file name (the test is skipped without it)."""
    found = [
        p.values[0] for p in REAL_ASSETS if p.values[0] is not None and p.values[0].name == name
    ]
    if not found:
        pytest.skip(f"{name} is not among the shared assets")
    return found[0]


def three_meshes(path: Path, animation: int, time: float) -> list[dict]:
    """Every mesh as three.js (GLTFLoader, with its MeshoptDecoder) poses it at `time` of
    `animation` (js/three_mesh.mjs): its JSON objects, one per mesh."""
    node = shutil.which("node")
    if node is None or not (JS_DIR / "node_modules" / "three").is_dir():
        pytest.fail("node or three.js (tests/js/node_modules) is missing: run `make test`")
    done = subprocess.run(
        [node, str(JS_DIR / "three_mesh.mjs"), str(path), str(animation), repr(time)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)


def three_posed(path: Path, animation: int, time: float) -> np.ndarray:
    """Every vertex [V, 3] as three.js poses it (`three_meshes`), all meshes together."""
    return np.concatenate([np.array(m["posed"]) for m in three_meshes(path, animation, time)])


@pytest.fixture(scope="session")
def synthetic(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with the repo's synthetic fixtures, freshly generated."""
    out = tmp_path_factory.mktemp("synthetic")
    subprocess.run([sys.executable, str(ROOT / "fixtures" / "generate.py"), str(out)], check=True)
    return out


def validate(*files: Path) -> list[dict]:
    """Khronos glTF-Validator reports (errors, warnings, infos, hints, messages) per file."""
    node = shutil.which("node")
    if node is None or not (JS_DIR / "node_modules" / "gltf-validator").is_dir():
        pytest.fail("the glTF-Validator is not installed: run `make test`")
    done = subprocess.run(
        [node, str(JS_DIR / "validate.mjs"), *map(str, files)],
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(done.stdout)


def error_codes(report: dict) -> dict[str, int]:
    """Count of each error code (severity 0) in a validator report."""
    counts: dict[str, int] = {}
    for message in report["messages"]:
        if message["severity"] == 0:
            counts[message["code"]] = counts.get(message["code"], 0) + 1
    return counts


def assert_valid_output(source: Path, output: Path) -> None:
    """The output has no validator error the input did not have (none if the input had none)."""
    before, after = validate(source, output)
    if before["errors"] == 0:
        assert after["errors"] == 0, after["messages"][:5]
    for code, count in error_codes(after).items():
        assert count <= error_codes(before).get(code, 0), (code, count)


@pytest.fixture(scope="session")
def default_cull(tmp_path_factory: pytest.TempPathFactory):
    """`run(source) -> (output, report)`: `cull` in the default mode, once per source per
    session, shared by the modules that check its outputs (bound, validator, three.js)."""
    from gltf_framecull import cull

    cache: dict[Path, tuple[Path, object]] = {}

    def run(source: Path) -> tuple[Path, object]:
        if source not in cache:
            out = tmp_path_factory.mktemp("default") / source.name
            cache[source] = (out, cull(source, out))
        return cache[source]

    return run


@pytest.fixture(scope="session")
def decimated(tmp_path_factory: pytest.TempPathFactory, synthetic: Path):
    """`run(source) -> decimated.Run`: a source culled with decimation, once per session."""
    from decimated import KEEP, RATIO, Run, resolve

    from gltf_framecull import cull

    cache: dict[Path, Run] = {}

    def run(source: Path | str) -> Run:
        path = resolve(source, synthetic)
        if path not in cache:
            output = tmp_path_factory.mktemp("decimated") / f"{path.stem}.glb"
            cache[path] = Run(path, output, cull(path, output, keep=KEEP, decimate=RATIO))
        return cache[path]

    return run


@pytest.fixture(scope="session")
def dancer(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The demo dancer: 25 joints, 481 frames at 120 fps with jitter (fixtures/demo.py)."""
    path = tmp_path_factory.mktemp("dancer") / "dancer.glb"
    subprocess.run([sys.executable, str(ROOT / "fixtures" / "demo.py"), str(path)], check=True)
    return path
