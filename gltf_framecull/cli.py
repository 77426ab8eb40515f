"""Command line: `gltf-framecull IN OUT [--max-error E | --max-error-rel R | --keep F |
--ta A --td D] [--json]`.

A thin layer over `api.cull`: parse flags, print the summary (or JSON), map bad input to
exit code 2 with one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import NoReturn

from .api import Report, cull
from .io import AssetError

EXIT_OK, EXIT_BAD_INPUT = 0, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _fraction(text: str) -> float:
    value = float(text)
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text} is not in (0, 1]")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not value >= 0.0:
        raise argparse.ArgumentTypeError(f"{text} is not a non-negative number")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="gltf-framecull",
        description="Remove the animation frames of a glTF asset that linear interpolation "
        "rebuilds (Yang, Joo & Oh frame removal) and write a standard glTF file.",
    )
    parser.add_argument("input", type=Path, help="input .glb or .gltf")
    parser.add_argument("output", type=Path, help="output .glb or .gltf (format by extension)")
    parser.add_argument(
        "--max-error",
        type=_non_negative,
        metavar="E",
        help="keep the fewest frames with which no vertex moves more than E (scene units)",
    )
    parser.add_argument(
        "--max-error-rel",
        type=_non_negative,
        metavar="R",
        help="the same bound as a fraction of the model's rest bounding-box diagonal "
        "(the default mode, R = 0.001)",
    )
    parser.add_argument(
        "--keep",
        type=_fraction,
        metavar="F",
        help="the paper's criteria: keep this fraction of each animation's frames",
    )
    parser.add_argument(
        "--ta",
        type=_non_negative,
        metavar="T_A",
        help="remove frames whose sum of joint accelerations is below T_A (scene units)",
    )
    parser.add_argument(
        "--td",
        type=_non_negative,
        metavar="T_D",
        help="then remove frames whose deviation of joint accelerations is below T_D",
    )
    parser.add_argument(
        "--keys",
        choices=("auto", "shared", "per-channel"),
        default="auto",
        help="error-bounded mode: one set of frames for all samplers of an animation "
        "(shared, the paper), each sampler its own keys (per-channel), or whichever writes "
        "fewer bytes (auto, the default)",
    )
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    return parser


def _percent(after: int, before: int) -> str:
    return f"{100.0 * after / before:.0f}%" if before else "-"


def format_summary(report: Report) -> str:
    """The human-readable summary printed after a run."""
    lines = [f"{report.input} -> {report.output}"]
    width = max([9, *(len(a.name) for a in report.animations)])
    lines.append(
        f"  {'animation':<{width}}  {'frames':>13}  {'keys':>15}  {'vertex error':>12}  "
        f"{'joint error':>11}"
    )
    for a in report.animations:
        if a.status == "culled":
            lines.append(
                f"  {a.name:<{width}}  {a.frames_before:>5} -> {a.frames_after:<5}  "
                f"{a.keys_before:>6} -> {a.keys_after:<6}  {a.max_vertex_error:>12.4g}  "
                f"{a.max_joint_error:>11.4g}"
            )
        else:
            lines.append(f"  {a.name:<{width}}  unchanged: {a.note}")
    anim_share = _percent(report.animation_bytes_after, report.animation_bytes_before)
    lines += [
        f"  animation bytes  {report.animation_bytes_before:,} -> "
        f"{report.animation_bytes_after:,} ({anim_share})",
        f"  file bytes       {report.file_bytes_before:,} -> {report.file_bytes_after:,} "
        f"({_percent(report.file_bytes_after, report.file_bytes_before)})",
        f"  vertex error     {report.max_vertex_error:.4g} scene units = "
        f"{report.max_vertex_error_rel:.3%} of the model size {report.model_size:.4g}"
        + (f" (bound {report.error_bound:.4g})" if report.error_bound is not None else ""),
        f"  joint error      {report.max_joint_error:.4g} scene units",
        "  (errors of the written file against the original, at every frame and midpoint)",
        f"  time             {report.seconds:.2f} s",
    ]
    lines += [f"warning: {w}" for w in report.warnings]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    modes = [args.max_error, args.max_error_rel, args.keep, args.ta if args.td is None else args.td]
    if sum(m is not None for m in modes) > 1:
        parser.error("give one mode: --max-error, --max-error-rel, --keep or --ta/--td")
    if args.keys != "auto" and any(m is not None for m in modes[2:]):
        parser.error("--keys applies to the error-bounded mode, not to --keep or --ta/--td")
    if args.output.suffix.lower() not in (".glb", ".gltf"):
        parser.error(f"{args.output}: output must end in .glb or .gltf")
    if not args.output.parent.is_dir():
        parser.error(f"{args.output}: folder {args.output.parent} does not exist")
    try:
        report = cull(
            args.input,
            args.output,
            keep=args.keep,
            ta=args.ta,
            td=args.td,
            max_error=args.max_error,
            max_error_rel=args.max_error_rel,
            keys=args.keys,
        )
    except AssetError as exc:
        print(f"gltf-framecull: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (KeyError, TypeError, IndexError, ValueError) as exc:
        print(
            f"gltf-framecull: error: {args.input}: malformed glTF ({type(exc).__name__}: {exc})",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        print(format_summary(report))
    return EXIT_OK
