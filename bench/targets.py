"""The first four targets a run checks: (a) keys at resample's error, (b) the selection
against the DP optimum, (c) time per real file against resample's, (d) the large clip's time
and memory; each a PASS/FAIL verdict with its numbers (`Verdict`; the others:
targets_bound.py, targets_size.py)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from measure import Row, fmt_error
from optimum import Optimality
from peers import FRAMECULL_AT_PEER, FRAMECULL_DEFAULT, RESAMPLE

TARGET_KEYS_SHARE = 0.70  # (a) keys at resample's error, relative to resample's keys
TARGET_DP_EXCESS = 0.10  # (b) shared selection over the DP optimum
TARGET_SECONDS = 10.0  # (d) the large synthetic clip
TARGET_PEAK_MIB = 2048.0  # (d)


@dataclass
class Verdict:
    """One target: PASS/FAIL (None: not evaluated), a summary, a table; `info`: a number
    reported, not a target (labelled INFO)."""

    name: str
    passed: bool | None
    detail: str
    table: list[str] = field(default_factory=list)
    info: bool = False

    @property
    def label(self) -> str:
        if self.info:
            return "INFO"
        return {True: "PASS", False: "FAIL", None: "NOT EVALUATED"}[self.passed]


def by_tool(rows: list[Row], tool: str) -> dict[str, Row]:
    """Input name → the row of `tool` on it."""
    return {r.input: r for r in rows if r.tool == tool}


def target_keys(rows: list[Row]) -> Verdict:
    """(a) at resample's measured error on the same file, ≤ 70% of resample's keys."""
    resample, ours = by_tool(rows, RESAMPLE), by_tool(rows, FRAMECULL_AT_PEER)
    table = [
        "| input | E_rs: resample's max error (% of size) | resample keys "
        "| gltf-framecull --max-error E_rs keys | share | its measured error | ≤ 70% |",
        "|---|--:|--:|--:|--:|--:|---|",
    ]
    shares, total_rs, total_ours = [], 0, 0
    for name, rs in resample.items():
        row = ours.get(name)
        if rs.measured is None or rs.error is None or row is None or row.measured is None:
            table.append(f"| {name} | n/a | | | | | not evaluated |")
            continue
        share = row.measured.keys / rs.measured.keys if rs.measured.keys else math.inf
        shares.append(share)
        total_rs += rs.measured.keys
        total_ours += row.measured.keys
        table.append(
            f"| {name} | {fmt_error(rs.error, rs.original.size)} | {rs.measured.keys} "
            f"| {row.measured.keys} | {100 * share:.1f}% | "
            f"{fmt_error(row.error, row.original.size)} | "
            f"{'yes' if share <= TARGET_KEYS_SHARE else 'no'} |"
        )
    if not shares:
        return Verdict("(a) keys at resample's error ≤ 70% of resample's", None, "no data", table)
    met = sum(s <= TARGET_KEYS_SHARE for s in shares)
    lossless = sum(r.error == 0.0 for r in resample.values())
    detail = (
        f"{met} of {len(shares)} files at ≤ 70% (every file must be); all files together "
        f"{total_ours:,} / {total_rs:,} keys = {100 * total_ours / total_rs:.1f}%; "
        f"best file {100 * min(shares):.1f}%, worst {100 * max(shares):.1f}%; on {lossless} "
        "file(s) resample's error is 0, so both must be lossless there"
    )
    return Verdict(
        "(a) keys at resample's error ≤ 70% of resample's", met == len(shares), detail, table
    )


def target_optimum(found: list[Optimality]) -> Verdict:
    """(b) the shared-frame selection within 10% of the exact optimum."""
    name = "(b) shared-frame selection within 10% of the DP optimum"
    if not found:
        return Verdict(name, None, "no clip of 3..max frames")
    selection, best = sum(f.selection for f in found), sum(f.optimum for f in found)
    excess = selection / best - 1.0
    worst = max(found, key=lambda f: f.selection / f.optimum)
    over = sum(f.selection > (1 + TARGET_DP_EXCESS) * f.optimum for f in found)
    detail = (
        f"{len(found)} animations: {selection:,} kept frames vs optimum {best:,} "
        f"(+{100 * excess:.2f}%); {over} animation(s) individually above +10%, worst "
        f"{worst.file} / {worst.animation}: {worst.selection} vs {worst.optimum} "
        f"(+{100 * (worst.selection / worst.optimum - 1):.1f}%)"
    )
    return Verdict(name, excess <= TARGET_DP_EXCESS, detail)


def target_time(rows: list[Row]) -> Verdict:
    """(c) whole-process time per real fixture no slower than resample."""
    name = "(c) time per real fixture ≤ gltf-transform resample's"
    ours, resample = by_tool(rows, FRAMECULL_DEFAULT), by_tool(rows, RESAMPLE)
    table = [
        "| real input | gltf-framecull s | gltf-transform resample s | ratio |",
        "|---|--:|--:|--:|",
    ]
    ratios = []
    for input_name, row in ours.items():
        rs = resample.get(input_name)
        if row.group != "real" or row.process is None or rs is None or rs.process is None:
            continue
        ratio = row.process.wall / rs.process.wall
        ratios.append((ratio, input_name))
        table.append(
            f"| {input_name} | {row.process.wall:.2f} | {rs.process.wall:.2f} | {ratio:.2f}× |"
        )
    if not ratios:
        return Verdict(name, None, "no real fixture", table)
    slower = [n for r, n in ratios if r > 1.0]
    worst = max(ratios)
    detail = (
        f"{len(ratios) - len(slower)} of {len(ratios)} real files no slower; worst "
        f"{worst[1]} at {worst[0]:.2f}× resample's time"
    )
    return Verdict(name, not slower, detail, table)


def target_large(rows: list[Row], clip: str) -> Verdict:
    """(d) the large synthetic clip (the input named `clip`) in under 10 s and 2 GB peak
    memory."""
    name = "(d) the synthetic clip in < 10 s and < 2 GB peak memory"
    found = [r for r in rows if r.input == clip and r.tool == FRAMECULL_DEFAULT]
    if not found or found[0].process is None:
        return Verdict(name, None, "synthetic clip not run")
    p = found[0].process
    ok = found[0].measured is not None and p.wall < TARGET_SECONDS and p.peak_mib < TARGET_PEAK_MIB
    detail = f"gltf-framecull (default): {p.wall:.2f} s, peak {p.peak_mib:.0f} MiB" + (
        f", {found[0].failure}" if found[0].failure else ""
    )
    return Verdict(name, ok, detail)
