"""The targets on size, animation bytes as stored: the default output's totals against
gltfpack's default output (real assets, mocap clips); `--compress meshopt` at a tenth of
gltfpack -cc's error against gltfpack -cc on every real and mocap file; the compressed
bytes at the default bound, and KHR_meshopt_compression on both sides at E_cc/10 (reported,
not targets); the strict error of the compressed output. Each a `Verdict` with its numbers
("not run" when the rows it needs are missing)."""

from __future__ import annotations

from measure import Row
from peers import (
    FRAMECULL_COMPRESS,
    FRAMECULL_COMPRESS_AT_CC,
    FRAMECULL_DEFAULT,
    FRAMECULL_KHR_AT_CC,
    GLTFPACK_CC,
    GLTFPACK_CC_KHR,
    GLTFPACK_DEFAULT,
)
from targets import Verdict, by_tool
from targets_bound import MEASURED_GROUPS, target_strict

TOTAL_SHARE = {"real": 0.6, "mocap": 2.0}  # default anim bytes / gltfpack default's, totals


def _share(value: float | None, size: float) -> str:
    return "n/a" if value is None else f"{100 * value / size:.3g}%"


def _pairs(rows: list[Row], ours: str, theirs: str, group: str) -> list[tuple[Row, Row]]:
    """(our row, their row) of the files of `group` on which both were measured."""
    mine, other = by_tool(rows, ours), by_tool(rows, theirs)
    return [
        (r, other[n])
        for n, r in mine.items()
        if r.group == group and r.measured and n in other and other[n].measured
    ]


def target_total(rows: list[Row], group: str, letter: str) -> Verdict:
    """Default output, total animation bytes of `group` ≤ TOTAL_SHARE × gltfpack's default."""
    share = TOTAL_SHARE[group]
    name = f"({letter}) default output, {group} totals: anim bytes ≤ {share:g}× gltfpack's"
    pairs = _pairs(rows, FRAMECULL_DEFAULT, GLTFPACK_DEFAULT, group)
    if not pairs:
        return Verdict(name, None, f"not run (no {group} file)")
    ours = sum(a.measured.animation_bytes for a, _ in pairs)
    theirs = sum(b.measured.animation_bytes for _, b in pairs)
    before = sum(a.original.animation_bytes for a, _ in pairs)
    detail = (
        f"{len(pairs)} files: {ours:,} B against gltfpack's {theirs:,} B "
        f"({ours / theirs:.2f}×; the inputs' {before:,} B)"
    )
    return Verdict(name, ours <= share * theirs, detail)


def target_compressed(rows: list[Row]) -> Verdict:
    """`--compress meshopt --max-error-rel E_cc/10`: anim bytes ≤ gltfpack -cc's on every real
    and mocap file."""
    name = (
        "(m) --compress meshopt at E_cc/10: anim bytes ≤ gltfpack -cc's on every real and "
        "mocap file"
    )
    return _against_cc(rows, FRAMECULL_COMPRESS_AT_CC, GLTFPACK_CC, name)


def khr_against_cc(rows: list[Row]) -> Verdict:
    """The same pairs with KHR_meshopt_compression on both sides (`--compress meshopt-khr`,
    `gltfpack -cc -ce khr`), at the same E_cc/10: reported, not a target."""
    name = "(p) --compress meshopt-khr at E_cc/10 against gltfpack -cc -ce khr: anim bytes"
    return _against_cc(rows, FRAMECULL_KHR_AT_CC, GLTFPACK_CC_KHR, name, info=True)


def _against_cc(
    rows: list[Row], ours_tool: str, cc_tool: str, name: str, info: bool = False
) -> Verdict:
    """`ours_tool`'s anim bytes against `cc_tool`'s on every real and mocap file, with a
    table; E_cc is always gltfpack -cc's error (the bound both of our rows were given)."""
    table = [
        f"| input | E_cc: gltfpack -cc's error (% of size) | {cc_tool} anim bytes "
        f"| {ours_tool} anim bytes | ratio | its error (% of size) | ≤ {cc_tool}'s |",
        "|---|--:|--:|--:|--:|--:|---|",
    ]
    errors = by_tool(rows, GLTFPACK_CC)
    theirs = {n: r for n, r in by_tool(rows, cc_tool).items() if r.group in MEASURED_GROUPS}
    ours = by_tool(rows, ours_tool)
    if not theirs:
        return Verdict(name, None, "not run (no real or mocap file)", table, info)
    failed, missing, count = [], [], 0
    for input_name, cc in theirs.items():
        row, error = ours.get(input_name), errors.get(input_name)
        known = error is not None and error.error is not None
        if cc.measured is None or not known or row is None or row.measured is None:
            missing.append(input_name)
            table.append(f"| {input_name} | n/a | | | | | not evaluated |")
            continue
        count += 1
        mine, other = row.measured.animation_bytes, cc.measured.animation_bytes
        ok = mine <= other
        if not ok:
            failed.append(f"{input_name} ({mine:,} > {other:,} B)")
        table.append(
            f"| {input_name} | {_share(error.error, cc.original.size)} | {other:,} | {mine:,} | "
            f"{mine / other:.2f}× | {_share(row.error, cc.original.size)} | "
            f"{'yes' if ok else 'no'} |"
        )
    if not count:
        detail = f"not run (no pair measured: {', '.join(missing)})"
        return Verdict(name, None, detail, table, info)
    detail = (
        f"{count - len(failed)} of {count} files"
        + (f"; larger: {', '.join(failed)}" if failed else "")
        + (f"; not evaluated: {', '.join(missing)}" if missing else "")
    )
    return Verdict(name, None if info else not failed and not missing, detail, table, info)


def compressed_at_default(rows: list[Row]) -> Verdict:
    """`--compress meshopt` at the default bound: anim bytes totals per group, against the
    default output and gltfpack -cc (reported, not a target)."""
    name = "(n) --compress meshopt at the default bound: anim bytes"
    parts = []
    for group in (*MEASURED_GROUPS, "synthetic"):
        pairs = _pairs(rows, FRAMECULL_COMPRESS, FRAMECULL_DEFAULT, group)
        if not pairs:
            continue
        compressed = sum(a.measured.animation_bytes for a, _ in pairs)
        plain = sum(b.measured.animation_bytes for _, b in pairs)
        text = f"{group} ({len(pairs)} files) {compressed:,} B, "
        text += f"{compressed / plain:.2f}× the default output's"
        cc = _pairs(rows, FRAMECULL_COMPRESS, GLTFPACK_CC, group)
        if len(cc) == len(pairs):
            theirs = sum(b.measured.animation_bytes for _, b in cc)
            text += f", {compressed / theirs:.2f}× gltfpack -cc's {theirs:,} B"
        parts.append(text)
    if not parts:
        return Verdict(name, None, "not run", info=True)
    return Verdict(name, None, "; ".join(parts), info=True)


def size_targets(rows: list[Row]) -> list[Verdict]:
    """The verdicts of this module, in order."""
    return [
        target_total(rows, "real", "k"),
        target_total(rows, "mocap", "l"),
        target_compressed(rows),
        khr_against_cc(rows),
        compressed_at_default(rows),
        target_strict(
            rows, FRAMECULL_COMPRESS, "(o) --compress meshopt output: strict error ≤ the bound"
        ),
    ]
