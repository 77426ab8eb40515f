"""Command line: `gltf-framecull IN OUT [--max-error E | --max-error-rel R | --keep F |
--ta A --td D] [--json]`, and for many files `--in-place FILE...`, `--check FILE...` and
`--out-dir DIR PATH...` (console.py prints those). Options also come from a config file
(config.py); flags override it.

A thin layer over `api.cull`: parse flags, print the summary (or JSON), map bad input to
exit code 2 with one line on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any, NoReturn

from ..gltf.document import AssetError
from ..gltf.record import RUN_OPTIONS, cull_options, output_options, output_settings
from ..pipeline import PRESETS, Report, cull
from ..shell import config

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


def _jobs(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text} is not a positive integer")
    return value


USAGE = """
  gltf-framecull IN OUT [options]
  gltf-framecull --in-place FILE... [options]
  gltf-framecull --check FILE... [options]
  gltf-framecull --out-dir DIR PATH... [--jobs N | --dask ADDRESS] [options]"""


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="gltf-framecull",
        usage=USAGE,
        description="Remove the animation frames of a glTF asset that linear interpolation "
        "rebuilds (Yang, Joo & Oh frame removal) and write a standard glTF file.",
        epilog="Options can also be set in .gltf-framecull.toml or in [tool.gltf-framecull] "
        "of pyproject.toml, with the flags' names (max-error-rel = 0.001); flags override them.",
    )
    parser.add_argument(
        "paths",
        nargs="*",
        type=Path,
        metavar="PATH",
        help="IN OUT: input .glb or .gltf and output .glb or .gltf (format by extension); "
        "with --in-place, --check or --out-dir: files, and folders searched recursively",
    )
    many = parser.add_mutually_exclusive_group()
    many.add_argument(
        "--in-place",
        action="store_true",
        help="rewrite every FILE in place (a .gltf keeps its .bin's name); a file already "
        "processed with the same settings is left as it is",
    )
    many.add_argument(
        "--check",
        action="store_true",
        help="write nothing; list the files that --in-place would change and exit 1 if any",
    )
    many.add_argument(
        "--out-dir",
        type=Path,
        metavar="DIR",
        help="write every PATH below DIR, keeping the paths relative to each folder given",
    )
    parser.add_argument(
        "--jobs",
        type=_jobs,
        metavar="N",
        help="with --out-dir / --in-place: files processed at once (default: the CPU cores)",
    )
    parser.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="with --out-dir / --in-place: run on the Dask scheduler at ADDRESS "
        "(tcp://host:8786; needs the dask extra; the workers must see the same paths)",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="process files again from scratch even when they were already processed with "
        "the same settings (the error is then measured against the file as it is)",
    )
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
    parser.add_argument(
        "--decimate",
        type=_fraction,
        metavar="RATIO",
        help="also simplify every triangle primitive to this fraction of its triangles "
        "(skin, texture seams and every vertex attribute kept; any animation mode)",
    )
    parser.add_argument(
        "--decimate-error",
        type=_non_negative,
        metavar="E",
        help="decimate a primitive less where its surface would move more than E times its "
        "bounding-box diagonal, at rest or (skinned) in the most bent animation frames "
        "(alone: decimate as far as that allows)",
    )
    parser.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        help="a set of options: mobile = --max-error-rel 0.002 --decimate 0.5 "
        "--decimate-error 0.02 (options given as flags or in a config file win)",
    )
    parser.add_argument(
        "--report",
        type=Path,
        metavar="FILE.html",
        help="also write a self-contained HTML report: per animation the error over time, "
        "the kept frames, the paper's scores and the worst frame drawn (needs matplotlib: "
        "the report extra)",
    )
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    return parser


def _percent(after: int, before: int) -> str:
    return f"{100.0 * after / before:.0f}%" if before else "-"


def _deviation(report: Report) -> str:
    """What follows the triangle counts when primitives were decimated: how many, and the
    largest surface deviation relative to its primitive's size."""
    done = [p for p in report.primitives if p.status == "decimated"]
    if not done:
        return ""
    worst = max(done, key=lambda p: p.deviation_rel)
    line = (
        f", {len(done)}/{len(report.primitives)} primitives decimated, largest deviation "
        f"{worst.deviation_rel:.2%} of its primitive ({worst.name})"
    )
    posed = [p for p in done if p.posed_deviation_rel is not None]
    if posed:
        bent = max(posed, key=lambda p: p.posed_deviation_rel)
        line += f", {bent.posed_deviation_rel:.2%} posed ({bent.name})"
    return line


