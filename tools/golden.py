"""Golden outputs: run every fixture through every mode and record what was written.

    python tools/golden.py OUT.json [--repo DIR] [--jobs N] [--only SUBSTRING]

Every synthetic fixture (fixtures/*.glb, *.gltf, made by `make fixtures`) and every asset
under ../shared/fixtures goes through each mode in MODES, then once more through the same
mode on its own output. For every run the SHA-256 of each file written (GLB, glTF, .bin,
HTML report) and of the `--json` report (timings and paths taken out) is recorded, with the
exit code. Run it on two commits (`--repo` points at the checkout whose package is
imported) and compare the two JSON files with `--compare A.json B.json`: a refactor that
changed nothing prints no difference.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared" / "fixtures"

MODES: dict[str, list[str]] = {
    "default": [],
    "keep": ["--keep", "0.5"],
    "thresholds": ["--ta", "0.001", "--td", "0.0005"],
    "keys-shared": ["--keys", "shared"],
    "keys-per-channel": ["--keys", "per-channel"],
    "keys-auto": ["--keys", "auto", "--max-error-rel", "0.002"],
    "max-error": ["--max-error", "0.005"],
    "decimate": ["--decimate", "0.5"],
    "mobile": ["--preset", "mobile"],
    "report": ["--report", "{out}/report.html"],
}
TIMING_KEYS = {"seconds"}
PATH_KEYS = {"input", "output"}


def assets(shared: Path) -> list[Path]:
    """The synthetic fixtures and the shared real and mocap assets (main files only)."""
    found = sorted(p for p in (ROOT / "fixtures").iterdir() if p.suffix in (".glb", ".gltf"))
    for folder in ("real", "mocap"):
        base = shared / folder
        if base.is_dir():
            found += sorted(
                p for p in base.rglob("*") if p.suffix in (".glb", ".gltf") and p.is_file()
            )
    return found


def _clean(value: object, out: str) -> object:
    """The report without timings and with the run's folder replaced by OUT."""
    if isinstance(value, dict):
        return {
            k: (None if k in PATH_KEYS else _clean(v, out))
            for k, v in value.items()
            if k not in TIMING_KEYS
        }
    if isinstance(value, list):
        return [_clean(v, out) for v in value]
    if isinstance(value, str):
        return value.replace(out, "OUT")
    return value


RUN_TIME = re.compile(rb"<b>[0-9.]+ s</b><span>run time")  # the HTML report's timing card


def _hashes(folder: Path) -> dict[str, str]:
    """SHA-256 of every file written, the HTML report's run time taken out."""
    return {
        p.name: hashlib.sha256(RUN_TIME.sub(b"", p.read_bytes())).hexdigest()
        for p in sorted(folder.iterdir())
        if p.is_file()
    }


def _run(repo: Path, src: Path, dst: Path, flags: list[str]) -> dict[str, object]:
    env = {**os.environ, "PYTHONPATH": str(repo), "PYTHONHASHSEED": "0"}
    out = str(dst.parent)
    args = [a.replace("{out}", out) for a in flags]
    proc = subprocess.run(
        [sys.executable, "-m", "gltf_framecull", str(src), str(dst), *args, "--json"],
        capture_output=True,
        text=True,
        env=env,
        cwd=repo,
        check=False,
    )
    result: dict[str, object] = {"exit": proc.returncode}
    if proc.returncode == 0:
        report = json.loads(proc.stdout)
        text = json.dumps(_clean(report, out), sort_keys=True)
        result["report"] = hashlib.sha256(text.encode()).hexdigest()
    else:
        result["stderr"] = re.sub(r"/tmp/\S+", "OUT", proc.stderr.strip().splitlines()[-1])
    return result


def _name(asset: Path, shared: Path) -> str:
    """The asset's path below the fixtures folder it came from."""
    base = shared if asset.is_relative_to(shared) else ROOT / "fixtures"
    return f"{base.name}/{asset.relative_to(base)}"


def run_case(
    repo: Path, shared: Path, asset: Path, mode: str
) -> tuple[str, dict[str, object]]:
    """Both passes of one asset through one mode: {pass: {exit, report, files}}."""
    key = f"{_name(asset, shared)}::{mode}"
    record: dict[str, object] = {}
    with tempfile.TemporaryDirectory() as tmp:
        first_dir, second_dir = Path(tmp, "first"), Path(tmp, "second")
        first_dir.mkdir()
        second_dir.mkdir()
        first = first_dir / f"out{asset.suffix}"
        record["first"] = _run(repo, asset, first, MODES[mode])
        record["first_files"] = _hashes(first_dir)
        if first.exists():
            record["second"] = _run(repo, first, second_dir / first.name, MODES[mode])
            record["second_files"] = _hashes(second_dir)
    return key, record


def compare(a: Path, b: Path) -> int:
    """Print every case recorded in both files whose record differs; exit 1 if any does."""
    left, right = json.loads(a.read_text()), json.loads(b.read_text())
    both = sorted(set(left) & set(right))
    differ = [key for key in both if left[key] != right[key]]
    for key in differ:
        print(f"{key}:\n  {left[key]}\n  {right[key]}")
    only = len(set(left) ^ set(right))
    print(f"{len(both)} cases in both, {len(differ)} differ, {only} in one file only")
    return 1 if differ else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("output", type=Path, nargs="?")
    parser.add_argument("--repo", type=Path, default=ROOT)
    parser.add_argument("--shared", type=Path, default=SHARED)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--only", default="", help="only assets whose path contains this")
    parser.add_argument("--modes", default=",".join(MODES), help="comma-separated modes")
    parser.add_argument("--compare", nargs=2, type=Path, metavar=("A", "B"))
    args = parser.parse_args()
    if args.compare:
        return compare(*args.compare)
    cases = [
        (asset, mode)
        for asset in assets(args.shared.resolve())
        if args.only in str(asset)
        for mode in args.modes.split(",")
    ]
    repo = args.repo.resolve()
    with ThreadPoolExecutor(args.jobs) as pool:
        results = dict(pool.map(lambda c: run_case(repo, args.shared.resolve(), *c), cases))
    args.output.write_text(json.dumps(results, indent=1, sort_keys=True) + "\n")
    print(f"{len(results)} cases written to {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
