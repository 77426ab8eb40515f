"""The tools and how each one runs: the peers (glTF Transform's `resample`, `quantize` and
`meshopt`, gltfpack, from bench/node_modules) and gltf-framecull (the package this
interpreter imports), their command lines, the launcher that times a process (wall time from
spawn to exit, peak resident memory), the inputs under ../shared, and the machine and
versions a run records."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import numpy as np

import gltf_framecull

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
NODE_BIN = HERE / "node_modules" / ".bin"
# gltf-framecull run by this interpreter, so that the bench runs the very package it measures
# with (PYTHONPATH first, then the installed one; -P: not the working directory's)
FRAMECULL = (sys.executable, "-P", "-m", "gltf_framecull")
GLTF_TRANSFORM = NODE_BIN / "gltf-transform"
GLTFPACK = NODE_BIN / "gltfpack"

FRAMECULL_DEFAULT = "gltf-framecull"
FRAMECULL_KEEP = "gltf-framecull --keep 0.5"
FRAMECULL_AT_PEER = "gltf-framecull --max-error E_rs"
FRAMECULL_COMPRESS = "gltf-framecull --compress meshopt"
FRAMECULL_COMPRESS_AT_CC = "gltf-framecull --compress meshopt --max-error-rel E_cc/10"
FRAMECULL_KHR_AT_CC = "gltf-framecull --compress meshopt-khr --max-error-rel E_cc/10"
RESAMPLE = "gltf-transform resample"
QUANTIZE = "gltf-transform quantize"
MESHOPT = "gltf-transform meshopt"
GLTFPACK_DEFAULT = "gltfpack"
GLTFPACK_NOQ = "gltfpack -noq"
GLTFPACK_CC = "gltfpack -cc"
GLTFPACK_CC_KHR = "gltfpack -cc -ce khr"

# The tools whose wall times the time targets compare are run this many times, taking turns
# after their first runs (run.time_in_turns), and timed by the shortest run (the machine's
# speed varies from minute to minute); every other row is one run.
TIMED_TOOLS = (FRAMECULL_DEFAULT, RESAMPLE, GLTFPACK_DEFAULT)
TIMING_RUNS = 5

TOOL_ORDER = (
    FRAMECULL_DEFAULT,
    FRAMECULL_KEEP,
    FRAMECULL_AT_PEER,
    FRAMECULL_COMPRESS,
    FRAMECULL_COMPRESS_AT_CC,
    FRAMECULL_KHR_AT_CC,
    RESAMPLE,
    QUANTIZE,
    MESHOPT,
    GLTFPACK_DEFAULT,
    GLTFPACK_NOQ,
    GLTFPACK_CC,
    GLTFPACK_CC_KHR,
)


def tool_command(tool: str, src: Path, dst: Path, bound: float | None = None) -> list[str]:
    """The exact command line of one tool (peers from bench/node_modules); `bound`: the value
    of --max-error or --max-error-rel of the AT_PEER tools. gltf-framecull prints its summary
    as JSON (`--json`), for the error it reports."""
    framecull = [*FRAMECULL, str(src), str(dst), "--json"]
    commands = {
        FRAMECULL_DEFAULT: framecull,
        FRAMECULL_KEEP: [*framecull, "--keep", "0.5"],
        FRAMECULL_COMPRESS: [*framecull, "--compress", "meshopt"],
        RESAMPLE: [str(GLTF_TRANSFORM), "resample", str(src), str(dst)],
        QUANTIZE: [str(GLTF_TRANSFORM), "quantize", str(src), str(dst)],
        MESHOPT: [str(GLTF_TRANSFORM), "meshopt", str(src), str(dst)],
        GLTFPACK_DEFAULT: [str(GLTFPACK), "-i", str(src), "-o", str(dst)],
        GLTFPACK_NOQ: [str(GLTFPACK), "-i", str(src), "-o", str(dst), "-noq"],
        GLTFPACK_CC: [str(GLTFPACK), "-i", str(src), "-o", str(dst), "-cc"],
        GLTFPACK_CC_KHR: [str(GLTFPACK), "-i", str(src), "-o", str(dst), "-cc", "-ce", "khr"],
    }
    if tool == FRAMECULL_AT_PEER:
        return [*framecull, "--max-error", repr(bound)]
    if tool in (FRAMECULL_COMPRESS_AT_CC, FRAMECULL_KHR_AT_CC):
        mode = "meshopt" if tool == FRAMECULL_COMPRESS_AT_CC else "meshopt-khr"
        return [*framecull, "--compress", mode, "--max-error-rel", repr(bound)]
    return commands[tool]


@dataclass
class Process:
    """One finished tool process: wall time (s), peak resident memory (MiB), exit code."""

    wall: float
    peak_mib: float
    returncode: int
    output: str


# Spawns the tool, waits for it and writes "wall maxrss exitcode" to argv[1]. The launcher is a
# bare interpreter (-I -S, about 8 MiB): a child's peak RSS starts at the high-water mark of
# the process it was spawned from, so spawning from this script (numpy, assets loaded) would
# count this script's memory; the launcher's 8 MiB is below every tool's own peak.
LAUNCHER = """
import os, sys, time
started = time.perf_counter()
pid = os.posix_spawn(sys.argv[2], sys.argv[2:], os.environ)
_, status, usage = os.wait4(pid, 0)
wall = time.perf_counter() - started
with open(sys.argv[1], "w") as out:
    out.write(f"{wall!r} {usage.ru_maxrss} {os.waitstatus_to_exitcode(status)}")
