"""The targets on the bound and the speed: the strict error within the bound on every file,
the reported error at or above the strict error and within 10% of it, the time per real and
mocap file against gltf-transform resample's, the median time against gltfpack's, the large
synthetic clip and the face clip; each a `Verdict` with its numbers ("not run" when the rows
it needs are missing)."""

from __future__ import annotations

import statistics

from measure import Row
from peers import FRAMECULL_DEFAULT, GLTFPACK_DEFAULT, RESAMPLE
from targets import Verdict, by_tool

from gltf_framecull import Options

REPORTED_EXCESS = 0.10  # the reported error at most 10% above the strict one
ROUNDING = 1e-7  # of the model size: float32 rounding, below which two errors are equal
LARGE_SECONDS = 5.0  # the large synthetic clip
LARGE_PEAK_MIB = 1024.0  # 1 GB
FACE_SECONDS = 3.0  # face.glb
FACE = "face.glb"
MEDIAN_FACTOR = 2.0  # the median time against gltfpack's
MEASURED_GROUPS = ("real", "mocap")


def bound_of(row: Row) -> float:
    """The bound of a row: the one gltf-framecull reported, or the default one."""
    return row.bound if row.bound is not None else Options.make().bound(row.original.size)


def _rel(value: float | None, row: Row) -> str:
    return "n/a" if value is None else f"{100 * value / row.original.size:.4g}%"


def target_strict(rows: list[Row], tool: str, name: str) -> Verdict:
    """The strict error of `tool`'s output ≤ its bound on every file it ran on."""
    mine = list(by_tool(rows, tool).values())
    done = [r for r in mine if r.measured is not None and r.measured.strict is not None]
    if not done:
        return Verdict(name, None, "not run (no strict error measured; --no-strict skips it)")
    over = [r for r in done if r.measured.strict > bound_of(r)]
    missing = [r.input for r in mine if r not in done]
    worst = max(done, key=lambda r: r.measured.strict / bound_of(r))
    detail = (
        f"{len(done) - len(over)} of {len(done)} files within the bound; worst {worst.input}: "
        f"strict {_rel(worst.measured.strict, worst)} against the bound "
        f"{_rel(bound_of(worst), worst)} of the size"
        + (f"; over the bound: {', '.join(r.input for r in over)}" if over else "")
        + (f"; strict error not measured on: {', '.join(missing)}" if missing else "")
    )
    return Verdict(name, not over and not missing, detail)


def target_reported(rows: list[Row]) -> Verdict:
    """The error gltf-framecull reports ≥ the strict error and ≤ 1.1 × it, on every file."""
    name = "(f) reported error ≥ strict error and within 10% of it, on every file"
    mine = list(by_tool(rows, FRAMECULL_DEFAULT).values())
    done = [
        r for r in mine if r.measured and r.measured.strict is not None and r.reported is not None
    ]
    table = [
        "| input | reported (% of size) | strict (% of size) | reported / strict | ok |",
        "|---|--:|--:|--:|---|",
    ]
    if not done:
        return Verdict(name, None, "not run (no strict or no reported error)", table)
    failed = []
    for r in done:
        strict, reported, slack = r.measured.strict, r.reported, ROUNDING * r.original.size
        ok = strict - slack <= reported <= (1 + REPORTED_EXCESS) * strict + slack
        ratio = f"{reported / strict:.3f}" if strict else "-"
        table.append(
            f"| {r.input} | {_rel(reported, r)} | {_rel(strict, r)} | {ratio} | "
            f"{'yes' if ok else 'no'} |"
        )
        if not ok:
            failed.append(f"{r.input} ({ratio})")
    missing = [r.input for r in mine if r not in done]
    ratios = [r.reported / r.measured.strict for r in done if r.measured.strict]
    detail = (
        f"{len(done) - len(failed)} of {len(done)} files"
        + (f"; reported / strict from {min(ratios):.3f} to {max(ratios):.3f}" if ratios else "")
        + (f"; outside: {', '.join(failed)}" if failed else "")
        + (f"; not measured: {', '.join(missing)}" if missing else "")
    )
    return Verdict(name, not failed and not missing, detail, table)


