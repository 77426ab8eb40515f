"""Command line: `gltf-framecull IN OUT [--keep F | --ta A --td D] [--json]`.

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
        "--keep",
        type=_fraction,
        metavar="F",
        help="fraction of each animation's frames to keep (default 0.7 without --ta/--td)",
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
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    return parser


def _percent(after: int, before: int) -> str:
    return f"{100.0 * after / before:.0f}%" if before else "-"


def format_summary(report: Report) -> str:
    """The human-readable summary printed after a run."""
    lines = [f"{report.input} -> {report.output}"]
    width = max([9, *(len(a.name) for a in report.animations)])
    lines.append(f"  {'animation':<{width}}  {'frames':>13}  {'keys':>15}  {'max joint error':>15}")
    for a in report.animations:
        if a.status == "culled":
            lines.append(
                f"  {a.name:<{width}}  {a.frames_before:>5} -> {a.frames_after:<5}  "
                f"{a.keys_before:>6} -> {a.keys_after:<6}  {a.max_joint_error:>15.6g}"
            )
        else:
            lines.append(f"  {a.name:<{width}}  unchanged: {a.note}")
    anim_share = _percent(report.animation_bytes_after, report.animation_bytes_before)
    lines += [
        f"  animation bytes  {report.animation_bytes_before:,} -> "
        f"{report.animation_bytes_after:,} ({anim_share})",
        f"  file bytes       {report.file_bytes_before:,} -> {report.file_bytes_after:,} "
        f"({_percent(report.file_bytes_after, report.file_bytes_before)})",
        f"  max joint error  {report.max_joint_error:.6g} scene units "
        "(written file vs original, at every frame and midpoint)",
        f"  time             {report.seconds:.2f} s",
    ]
    lines += [f"warning: {w}" for w in report.warnings]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.keep is not None and (args.ta is not None or args.td is not None):
        parser.error("--keep cannot be combined with --ta/--td")
    if args.output.suffix.lower() not in (".glb", ".gltf"):
        parser.error(f"{args.output}: output must end in .glb or .gltf")
    if not args.output.parent.is_dir():
        parser.error(f"{args.output}: folder {args.output.parent} does not exist")
    try:
        report = cull(args.input, args.output, keep=args.keep, ta=args.ta, td=args.td)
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
