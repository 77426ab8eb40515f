"""results.md: the progress lines, the per-input and summary tables (with the strict
column), the checks of the mapping and of the strict error, the method, the DP section."""

from __future__ import annotations

import argparse
import statistics
import sys

from inputs import Original
from measure import (
    STRICT_CLIP_INTERVAL_STEP,
    STRICT_PER_INTERVAL,
    STRICT_TOOLS,
    Row,
    fmt_error,
    pct,
)
from method import METHOD
from optimum import Optimality
from peers import TOOL_ORDER, machine
from targets import Verdict

from gltf_framecull import Options
from gltf_framecull.plan import state as plan_state

GROUPS = ("real", "mocap", "synthetic")


def log_row(row: Row) -> None:
    """One progress line on stderr."""
    timing = f"{row.process.wall:6.2f} s {row.process.peak_mib:7.1f} MiB" if row.process else ""
    what = row.failure or (
        f"keys {row.measured.keys} error {fmt_error(row.error, row.original.size)}"
        if row.measured
        else ""
    )
    if row.measured and row.measured.strict_seconds:
        what += (
            f" strict {fmt_error(row.measured.strict, row.original.size)}"
            f" ({row.measured.strict_seconds:.1f} s)"
        )
    print(f"  {row.tool:<57} {timing}  {what}", file=sys.stderr, flush=True)


def input_table(rows: list[Row]) -> list[str]:
    """The markdown table of one input group."""
    lines = [
        "| input | tool | keys | keys % | anim bytes as stored (%) | file bytes % "
        "| max error (% of size) "
        "| strict error (% of size) | wall s | peak MiB | notes |",
        "|---|---|--:|--:|--:|--:|--:|--:|--:|--:|---|",
    ]
    previous = None
    for row in rows:
        o = row.original
        if o.name != previous:
            lines.append(
                f"| **{o.name}** | original: {len(o.asset.gltf.get('animations', []))} anim., "
                f"{o.frames} frames, size {o.size:.4g} | {o.keys} | 100% | "
                f"{o.animation_bytes:,} B | {o.file_bytes:,} B | | | | | "
                + "; ".join(f"#{i} not measured: {r[:60]}" for i, r in o.skipped.items())
                + " |"
            )
            previous = o.name
        tool = row.tool if row.bound_given is None else f"{row.tool} = {row.bound_given:.3g}"
        timing = f"{row.process.wall:.2f} | {row.process.peak_mib:.0f}" if row.process else "|"
        if row.measured is None:
            lines.append(f"| | {tool} | | | | | failed | | {timing} | {row.failure} |")
            continue
        m = row.measured
        strict, notes = "", list(m.notes)
        if row.reported is not None:
            notes.append(f"reports {fmt_error(row.reported, o.size)}")
        if m.strict_seconds:
            strict = fmt_error(m.strict, o.size) + _strict_mark(o)
            notes.append(f"strict measure {m.strict_seconds:.1f} s")
        lines.append(
            f"| | {tool} | {m.keys} | {pct(m.keys, o.keys)} | "
            f"{m.animation_bytes:,} ({pct(m.animation_bytes, o.animation_bytes)}) | "
            f"{pct(m.file_bytes, o.file_bytes)} | "
            f"{fmt_error(m.error, o.size)} | {strict} | {timing} | {'; '.join(notes)} |"
        )
    return lines