"""


def run_process(argv: list[str]) -> Process:
    """Run `argv` alone and measure it: wall time from spawn to exit, and the peak resident
    set size of that process (wait4's rusage), both taken by a small launcher process."""
    with tempfile.TemporaryDirectory() as temp:
        result = Path(temp) / "result"
        done = subprocess.run(
            [sys.executable, "-I", "-S", "-c", LAUNCHER, str(result), *argv],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            check=False,
        )
        text = done.stdout.decode("utf-8", "replace")
        if not result.exists():
            return Process(0.0, 0.0, done.returncode or 1, text)
        wall, peak_kib, code = result.read_text().split()
    return Process(float(wall), int(peak_kib) / 1024.0, int(code), text)


def discover(shared: Path) -> list[tuple[str, Path]]:
    """(group, path) of every .glb/.gltf under shared/real (recursively) and shared/mocap."""
    found = []
    for group in ("real", "mocap"):
        folder = shared / group
        if folder.is_dir():
            paths = [p for p in folder.rglob("*") if p.suffix.lower() in (".glb", ".gltf")]
            found += [(group, p) for p in sorted(paths)]
    return found


def _package_version(name: str) -> str:
    manifest = HERE / "node_modules" / name / "package.json"
    try:
        return json.loads(manifest.read_text())["version"]
    except (OSError, ValueError, KeyError):
        return "not installed"


def machine() -> list[str]:
    """Lines describing the machine and the tool versions."""
    memory = "unknown"
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                memory = f"{int(line.split()[1]) / 1024**2:.1f} GiB"
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    node = subprocess.run(["node", "--version"], capture_output=True, text=True, check=False)
    return [
        f"- machine: `{platform.machine()}`, {cpu}, {os.cpu_count()} cores (nproc), "
        f"{memory} memory; {platform.platform()}",
        f"- date: {datetime.now(UTC):%Y-%m-%d %H:%M} UTC",
        f"- gltf-framecull {metadata.version('gltf-framecull')} from "
        f"`{Path(gltf_framecull.__file__).parent}` (Python {platform.python_version()}, "
        f"numpy {np.__version__})",
        f"- @gltf-transform/cli {_package_version('@gltf-transform/cli')}, gltfpack "
        f"{_package_version('gltfpack')} (npm package, WebAssembly build), node "
        f"{node.stdout.strip() or 'unknown'}",
    ]
