"""What the command line prints for many files (`--out-dir`, `--in-place`, `--check`).

On a terminal: a progress bar (rich) on stderr and a summary table at the end. Otherwise one
plain line per file on stdout, then the summary as plain text. `--json` prints one object
instead: `{"files": [...], "failed": n, ...}`. Every failure is also one line on stderr.
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..options import Options
from ..results import FileResult
from . import batch
from .batch import ALREADY, FAILED, PROCESSED, WOULD_CHANGE
from .errors import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_OK, EXIT_WOULD_CHANGE, error_line

if TYPE_CHECKING:
    from concurrent.futures import Executor


def _percent(after: int, before: int) -> str:
    return f"{100.0 * after / before:.0f}%" if before else "-"


def _error(result: FileResult) -> str:
    report = result.report or {}
    if result.status != PROCESSED or not report.get("model_size"):
        return "-"
    return f"{report['max_vertex_error_rel']:.3%}"


def _keys(report: dict[str, Any]) -> tuple[int, int]:
    animations = report.get("animations", [])
    return sum(a["keys_before"] for a in animations), sum(a["keys_after"] for a in animations)


def file_line(result: FileResult) -> str:
    """One plain line for a finished file."""
    if result.status == FAILED:
        return f"failed        {result.error}"
    if result.status == WOULD_CHANGE:
        return f"would change  {result.input}: {result.reason}"
    if result.status == ALREADY:
        return f"unchanged     {result.input} (already processed with these settings)"
    if result.report is None:
        return f"{result.status:<13} {result.input}"
    r = result.report
    before, after = _keys(r)
    target = "" if result.output == result.input else f" -> {result.output}"
    return (
        f"processed     {result.input}{target}: keys {before:,} -> {after:,}, animation bytes "
        f"{r['animation_bytes_before']:,} -> {r['animation_bytes_after']:,} "
        f"({_percent(r['animation_bytes_after'], r['animation_bytes_before'])}), "
        f"error {_error(result)} of the model size, {result.seconds:.2f} s"
    )


def _totals(results: list[FileResult]) -> dict[str, Any]:
    reports = [r.report for r in results if r.report is not None]
    counts = {
        status.replace(" ", "_"): sum(r.status == status for r in results)
        for status in (PROCESSED, ALREADY, FAILED)
    }
    return {
        **counts,
        "file_bytes_before": sum(r["file_bytes_before"] for r in reports),
        "file_bytes_after": sum(r["file_bytes_after"] for r in reports),
        "animation_bytes_before": sum(r["animation_bytes_before"] for r in reports),
        "animation_bytes_after": sum(r["animation_bytes_after"] for r in reports),
        "max_vertex_error_rel": max(
            (r["max_vertex_error_rel"] for r in reports if r.get("model_size")), default=0.0
        ),
    }


def _rows(results: list[FileResult]) -> list[list[str]]:
    rows = []
    for result in results:
        r = result.report
        if r is None:
            problem = result.error.removeprefix(f"{result.input}: ") or result.reason
            rows.append([result.input, result.status, problem, "", "", "", f"{result.seconds:.2f}"])
            continue
        before, after = _keys(r)
        anim_before, anim_after = r["animation_bytes_before"], r["animation_bytes_after"]
        file_before, file_after = r["file_bytes_before"], r["file_bytes_after"]
        rows.append(
            [
                result.input,
                result.status,
                f"{before:,} -> {after:,}",
                f"{anim_after:,} ({_percent(anim_after, anim_before)})",
                f"{file_after:,} ({_percent(file_after, file_before)})",
                _error(result),
                f"{result.seconds:.2f}",
            ]
        )
    return rows


HEADERS = ["file", "status", "keys", "animation bytes", "file bytes", "error", "seconds"]


def summary_text(results: list[FileResult], seconds: float) -> str:
    """The summary table as plain text."""
    rows = [HEADERS, *_rows(results)]
    widths = [max(len(row[i]) for row in rows) for i in range(len(HEADERS))]
    lines = [
        "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
        for row in rows
    ]
    return "\n".join([*lines, _total_line(results, seconds)])


def _total_line(results: list[FileResult], seconds: float) -> str:
    t = _totals(results)
    files = f"{len(results)} file{'' if len(results) == 1 else 's'}"
    return (
        f"{files}: {t['processed']} processed, {t['already_processed']} already "
        f"processed, {t['failed']} failed; animation bytes {t['animation_bytes_before']:,} -> "
        f"{t['animation_bytes_after']:,} "
        f"({_percent(t['animation_bytes_after'], t['animation_bytes_before'])}), file bytes "
        f"{t['file_bytes_before']:,} -> {t['file_bytes_after']:,} "
        f"({_percent(t['file_bytes_after'], t['file_bytes_before'])}); largest error "
        f"{t['max_vertex_error_rel']:.3%} of the model size; {seconds:.1f} s"
    )


def _print_table(results: list[FileResult], seconds: float) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title="gltf-framecull", title_justify="left")
    for header in HEADERS:
        if header == "file":
            table.add_column(header, overflow="fold")
        else:
            table.add_column(
                header, justify="right" if header != "status" else "left", no_wrap=True
            )
    styles = {FAILED: "red", ALREADY: "dim", PROCESSED: ""}
    for result, row in zip(results, _rows(results), strict=True):
        if result.status == FAILED:
            row = [row[0], row[1], "", "", "", "", row[-1]]  # the error is printed below
        table.add_row(*row, style=styles.get(result.status, ""))
    console = Console(highlight=False)
    console.print(table)
    for result in results:
        if result.status == FAILED:
            console.print(f"failed: {result.error}", style="red", markup=False)
    console.print(_total_line(results, seconds))


def failure_text(result: FileResult, debug: bool) -> str:
    """What stderr gets for a failed file: its one line, and with `debug` the traceback
    of an internal error (made where it happened, maybe in a worker process)."""
    text = error_line(result.error)
    return f"{text}\n{result.trace.rstrip()}" if debug and result.trace else text


@contextlib.contextmanager
def _progress(
    total: int, plain: bool, debug: bool = False
) -> Iterator[Callable[[FileResult], None]]:
    """on_result for each finished file: a progress bar on a terminal (stderr), else one
    plain line per file on stdout (none when `plain` is False). A failure is printed on
    stderr as it comes (`failure_text`)."""
    if not sys.stderr.isatty():

        def line(result: FileResult) -> None:
            if result.status == FAILED:
                print(failure_text(result, debug), file=sys.stderr, flush=True)
            if plain:
                print(file_line(result), flush=True)

        yield line
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn("gltf-framecull"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        TextColumn("{task.fields[last]}"),
    )
    with Progress(*columns, console=Console(stderr=True)) as progress:
        task = progress.add_task("files", total=total, last="")

        def advance(result: FileResult) -> None:
            if result.status == FAILED:
                message = failure_text(result, debug)
                progress.console.print(message, markup=False, highlight=False)
            progress.update(task, advance=1, last=Path(result.input).name)

        yield advance


def _finish(results: list[FileResult], seconds: float, as_json: bool, extra: dict) -> int:
    failed = sum(r.status == FAILED for r in results)
    if as_json:
        body = {"files": [r.to_dict() for r in results], **_totals(results), **extra}
        print(json.dumps({**body, "seconds": seconds}, indent=2))
    elif sys.stdout.isatty():
        _print_table(results, seconds)
    else:
        print(summary_text(results, seconds))
    return _failure_code(results) if failed else EXIT_OK


def _failure_code(results: list[FileResult]) -> int:
    """3 when some file failed by a bug of the tool, else 2 (bad input)."""
    return EXIT_INTERNAL if any(r.internal for r in results) else EXIT_BAD_INPUT


def run_batch(
    paths: list[Path],
    out_dir: Path | None,
    options: Options,
    *,
    jobs: int | None = None,
    dask: str | None = None,
    as_json: bool = False,
    extra: dict[str, Any] | None = None,
    debug: bool = False,
) -> int:
    """`--out-dir DIR PATH...` or `--in-place FILE...` (out_dir None): the exit code.
    debug: print the traceback of an internal error after its line."""
    started = time.perf_counter()
    try:
        total = len(batch.collect(paths, out_dir))
    except ValueError as exc:
        print(f"gltf-framecull: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    extra = {**(extra or {}), "jobs": jobs or batch.default_jobs(), "dask": dask}
    with contextlib.ExitStack() as stack:
        executor: Executor | None = None
        if dask is not None:
            try:
                executor = stack.enter_context(batch.dask_executor(dask))
            except (OSError, RuntimeError, ValueError) as exc:
                print(f"gltf-framecull: error: --dask {dask}: {exc}", file=sys.stderr)
                return EXIT_BAD_INPUT
        on_result = stack.enter_context(_progress(total, plain=not as_json, debug=debug))
        results = batch.cull_many(
            paths,
            out_dir,
            in_place=out_dir is None,
            executor=executor,
            jobs=jobs,
            on_result=on_result,
            options=options,
        )
    return _finish(results, time.perf_counter() - started, as_json, extra)


def run_check(
    paths: list[Path],
    options: Options,
    *,
    as_json: bool = False,
    extra: dict | None = None,
    debug: bool = False,
) -> int:
    """`--check FILE...`: lists the files that would change; writes nothing. Exit 1 when
    some would change, 2 when some cannot be read, 3 when one failed by a bug, else 0."""
    started = time.perf_counter()
    results = batch.check_many(paths, options=options)
    changing = [r for r in results if r.status == WOULD_CHANGE]
    failed = [r for r in results if r.status == FAILED]
    if as_json:
        body = {
            "files": [r.to_dict() for r in results],
            "would_change": len(changing),
            "up_to_date": len(results) - len(changing) - len(failed),
            "failed": len(failed),
            **(extra or {}),
            "seconds": time.perf_counter() - started,
        }
        print(json.dumps(body, indent=2))
    else:
        for result in changing:
            print(file_line(result))
        if changing:
            print(
                f"{len(changing)} of {len(results)} files would change: run gltf-framecull "
                "--in-place on them"
            )
        elif not failed:
            print(f"{len(results)} files up to date")
    for result in failed:
        print(failure_text(result, debug), file=sys.stderr)
    if failed:
        return _failure_code(failed)
    return EXIT_WOULD_CHANGE if changing else EXIT_OK