def format_summary(report: Report) -> str:
    """The human-readable summary printed after a run."""
    if report.status == "already processed":
        copied = "" if report.input == report.output else f" -> {report.output}"
        return (
            f"{report.input}{copied}: already processed with these settings, left as it is "
            "(--force processes it again)"
        )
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
        f"  triangles        {report.triangles_before:,} -> {report.triangles_after:,} "
        f"({_percent(report.triangles_after, report.triangles_before)})"
        + _deviation(report),
        f"  vertex error     {report.max_vertex_error:.4g} scene units = "
        f"{report.max_vertex_error_rel:.3%} of the model size {report.model_size:.4g}"
        + (f" (bound {report.error_bound:.4g})" if report.error_bound is not None else ""),
        f"  joint error      {report.max_joint_error:.4g} scene units",
        "  (errors of the written file against the original, at every frame and midpoint)",
        f"  time             {report.seconds:.2f} s",
    ]
    lines += [f"warning: {w}" for w in report.warnings]
    return "\n".join(lines)


def _cull_kwargs(args: argparse.Namespace, names: Iterable[str]) -> dict[str, Any]:
    """The values of `cull`'s keyword options among the parsed flags: a flag whose dest is
    the name of a keyword option of `cull` reaches it (and the config and the record)."""
    return {name: getattr(args, name) for name in names if hasattr(args, name)}


# Flags that choose what to run on or how, not what the output is: not config keys.
NOT_CONFIG = RUN_OPTIONS | {"help", "in_place", "check", "out_dir", "jobs", "dask", "json"}


def _parse(parser: argparse.ArgumentParser, argv: list[str] | None) -> argparse.Namespace:
    """The flags over the config file's options (config.py): every flag but NOT_CONFIG, e.g.
    max-error-rel, keys, preset. A bad config file exits 2."""
    args = parser.parse_intermixed_args(argv)
    single = not (args.in_place or args.check or args.out_dir is not None)
    try:
        found = config.config_for(args.paths[:1] if single else args.paths)
        if found.table:
            names = {a.dest for a in parser._actions if a.option_strings} - NOT_CONFIG
            values = config.option_values(found, parser, names)
            args = config.with_config(values, parser, argv)
    except config.ConfigError as exc:
        parser.exit(EXIT_BAD_INPUT, f"gltf-framecull: error: {exc}\n")
    args.config = None if found.path is None else str(found.path)
    return args


def _many(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """--in-place, --check and --out-dir (console.py)."""
    from ..shell import console

    for name in RUN_OPTIONS - {"force"}:
        if getattr(args, name, None) not in (None, False):
            parser.error(f"--{name.replace('_', '-')} applies to one file (IN OUT)")
    options = _cull_kwargs(args, output_options())
    try:
        output_settings(options)
    except ValueError as exc:
        parser.error(str(exc))
    extra = {"config": args.config}
    if args.check:
        return console.run_check(args.paths, options, as_json=args.json, extra=extra)
    if args.out_dir is not None and not args.paths:
        parser.error("--out-dir DIR needs the files or folders to process: PATH...")
    return console.run_batch(
        args.paths,
        args.out_dir,
        {**options, "force": args.force},
        jobs=args.jobs,
        dask=args.dask,
        as_json=args.json,
        extra=extra,
    )


def _apply_preset(args: argparse.Namespace) -> None:
    """Fill the options --preset names that neither a flag nor the config file gave; its
    animation mode only when no mode is given."""
    modes = ("max_error", "max_error_rel", "keep", "ta", "td")
    for name, value in PRESETS.get(args.preset or "", {}).items():
        if name in modes and any(getattr(args, m) is not None for m in modes):
            continue
        if getattr(args, name) is None:
            setattr(args, name, value)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = _parse(parser, argv)
    _apply_preset(args)
    modes = [args.max_error, args.max_error_rel, args.keep, args.ta if args.td is None else args.td]
    if sum(m is not None for m in modes) > 1:
        parser.error("give one mode: --max-error, --max-error-rel, --keep or --ta/--td")
    if args.keys != "auto" and any(m is not None for m in modes[2:]):
        parser.error("--keys applies to the error-bounded mode, not to --keep or --ta/--td")
    if args.in_place or args.check or args.out_dir is not None:
        return _many(parser, args)
    if args.jobs is not None or args.dask is not None:
        parser.error("--jobs and --dask apply to --out-dir and --in-place")
    if len(args.paths) != 2:
        parser.error("give IN OUT, --in-place FILE..., --check FILE... or --out-dir DIR PATH...")
    args.input, args.output = args.paths
    if args.output.suffix.lower() not in (".glb", ".gltf"):
        parser.error(f"{args.output}: output must end in .glb or .gltf")
    if not args.output.parent.is_dir():
        parser.error(f"{args.output}: folder {args.output.parent} does not exist")
    if args.report is not None:
        if not args.report.parent.is_dir():
            parser.error(f"{args.report}: folder {args.report.parent} does not exist")
        try:
            importlib.import_module(f"{__package__}.report")  # matplotlib, before any work
        except ImportError as exc:
            parser.error(f"--report: {exc}")
    try:
        report = cull(args.input, args.output, **_cull_kwargs(args, cull_options()))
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
