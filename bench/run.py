"""Benchmark gltf-framecull against glTF Transform's `resample`, `quantize` and `meshopt`
and gltfpack (default, -noq, -cc).

`make bench` installs the peers (bench/package.json) and runs this script with the venv's
Python. Every tool runs as its own process, one at a time; each output is then measured here:
keys kept, animation bytes as stored, file bytes, wall time, peak memory, and the largest
probe error of the project's metric (gltf_framecull.measure.metrics) against the original,
and for gltf-framecull's default and --compress meshopt outputs the "strict" error: every
vertex, 8 times per frame interval, by the independent tests/reference.py. Also: the exact
minimum of shared kept frames (dynamic programming) on clips of up to --dp-max-frames frames,
against gltf-framecull's shared-frame selection. Writes bench/results.md and prints it.

The stages, one module each: peers.py (the tools, running and timing them), synthetic.py (the
synthetic inputs), inputs.py (what an input holds), mapping.py (a peer's output mapped back,
and its error), measure.py (one output measured; the strict error), optimum.py (the DP),
targets.py, targets_bound.py and targets_size.py (the verdicts), write.py (results.md); this
file runs them.

Usage: python bench/run.py [--shared DIR] [--results FILE] [--only TEXT...] [--joints N]
[--frames N] [--dp-max-frames N] [--no-synthetic] [--no-dp] [--no-strict]
"""

from __future__ import annotations

import argparse
import compileall
import shutil
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:  # the bench's modules, also when this file is run by path
    sys.path.insert(0, str(HERE))

from inputs import Original  # noqa: E402
from measure import STRICT_CLIP_INTERVAL_STEP, STRICT_TOOLS, Row, measure, read_report  # noqa: E402
from optimum import Optimality, optimality  # noqa: E402
from peers import (  # noqa: E402
    FRAMECULL_AT_PEER,
    FRAMECULL_COMPRESS,
    FRAMECULL_COMPRESS_AT_CC,
    FRAMECULL_DEFAULT,
    FRAMECULL_KHR_AT_CC,
    GLTF_TRANSFORM,
    GLTFPACK,
    GLTFPACK_CC,
    MESHOPT,
    RESAMPLE,
    ROOT,
    TIMED_TOOLS,
    TIMING_RUNS,
    TOOL_ORDER,
    discover,
    run_process,
    tool_command,
)
from synthetic import synthetic_inputs, wanted  # noqa: E402
from targets import target_keys, target_large, target_optimum, target_time  # noqa: E402
from targets_bound import bound_targets  # noqa: E402
from targets_size import size_targets  # noqa: E402
from write import log_row, report  # noqa: E402


def run_tool(
    original: Original,
    tool: str,
    out_dir: Path,
    bound: float | None = None,
    strict: bool = True,
) -> Row:
    """Run one tool on one input (always writing .glb; `bound`: the value of --max-error or
    --max-error-rel of a tool at a peer's error) and measure its output (strict: also the
    STRICT_TOOLS' outputs by `strict_error`)."""
    row = Row(original.group, original.name, tool, original, bound_given=bound)
    safe = "".join(c if c.isalnum() else "_" for c in f"{original.name}-{tool}")
    dst = out_dir / f"{safe}.glb"
    row.process = run_process(tool_command(tool, original.path, dst, bound))
    if row.process.returncode != 0 or not dst.exists():
        lines = row.process.output.strip().splitlines() or [""]
        row.failure = f"exit {row.process.returncode}: {lines[-1][:120]}"
        return row
    try:
        same = tool.startswith("gltf-framecull")
        if same:
            read_report(row)
        checked = tool in STRICT_TOOLS
        row.measured = measure(original, dst, same, check=checked, strict=strict and checked)
    except Exception as exc:  # a peer output we cannot read is a result too
        row.failure = f"output not measurable: {type(exc).__name__}: {exc}"[:160]
    return row


def bench_input(original: Original, out_dir: Path, log: Any, strict: bool = True) -> list[Row]:
    """Every tool on one input, the peers before the gltf-framecull runs at their measured
    error: --max-error E_rs (resample's error) and --max-error-rel E_cc/10 (a tenth of
    gltfpack -cc's error as a fraction of the model size)."""
    rows: dict[str, Row] = {}
    at_peer_tools = (FRAMECULL_AT_PEER, FRAMECULL_COMPRESS_AT_CC, FRAMECULL_KHR_AT_CC)
    for tool in (t for t in TOOL_ORDER if t not in at_peer_tools):
        rows[tool] = run_tool(original, tool, out_dir, strict=strict)
        log(rows[tool])
    e_cc = rows[GLTFPACK_CC].error
    at_peer = {
        FRAMECULL_AT_PEER: rows[RESAMPLE].error,
        FRAMECULL_COMPRESS_AT_CC: None if e_cc is None else e_cc / original.size / 10,
        FRAMECULL_KHR_AT_CC: None if e_cc is None else e_cc / original.size / 10,
    }
    for tool, bound in at_peer.items():
        if bound is not None:
            rows[tool] = run_tool(original, tool, out_dir, bound)
            log(rows[tool])
    time_in_turns(original, out_dir, [rows[t] for t in TIMED_TOOLS if t in rows])
    return list(rows.values())


