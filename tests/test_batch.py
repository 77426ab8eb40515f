"""Batches: --out-dir over files and folders, --jobs, failures that do not stop the others,
--json, progress on a terminal, any Executor, and a real Dask cluster."""

from __future__ import annotations

import json
import os
import pty
import re
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from conftest import REAL_DIR, error_codes, validate

from gltf_framecull import cull, cull_many

EXPECTED = ["a/chain.glb", "a/b/layouts.gltf", "rigid.gltf", "multi.glb"]  # broken.glb fails


@pytest.fixture
def tree(tmp_path: Path, synthetic: Path) -> Path:
    """src/ with nested folders, a .gltf with its .bin, a broken file; extra/multi.glb."""
    src = tmp_path / "src"
    (src / "a" / "b").mkdir(parents=True)
    shutil.copy(synthetic / "chain.glb", src / "a" / "chain.glb")
    shutil.copy(synthetic / "layouts.gltf", src / "a" / "b" / "layouts.gltf")
    shutil.copy(synthetic / "layouts.bin", src / "a" / "b" / "layouts.bin")
    shutil.copy(synthetic / "rigid.gltf", src / "rigid.gltf")
    (src / "broken.glb").write_bytes(b"glTF\x02\x00\x00\x00\xff\xff\x00\x00 truncated")
    (src / "notes.txt").write_text("not an asset")
    (tmp_path / "extra").mkdir()
    shutil.copy(synthetic / "multi.glb", tmp_path / "extra" / "multi.glb")
    return tmp_path


def run(*args: str | Path, **kwargs) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gltf_framecull", *map(str, args)],
        capture_output=True,
        text=True,
        **kwargs,
    )


def source_of(tree: Path, relative: str) -> Path:
    return tree / ("extra" if relative == "multi.glb" else "src") / relative