def summary_table(rows: list[Row]) -> list[str]:
    """Per tool over the rows of one group: totals, worst error, median wall time."""
    lines = [
        "| tool | files | keys kept (% of original) | anim bytes as stored (% of original) "
        "| file bytes % "
        "| worst error, % of size (file) | worst error, scene units (file) "
        "| worst strict error, % of size (file) | median wall s | max peak MiB "
        "| failed or error n/a |",
        "|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|---|",
    ]
    for tool in TOOL_ORDER:
        mine = [r for r in rows if r.tool == tool]
        if not mine:
            continue
        done = [r for r in mine if r.measured is not None]
        keys = sum(r.measured.keys for r in done)
        keys_before = sum(r.original.keys for r in done)
        anim = sum(r.measured.animation_bytes for r in done)
        anim_before = sum(r.original.animation_bytes for r in done)
        size = sum(r.measured.file_bytes for r in done)
        size_before = sum(r.original.file_bytes for r in done)
        errors = [r for r in done if r.error is not None]
        worst_rel, worst_abs = "n/a", "n/a"
        if errors:
            r = max(errors, key=lambda r: r.error / r.original.size)
            worst_rel = f"{100 * r.error / r.original.size:.3g}% ({r.input})"
            r = max(errors, key=lambda r: r.error)
            worst_abs = f"{r.error:.3g} ({r.input})"
        walls = [r.process.wall for r in mine if r.process and not r.failure]
        wall = f"{statistics.median(walls):.2f}" if walls else "-"
        peak = max((r.process.peak_mib for r in mine if r.process), default=0.0)
        missing = [r.input for r in mine if r.measured is None]
        missing += [f"{r.input} (error n/a)" for r in done if r.error is None]
        missing += [
            f"{r.input} (strict n/a)"
            for r in done
            if r.measured.strict_seconds and r.measured.strict is None
        ]
        lines.append(
            f"| {tool} | {len(mine)} | {keys:,} / {keys_before:,} ({pct(keys, keys_before)}) "
            f"| {anim:,} ({pct(anim, anim_before)}) | {pct(size, size_before)} | {worst_rel} "
            f"| {worst_abs} | {worst_strict(done)} | {wall} | {peak:.0f} "
            f"| {', '.join(missing) or '-'} |"
        )
    return lines


def _strict_mark(original: Original) -> str:
    """The footnote mark of a strict error measured on a subsample of the intervals."""
    return " ¹" if original.strict_step > 1 else ""


def worst_strict(rows: list[Row]) -> str:
    """The largest strict error over `rows` as % of its file's model size, and the file
    ('-' when none was measured)."""
    strict = [r for r in rows if r.measured and r.measured.strict is not None]
    if not strict:
        return "-"
    r = max(strict, key=lambda r: r.measured.strict / r.original.size)
    return f"{100 * r.measured.strict / r.original.size:.3g}%{_strict_mark(r.original)} ({r.input})"


def optimality_lines(found: list[Optimality], max_frames: int) -> list[str]:
    """The DP section: per file, then every animation."""
    lines = [
        f"Every measured animation of 3 to {max_frames} frames. The selection is gltf-framecull's"
        " shared-frame selection in the default bound (`plan.planner.plan_animation` with keys="
        '"shared": `select_within_bound` against bound × SELECTION_MARGIN = 0.001 × size × '
        f"{plan_state.SELECTION_MARGIN}), counted as the frames it keeps, before the written "
        "file is "
        "re-measured (the re-measurement may restore frames that float32 storage pushes over "
        "the bound) and not `frames_after`, which counts every distinct written key time, "
        "including the own keys of samplers written losslessly. The optimum is the shortest "
        "path over frame pairs (i, j), feasible when `AnimationEvaluator.interval_error(i, j)` "
        "≤ the same bound × margin, with the same evaluator (same dense samplers).",
        "",
        "| input | animations | frames | selection | optimum | selection / optimum | DP s |",
        "|---|--:|--:|--:|--:|--:|--:|",
    ]
    files: dict[str, list[Optimality]] = {}
    for f in found:
        files.setdefault(f.file, []).append(f)
    for name, group in files.items():
        sel, best = sum(f.selection for f in group), sum(f.optimum for f in group)
        lines.append(
            f"| {name} | {len(group)} | {sum(f.frames for f in group)} | {sel} | {best} "
            f"| {100 * sel / best:.1f}% | {sum(f.seconds for f in group):.1f} |"
        )
    if found:
        sel, best = sum(f.selection for f in found), sum(f.optimum for f in found)
        lines.append(
            f"| **all** | {len(found)} | {sum(f.frames for f in found)} | {sel} | {best} "
            f"| {100 * sel / best:.1f}% | {sum(f.seconds for f in found):.1f} |"
        )
    lines += ["", "<details><summary>every animation</summary>", ""]
    lines += ["| input | animation | frames | selection | optimum |", "|---|---|--:|--:|--:|"]
    lines += [
        f"| {f.file} | {f.animation} | {f.frames} | {f.selection} | {f.optimum} |" for f in found
    ]
    lines += ["", "</details>"]
    return lines