def time_in_turns(original: Original, out_dir: Path, rows: list[Row]) -> None:
    """The TIMED_TOOLS' rows timed by the shortest of TIMING_RUNS runs: after each one's
    first run, TIMING_RUNS − 1 rounds of one more run of each, taking turns, so that the
    tools the time targets compare meet the same moments of the machine (its speed drifts
    from minute to minute; runs of one tool in a row would meet it at one moment)."""
    timed = [row for row in rows if row.process.returncode == 0]
    for _ in range(TIMING_RUNS - 1):
        for row in timed:
            safe = "".join(c if c.isalnum() else "_" for c in f"{original.name}-{row.tool}")
            again = out_dir / f"{safe}.again.glb"
            rerun = run_process(tool_command(row.tool, original.path, again, row.bound_given))
            if rerun.returncode == 0:
                row.process = replace(
                    row.process,
                    wall=min(row.process.wall, rerun.wall),
                    peak_mib=max(row.process.peak_mib, rerun.peak_mib),
                )


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns the exit code (0 also when a target fails)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=ROOT.parent / "shared" / "fixtures")
    parser.add_argument("--results", type=Path, default=HERE / "results.md")
    parser.add_argument(
        "--only", nargs="+", help="only inputs whose name contains one of these (development)"
    )
    parser.add_argument("--joints", type=int, default=100)
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--dp-max-frames", type=int, default=300)
    parser.add_argument("--no-synthetic", action="store_true")
    parser.add_argument("--no-dp", action="store_true")
    parser.add_argument("--no-strict", action="store_true", help="skip the strict error")
    args = parser.parse_args(argv)
    missing = [str(p) for p in (GLTF_TRANSFORM, GLTFPACK) if not p.exists()]
    if missing:
        print(f"bench: missing {', '.join(missing)}; run `make bench`", file=sys.stderr)
        return 2
    started = time.perf_counter()
    # As a wheel install does: the package's bytecode written once, so that no run pays to
    # compile it (PYTHONDONTWRITEBYTECODE would otherwise make every process recompile).
    compileall.compile_dir(ROOT / "gltf_framecull", quiet=1)
    notes = []
    inputs = discover(args.shared)
    if not inputs:
        notes.append(f"{args.shared} not found: only the synthetic inputs were run")
        print(f"bench: {notes[-1]}", file=sys.stderr)
    with tempfile.TemporaryDirectory(prefix="framecull-bench-") as temp:
        work = Path(temp)
        inputs = [(g, p) for g, p in inputs if wanted(args, p.name)]
        inputs += [("synthetic", p) for p in synthetic_inputs(work, args, notes)]
        if args.only:
            notes.append(f"partial run: only inputs whose name contains one of {args.only}")
        if args.no_strict:
            notes.append("strict error not measured (--no-strict)")
        if not inputs:
            print("bench: no input", file=sys.stderr)
            return 2
        rows, found = run_inputs(inputs, work, args, notes)
    clip = f"synthetic_{args.joints}x{args.frames}.glb"
    verdicts = [
        target_keys(rows),
        target_optimum(found),
        target_time(rows),
        target_large(rows, clip),
        *bound_targets(rows, clip),
        *size_targets(rows),
    ]
    text = report(rows, found, verdicts, notes, args, time.perf_counter() - started)
    args.results.write_text(text)
    print(text)
    for verdict in verdicts:
        print(f"{verdict.label}: {verdict.name}: {verdict.detail}")
    return 0


def run_inputs(
    inputs: list[tuple[str, Path]], work: Path, args: argparse.Namespace, notes: list[str]
) -> tuple[list[Row], list[Optimality]]:
    """Every tool on every input, one process at a time, after a warm-up run of each tool
    on the smallest input; and the DP optimum on the non-synthetic ones."""
    warm = work / "warm"
    warm.mkdir()
    smallest = min(inputs, key=lambda gp: gp[1].stat().st_size)[1]
    for tool in (FRAMECULL_DEFAULT, FRAMECULL_COMPRESS, RESAMPLE, MESHOPT, GLTFPACK_CC):
        run_process(tool_command(tool, smallest, warm / "out.glb"))
    rows: list[Row] = []
    found: list[Optimality] = []
    for group, path in inputs:
        name = str(path.relative_to(args.shared / group)) if group != "synthetic" else path.name
        print(f"{group}/{name}", file=sys.stderr, flush=True)
        original = Original.load(group, name, path)
        if name == f"synthetic_{args.joints}x{args.frames}.glb":
            original.strict_step = STRICT_CLIP_INTERVAL_STEP
        out_dir = work / group / name.replace("/", "_")
        out_dir.mkdir(parents=True)
        rows += bench_input(original, out_dir, log_row, strict=not args.no_strict)
        if not args.no_dp and group != "synthetic":
            try:
                found += optimality(original, args.dp_max_frames)
            except Exception as exc:  # the DP uses library internals that may change
                notes.append(f"DP failed on {name}: {type(exc).__name__}: {exc}")
                print(f"bench: {notes[-1]}", file=sys.stderr)
        shutil.rmtree(out_dir)
    return rows, found


if __name__ == "__main__":
    sys.exit(main())
