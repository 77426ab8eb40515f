"""Command line: `gltf-framecull IN OUT [--max-error E | --max-error-rel R | --keep F |
--ta A --td D] [--json]`, and for many files `--in-place FILE...`, `--check FILE...` and
`--out-dir DIR PATH...` (console.py prints those). Options also come from a config file
(config.py); flags override it.

A thin layer over `pipeline.cull`: flags made from `Options` (options.py), the summary (or
JSON) printed, bad input mapped to exit code 2 with one line on stderr (errors.py).
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path
from typing import Any, NoReturn

from ..machine import small_pages
from ..options import SPECS, Options, OptionsError, Role, check, layered, parse_text
from ..pipeline import cull
from ..results import Report, RunStatus
from . import config
from .errors import (
    EXIT_BAD_INPUT,
    EXIT_INTERNAL,
    EXIT_OK,
    classify,
    debug_trace,
    error_line,
    internal_error,
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def flag(name: str) -> str:
    """The command-line flag of option `name`: max_error_rel → --max-error-rel."""
    return "--" + name.replace("_", "-")


def _flag_type(name: str) -> Any:
    """argparse's type for option `name`: its text parsed and checked (options.check)."""

    def convert(text: str) -> Any:
        try:
            return check(name, parse_text(name, text), spell=flag)
        except OptionsError as exc:
            raise argparse.ArgumentTypeError(f"{text} {exc.problem}") from exc
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{text} is not a number") from exc

    return convert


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


def _add_option_flags(parser: argparse.ArgumentParser) -> None:
    """One flag per field of `Options`, from its spec (every default None: not given)."""
    for name, spec in SPECS.items():
        if spec.kind == "switch":
            parser.add_argument(flag(name), action="store_true", default=None, help=spec.help)
        elif spec.kind == "choice":
            parser.add_argument(flag(name), choices=spec.choices, help=spec.help)
        else:
            kind = Path if spec.kind == "path" else _flag_type(name)
            parser.add_argument(flag(name), type=kind, metavar=spec.metavar, help=spec.help)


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
    _add_option_flags(parser)
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument(
        "--debug",
        action="store_true",
        help="after the one line of an internal error (exit 3), print its traceback",
    )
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
    if report.status == RunStatus.ALREADY:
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


def _options(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Options:
    """The options of this run: the config file's (config.py) under the flags', checked
    (options.layered, Options.make); a bad config file or combination exits 2."""
    single = not (args.in_place or args.check or args.out_dir is not None)
    try:
        found = config.config_for(args.paths[:1] if single else args.paths)
        from_file = config.option_values(found)
    except config.ConfigError as exc:
        parser.exit(EXIT_BAD_INPUT, f"gltf-framecull: error: {exc}\n")
    args.config = None if found.path is None else str(found.path)
    from_flags = {name: getattr(args, name) for name in SPECS}
    try:
        return Options.make(flag, **layered(from_file, from_flags))
    except OptionsError as exc:
        parser.error(str(exc))


def _many(parser: argparse.ArgumentParser, args: argparse.Namespace, options: Options) -> int:
    """--in-place, --check and --out-dir (console.py)."""
    from . import console  # rich, for the progress display: loaded only for many files

    for name, spec in SPECS.items():
        if spec.role is Role.RUN and name not in MANY and getattr(args, name) is not None:
            parser.error(f"{flag(name)} applies to one file (IN OUT)")
    extra = {"config": args.config}
    if args.check:
        return console.run_check(
            args.paths, options, as_json=args.json, extra=extra, debug=args.debug
        )
    if args.out_dir is not None and not args.paths:
        parser.error("--out-dir DIR needs the files or folders to process: PATH...")
    return console.run_batch(
        args.paths,
        args.out_dir,
        options,
        jobs=args.jobs,
        dask=args.dask,
        as_json=args.json,
        extra=extra,
        debug=args.debug,
    )


MANY = ("force", "keep_invalid")  # run options that apply to many files too


def _check_single(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """IN OUT: two paths, an output that can be written, the report's folder and matplotlib."""
    if args.jobs is not None or args.dask is not None:
        parser.error("--jobs and --dask apply to --out-dir and --in-place")
    if len(args.paths) != 2:
        parser.error("give IN OUT, --in-place FILE..., --check FILE... or --out-dir DIR PATH...")
    args.input, args.output = args.paths
    if args.output.suffix.lower() not in (".glb", ".gltf"):
        parser.error(f"{args.output}: output must end in .glb or .gltf")
    if not args.output.parent.is_dir():
        parser.error(f"{args.output}: folder {args.output.parent} does not exist")
    if args.output.is_dir():
        parser.error(f"{args.output}: is a folder, not a file to write")
    if args.report is not None:
        if not args.report.parent.is_dir():
            parser.error(f"{args.report}: folder {args.report.parent} does not exist")
        try:
            importlib.import_module("gltf_framecull.report")  # matplotlib, before any work
        except ImportError as exc:
            parser.error(f"--report: {exc}")


def _single(args: argparse.Namespace, options: Options) -> int:
    """IN OUT: one `cull`, its summary printed; every failure one line (errors.py)."""
    try:
        report = cull(args.input, args.output, options)
    except Exception as exc:
        code, problem = classify(exc, args.input, args.output)
        print(error_line(problem), file=sys.stderr)
        if args.debug and code != EXIT_BAD_INPUT:
            print(debug_trace(exc), file=sys.stderr, end="")
        return code
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        print(format_summary(report))
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    small_pages()
    parser = build_parser()
    args = parser.parse_intermixed_args(argv)
    options = _options(parser, args)
    try:
        if args.in_place or args.check or args.out_dir is not None:
            return _many(parser, args, options)
        _check_single(parser, args)
        return _single(args, options)
    except Exception as exc:  # a bug outside any one file's run (each file has its own)
        print(error_line(internal_error(exc, None)), file=sys.stderr)
        if args.debug:
            print(debug_trace(exc), file=sys.stderr, end="")
        return EXIT_INTERNAL