def mapping_check(rows: list[Row]) -> str:
    """How far the peers' mapped measurement is from vertex_error on gltf-framecull's default
    and --compress meshopt outputs."""
    pairs = [
        (abs(r.measured.mapped - r.measured.error), r)
        for r in rows
        if r.tool in STRICT_TOOLS and r.measured and r.measured.mapped is not None
    ]
    if not pairs:
        return "Mapping check: not run."
    worst, row = max(pairs, key=lambda p: p[0] / p[1].original.size)
    return (
        f"Mapping check: on {len(pairs)} outputs of "
        f"{' and '.join(f'`{t}`' for t in STRICT_TOOLS)} (meshopt-compressed and quantized "
        "ones among them), the mapped "
        f"measurement differs from `metrics.vertex_error` by at most {worst:.3g} scene units "
        f"({100 * worst / row.original.size:.2g}% of the size of {row.input}, {row.tool})."
    )


def strict_check(rows: list[Row], tool: str) -> str:
    """The strict error of `tool`'s output (at the default bound) against its bound and
    against the error the bench's own measure found, and what the strict measure cost."""
    done = [r for r in rows if r.tool == tool and r.measured and r.measured.strict is not None]
    if not done:
        return f"Strict check of `{tool}`: not run."
    bound = Options.make()
    over = [r.input for r in done if r.measured.strict > bound.bound(r.original.size)]
    ratios = [
        (r.measured.strict / r.measured.error, r.input)
        for r in done
        if r.measured.error and r.measured.strict
    ]
    seconds = sorted((r.measured.strict_seconds, r.input) for r in done)
    subsampled = [r.input for r in done if r.original.strict_step > 1]
    text = (
        f"Strict check: `{tool}`'s output of {len(done)} files re-measured by "
        f"`tests/reference.py`'s `vertex_error` (every vertex, {STRICT_PER_INTERVAL} times per "
        f"frame interval); {len(done) - len(over)} within the bound (0.1% of the size)"
        + (f", over it: {', '.join(over)}" if over else "")
        + "."
    )
    if ratios:
        high, low = max(ratios), min(ratios)
        text += (
            f" Strict / the max error above: from {low[0]:.3f} ({low[1]}) to {high[0]:.3f} "
            f"({high[1]})."
        )
    text += (
        f" The strict measure took {sum(s for s, _ in seconds):.1f} s in all, the longest "
        f"{seconds[-1][0]:.1f} s ({seconds[-1][1]})."
    )
    if subsampled:
        text += (
            f" ¹ {', '.join(subsampled)}: every {STRICT_CLIP_INTERVAL_STEP}th frame interval "
            "only (8 times in each, and the last frame)."
        )
    return text


def report(
    rows: list[Row],
    found: list[Optimality],
    verdicts: list[Verdict],
    notes: list[str],
    args: argparse.Namespace,
    seconds: float,
) -> str:
    """The whole of results.md."""
    lines = [
        "# Benchmark: gltf-framecull vs glTF Transform (resample, quantize, meshopt) vs gltfpack",
        "",
        f"Written by `make bench` (`bench/run.py`); this run took {seconds:.0f} s. Every "
        "measurement below comes from that run.",
        "",
        *machine(),
        "",
        *[f"- {n}" for n in notes],
        "",
        "## Targets",
        "",
        *[f"- **{v.label}** {v.name}: {v.detail}" for v in verdicts],
        "",
        "## Summary",
        "",
        "Totals over the files of each group (keys, bytes: sums; % of the same files' sums "
        "before; animation bytes as stored, see the method). E_rs: per file, gltf-transform "
        "resample's measured max error on that file; E_cc: gltfpack -cc's, as a fraction of "
        "the model size.",
    ]
    for group in GROUPS:
        mine = [r for r in rows if r.group == group]
        if mine:
            lines += ["", f"### {group}", "", *summary_table(mine)]
    lines += ["", mapping_check(rows)]
    for tool in STRICT_TOOLS:
        lines += ["", strict_check(rows, tool)]
    lines += ["", "## Method", "", METHOD.rstrip()]
    for group in GROUPS:
        mine = [r for r in rows if r.group == group]
        if mine:
            lines += ["", f"## Per input: {group}", "", *input_table(mine)]
    for verdict in verdicts:
        if verdict.table:
            lines += ["", f"## Target {verdict.name}", "", *verdict.table]
    if not args.no_dp:
        lines += ["", "## Shared-frame selection vs the exact optimum", ""]
        lines += optimality_lines(found, args.dp_max_frames)
    return "\n".join(lines) + "\n"