def files_below(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def test_out_dir_keeps_relative_paths_and_a_broken_file_does_not_stop_the_others(
    tree: Path,
) -> None:
    out = tree / "out"
    done = run("--out-dir", out, tree / "src", tree / "extra" / "multi.glb", "--jobs", "2")
    assert done.returncode == 2, done.stderr
    written = files_below(out)
    assert sorted(written) == sorted([*EXPECTED, "a/b/layouts.bin"])
    # each output is the one a single-file run writes
    for relative in EXPECTED:
        single = tree / "single" / relative
        single.parent.mkdir(parents=True, exist_ok=True)
        cull(source_of(tree, relative), single)
        assert written[relative] == single.read_bytes(), relative
    assert written["a/b/layouts.bin"] == (tree / "single" / "a/b/layouts.bin").read_bytes()
    # not a terminal: one plain line per file, then the summary
    lines = done.stdout.splitlines()
    per_file = [line for line in lines if line.split(" ", 1)[0] in ("processed", "failed")]
    assert len(per_file) == 5
    assert sum(line.startswith("failed") and "broken.glb" in line for line in per_file) == 1
    assert lines[-1].startswith("5 files: 4 processed, 0 already processed, 1 failed")
    errors = done.stderr.strip().splitlines()
    assert len(errors) == 1 and "broken.glb" in errors[0] and "Traceback" not in done.stderr
    reports = validate(*(out / r for r in EXPECTED))
    assert [r["errors"] for r in reports] == [0] * 4, [r["messages"][:3] for r in reports]


def test_json_gives_one_object_with_every_file(tree: Path) -> None:
    out = tree / "out"
    done = run("--out-dir", out, tree / "src", tree / "extra", "--jobs", "2", "--json")
    assert done.returncode == 2
    result = json.loads(done.stdout)
    assert result["processed"] == 4 and result["failed"] == 1 and result["already_processed"] == 0
    assert result["jobs"] == 2 and result["config"] is None
    by_input = {Path(f["input"]).name: f for f in result["files"]}
    assert sorted(by_input) == sorted(["broken.glb", *(Path(r).name for r in EXPECTED)])
    broken = by_input.pop("broken.glb")
    assert broken["status"] == "failed" and "broken.glb" in broken["error"]
    for name, entry in by_input.items():
        assert entry["status"] == "processed"
        output = Path(entry["output"])
        bins = [output.with_suffix(".bin")] if name == "layouts.gltf" else []  # external buffer
        assert entry["file_bytes_after"] == sum(p.stat().st_size for p in [output, *bins])
        assert 0 < entry["max_vertex_error"] <= entry["error_bound"], name
        assert entry["animations"] and entry["settings"]["max_error_rel"] == 0.001
    assert result["animation_bytes_after"] == sum(
        f["animation_bytes_after"] for f in by_input.values()
    )
    # a second batch over the outputs changes nothing: every file is passed through
    again = json.loads(run("--out-dir", tree / "out2", out, "--json").stdout)
    assert again["already_processed"] == 4 and again["processed"] == 0
    assert files_below(tree / "out2") == files_below(out)


def test_two_inputs_for_one_output_are_bad_usage(tree: Path) -> None:
    shutil.copy(tree / "extra" / "multi.glb", tree / "src" / "a" / "multi.glb")
    done = run("--out-dir", tree / "out", tree / "src" / "a" / "multi.glb", tree / "extra")
    assert done.returncode == 2 and "would both be written" in done.stderr
    assert not (tree / "out").exists()


def test_the_api_takes_any_executor(tree: Path) -> None:
    paths = [tree / "src", tree / "extra"]
    with ThreadPoolExecutor(2) as executor:
        threads = cull_many(paths, tree / "threads", executor=executor)
    processes = cull_many(paths, tree / "processes", jobs=2)
    assert [r.input for r in threads] == [r.input for r in processes]
    assert [r.status for r in threads].count("failed") == 1
    assert files_below(tree / "threads") == files_below(tree / "processes")
    with pytest.raises(ValueError, match="keep must be"):
        cull_many(paths, tree / "bad", keep=2.0)


def test_a_terminal_gets_a_progress_bar_and_a_table(tree: Path) -> None:
    leader, follower = pty.openpty()
    env = {**os.environ, "COLUMNS": "120", "TERM": "xterm"}
    process = subprocess.Popen(
        [sys.executable, "-m", "gltf_framecull", "--out-dir", tree / "out", tree / "extra"],
        stdout=follower,
        stderr=follower,
        env=env,
    )
    os.close(follower)
    chunks = []
    while True:
        try:
            chunk = os.read(leader, 65536)
        except OSError:  # the terminal closed
            break
        if not chunk:
            break
        chunks.append(chunk)
    assert process.wait(timeout=60) == 0
    os.close(leader)
    screen = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", b"".join(chunks).decode("utf-8", "replace"))
    assert "━" in screen and "1/1" in screen  # rich's progress bar
    assert "┃ file" in screen and "multi.glb" in screen  # rich's table
    assert "1 file: 1 processed" in screen


# The cluster and its client run in a process of their own: distributed leaves threads
# behind (its event loop), and a test process with threads forks no copies (fork.py), so
# the tests of forking that a worker runs later would find no copy.
DASK_CLUSTER_RUN = """
import json, os, subprocess, sys
from pathlib import Path
import distributed
from gltf_framecull import cull_many
tree = Path(sys.argv[1])
with distributed.LocalCluster(
    n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
) as cluster:
    address = cluster.scheduler_address
    command = [sys.executable, "-m", "gltf_framecull", "--out-dir", str(tree / "dask"),
               str(tree / "src"), str(tree / "extra"), "--dask", address]
    done = subprocess.run(command, capture_output=True, text=True)
    with distributed.Client(address) as client:
        api = cull_many([tree / "src"], tree / "dask-api", executor=client.get_executor())
        workers = client.run(os.getpid)
print(json.dumps({"code": done.returncode, "stderr": done.stderr, "pid": os.getpid(),
                  "statuses": [r.status for r in api], "workers": list(workers.values())}))
"""


def test_dask_cluster_gives_the_same_files(tree: Path) -> None:
    pytest.importorskip("distributed")
    cull_many([tree / "src", tree / "extra"], tree / "local", jobs=1)
    ran = subprocess.run(
        [sys.executable, "-c", DASK_CLUSTER_RUN, str(tree)], capture_output=True, text=True
    )
    assert ran.returncode == 0, ran.stderr
    found = json.loads(ran.stdout.strip().splitlines()[-1])
    assert found["code"] == 2, found["stderr"]  # broken.glb
    assert "broken.glb" in found["stderr"]
    assert files_below(tree / "dask") == files_below(tree / "local")
    assert files_below(tree / "dask-api") == {
        k: v for k, v in files_below(tree / "local").items() if k != "multi.glb"
    }
    assert found["statuses"].count("processed") == 3
    assert found["pid"] not in found["workers"]  # the files really ran in a worker process


def test_an_unreachable_scheduler_is_one_line(tree: Path) -> None:
    pytest.importorskip("distributed")
    env = {**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "1s"}
    done = run("--out-dir", tree / "out", tree / "extra", "--dask", "tcp://127.0.0.1:9", env=env)
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and "--dask" in done.stderr


REAL_SMALL = ["RiggedSimple.glb", "SimpleSkin.gltf", "gltf_simple_skin_step.gltf"]


@pytest.mark.skipif(not REAL_DIR.is_dir(), reason=f"{REAL_DIR} does not exist")
def test_real_assets_in_a_batch(tmp_path: Path) -> None:
    out = tmp_path / "out"
    done = run("--out-dir", out, *(REAL_DIR / n for n in REAL_SMALL), "--jobs", "2", "--json")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["processed"] == 3 and result["failed"] == 0
    for entry in result["files"]:
        assert entry["max_vertex_error"] <= entry["error_bound"]
    for before, after in zip(
        validate(*(REAL_DIR / n for n in REAL_SMALL)),
        validate(*(out / n for n in REAL_SMALL)),
        strict=True,
    ):
        for code, count in error_codes(after).items():
            assert count <= error_codes(before).get(code, 0), (after["file"], code)