def _walls(rows: list[Row], tool: str) -> dict[str, float]:
    """Input → wall time of `tool` on the real and mocap files it ran on without failing."""
    return {
        name: r.process.wall
        for name, r in by_tool(rows, tool).items()
        if r.group in MEASURED_GROUPS and r.process is not None and not r.failure
    }


def target_time_each(rows: list[Row]) -> Verdict:
    """Every real and mocap file: gltf-framecull's default time ≤ gltf-transform resample's."""
    name = "(g) time per real and mocap file ≤ gltf-transform resample's"
    ours, resample = _walls(rows, FRAMECULL_DEFAULT), _walls(rows, RESAMPLE)
    both = [n for n in ours if n in resample]
    table = [
        "| input | gltf-framecull s | gltf-transform resample s | ratio |",
        "|---|--:|--:|--:|",
    ]
    if not both:
        return Verdict(name, None, "not run (no real or mocap file)", table)
    ratios = sorted(((ours[n] / resample[n], n) for n in both), reverse=True)
    table += [f"| {n} | {ours[n]:.2f} | {resample[n]:.2f} | {q:.2f}× |" for q, n in ratios]
    slower = [f"{n} ({q:.2f}×)" for q, n in ratios if q > 1.0]
    detail = (
        f"{len(both) - len(slower)} of {len(both)} files no slower; worst {ratios[0][1]} at "
        f"{ratios[0][0]:.2f}× resample's time"
        + (f"; slower: {', '.join(slower)}" if slower else "")
    )
    return Verdict(name, not slower, detail, table)


def target_time_median(rows: list[Row]) -> Verdict:
    """The median default time over the real and mocap files ≤ 2 × gltfpack's median."""
    name = "(h) median time over the real and mocap files ≤ 2× gltfpack's"
    ours, pack = _walls(rows, FRAMECULL_DEFAULT), _walls(rows, GLTFPACK_DEFAULT)
    both = [n for n in ours if n in pack]
    if not both:
        return Verdict(name, None, "not run (no real or mocap file)")
    mine, theirs = (
        statistics.median(ours[n] for n in both),
        statistics.median(pack[n] for n in both),
    )
    detail = (
        f"{len(both)} files: gltf-framecull median {mine:.2f} s, gltfpack median {theirs:.2f} s "
        f"({mine / theirs:.2f}×)"
    )
    return Verdict(name, mine <= MEDIAN_FACTOR * theirs, detail)


def _one_run(rows: list[Row], input_name: str) -> Row | None:
    found = by_tool(rows, FRAMECULL_DEFAULT).get(input_name)
    return found if found is not None and found.process is not None else None


def target_large_clip(rows: list[Row], clip: str) -> Verdict:
    """The large synthetic clip in ≤ 5 s and ≤ 1 GB peak memory."""
    name = "(i) the synthetic clip in ≤ 5 s and ≤ 1 GB peak memory"
    row = _one_run(rows, clip)
    if row is None:
        return Verdict(name, None, f"not run ({clip})")
    p = row.process
    ok = row.measured is not None and p.wall <= LARGE_SECONDS and p.peak_mib <= LARGE_PEAK_MIB
    detail = f"{clip}: {p.wall:.2f} s, peak {p.peak_mib:.0f} MiB" + (
        f", {row.failure}" if row.failure else ""
    )
    return Verdict(name, ok, detail)


def target_face(rows: list[Row]) -> Verdict:
    """The face clip (52 morph targets) in ≤ 3 s."""
    name = "(j) the face clip in ≤ 3 s"
    row = _one_run(rows, FACE)
    if row is None:
        return Verdict(name, None, f"not run ({FACE})")
    ok = row.measured is not None and row.process.wall <= FACE_SECONDS
    detail = f"{FACE}: {row.process.wall:.2f} s, peak {row.process.peak_mib:.0f} MiB" + (
        f", {row.failure}" if row.failure else ""
    )
    return Verdict(name, ok, detail)


def bound_targets(rows: list[Row], clip: str) -> list[Verdict]:
    """The verdicts of this module, in order."""
    return [
        target_strict(rows, FRAMECULL_DEFAULT, "(e) default output: strict error ≤ the bound"),
        target_reported(rows),
        target_time_each(rows),
        target_time_median(rows),
        target_large_clip(rows, clip),
        target_face(rows),
    ]
