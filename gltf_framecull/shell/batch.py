"""Many files at once, on any `concurrent.futures.Executor`.

`cull_many(paths, out_dir, **options)` runs `cull` on every .glb / .gltf of `paths` (files, and
folders searched recursively) and writes each below `out_dir` at its path relative to the
folder given (a file given by itself goes to `out_dir / name`). With `in_place=True` every
file is rewritten in place. Files run in parallel on a `ProcessPoolExecutor` of `jobs`
processes (default: the CPU cores), or on the `executor` given, e.g. a Dask cluster's
(`dask_executor(address)`). The workers must see the same paths (a shared file system for a
cluster). A file that fails is reported in its `FileResult`; the others go on.

`check_many(paths, **options)` writes nothing: a file would change unless it already carries
the record of these settings (gltf/record.py), which is exactly when `cull` in place would
leave it as it is. No file is processed to find out.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..gltf.document import read_asset
from ..gltf.record import why_process
from ..options import Options
from ..pipeline import cull
from ..results import FileResult, FileStatus
from .errors import EXIT_INTERNAL, classify, debug_trace

if TYPE_CHECKING:  # the process pool is imported where a batch runs one
    import multiprocessing.context
    from concurrent.futures import Executor, Future

SUFFIXES = (".glb", ".gltf")
PROCESSED, ALREADY, FAILED = FileStatus.PROCESSED, FileStatus.ALREADY, FileStatus.FAILED
UP_TO_DATE, WOULD_CHANGE = FileStatus.UP_TO_DATE, FileStatus.WOULD_CHANGE


def default_jobs() -> int:
    """The CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _found(path: Path, skip: Path | None) -> Iterator[Path]:
    for file in sorted(path.rglob("*")):
        if file.suffix.lower() not in SUFFIXES or not file.is_file():
            continue  # (a symlink loop or a dangling link is not a file)
        if skip is None or not file.resolve().is_relative_to(skip):
            yield file


def collect(
    paths: Iterable[str | os.PathLike[str]], out_dir: str | os.PathLike[str] | None = None
) -> list[tuple[Path, Path]]:
    """(input, output) pairs: the files given, and every .glb / .gltf below the folders
    given (except below `out_dir`). The output is the input itself when `out_dir` is None.
    Raises ValueError when two inputs would be written to the same output."""
    out = None if out_dir is None else Path(out_dir)
    skip = None if out is None else out.resolve()
    pairs: list[tuple[Path, Path]] = []
    for given in map(Path, paths):
        if given.is_dir():
            found = _found(given, skip)
            pairs += [(f, f if out is None else out / f.relative_to(given)) for f in found]
        else:
            pairs.append((given, given if out is None else out / given.name))
    seen: dict[Path, Path] = {}
    for source, target in pairs:
        key = Path(os.path.abspath(target))
        if key in seen and Path(os.path.abspath(seen[key])) != Path(os.path.abspath(source)):
            raise ValueError(f"{seen[key]} and {source} would both be written to {target}")
        seen[key] = source
    unique = {Path(os.path.abspath(s)): (s, t) for s, t in pairs}
    return list(unique.values())


def _failure(
    source: Path, target: Path, problem: str, started: float, trace: str | None = None
) -> FileResult:
    """A failed file; `trace`: the traceback of an internal error (None: bad input)."""
    seconds = time.perf_counter() - started
    return FileResult(
        str(source), str(target), FAILED, error=problem, seconds=seconds,
        internal=trace is not None, trace=trace or "",
    )  # fmt: skip


def _failed(exc: Exception, source: Path, target: Path | None, started: float) -> FileResult:
    """The FileResult of a file whose run raised `exc` (errors.py says how it reads). A
    bug's traceback is kept as text, made where it happened (a worker process, a Dask
    worker), for `--debug` to print in this one."""
    code, problem = classify(exc, source, target)
    trace = debug_trace(exc) if code == EXIT_INTERNAL else None
    return _failure(source, target or source, problem, started, trace)


def run_one(source: Path, target: Path, options: Options) -> FileResult:
    """`cull(source, target, options)` as a FileResult; never raises for a bad file."""
    started = time.perf_counter()
    if source.suffix.lower() not in SUFFIXES:
        return _failure(source, target, f"{source}: not a .glb or .gltf file", started)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        report = cull(source, target, options)
    except Exception as exc:  # one file's failure must not stop a batch
        return _failed(exc, source, target, started)
    status = ALREADY if report.status == ALREADY else PROCESSED
    return FileResult(
        str(source), str(target), status, report=report.to_dict(), seconds=report.seconds
    )


def check_one(source: Path, settings: dict[str, Any]) -> FileResult:
    """Would `cull` in place change `source`? Reads it, writes nothing."""
    started = time.perf_counter()
    if source.suffix.lower() not in SUFFIXES:
        return _failure(source, source, f"{source}: not a .glb or .gltf file", started)
    try:
        reason = why_process(read_asset(source), settings)
    except Exception as exc:
        return _failed(exc, source, None, started)
    status = WOULD_CHANGE if reason else UP_TO_DATE
    seconds = time.perf_counter() - started
    return FileResult(str(source), str(source), status, reason=reason, seconds=seconds)


def _run(
    executor: Executor,
    pairs: list[tuple[Path, Path]],
    options: Options,
    on_result: Callable[[FileResult], None] | None,
) -> list[FileResult]:
    from concurrent.futures import as_completed  # here: one file needs no process pool

    futures: dict[Future[FileResult], int] = {
        executor.submit(run_one, source, target, options): i
        for i, (source, target) in enumerate(pairs)
    }
    results: list[FileResult | None] = [None] * len(pairs)
    for future in as_completed(futures):
        index = futures[future]
        source, _ = pairs[index]
        try:
            result = future.result()
        except Exception as exc:  # the worker died or the task could not be sent
            result = _failed(exc, source, None, time.perf_counter())
        results[index] = result
        if on_result is not None:
            on_result(result)
    return [r for r in results if r is not None]


def _context() -> multiprocessing.context.BaseContext:
    """Workers forked from a clean server process where there is one: this process may
    run threads (a progress display) that a plain fork would copy mid-flight."""
    import multiprocessing

    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else None)


def cull_many(
    paths: Iterable[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str] | None = None,
    *,
    in_place: bool = False,
    executor: Executor | None = None,
    jobs: int | None = None,
    on_result: Callable[[FileResult], None] | None = None,
    options: Options | None = None,
    **given: Any,
) -> list[FileResult]:
    """`cull` every .glb / .gltf of `paths` into `out_dir` (or in place): one FileResult per
    file, in input order. Options: an `Options` and/or its fields as keyword arguments
    (`preset="mobile"`), checked before any file runs (OptionsError, a ValueError).
    `on_result(result)` is called in this process as each file ends. `executor`: any
    concurrent.futures.Executor (left open); by default a process pool of `jobs`
    processes, or this process alone for one job or one file."""
    if (out_dir is None) == (not in_place):
        raise ValueError("give either out_dir or in_place=True")
    options = Options.make(**given) if options is None else options.replace(**given)
    if options.report is not None:
        raise ValueError("report applies to one file (cull)")
    pairs = collect(paths, None if in_place else out_dir)
    if executor is not None:
        return _run(executor, pairs, options, on_result)
    workers = min(jobs or default_jobs(), len(pairs))
    if workers <= 1:
        results = []
        for source, target in pairs:
            results.append(run_one(source, target, options))
            if on_result is not None:
                on_result(results[-1])
        return results
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=workers, mp_context=_context()) as pool:
        return _run(pool, pairs, options, on_result)


def check_many(
    paths: Iterable[str | os.PathLike[str]],
    *,
    on_result: Callable[[FileResult], None] | None = None,
    options: Options | None = None,
    **given: Any,
) -> list[FileResult]:
    """Which files of `paths` `cull_many(paths, in_place=True, ...)` with these options
    would change ("would change", with the reason) and which it would leave as they are
    ("up to date"). Writes nothing."""
    settings = (Options.make(**given) if options is None else options.replace(**given)).record()
    results = []
    for source, _ in collect(paths):
        results.append(check_one(source, settings))
        if on_result is not None:
            on_result(results[-1])
    return results


@contextmanager
def dask_executor(address: str) -> Iterator[Executor]:
    """A concurrent.futures.Executor on the Dask scheduler at `address` (needs the `dask`
    extra: dask.distributed). Raises RuntimeError without it, OSError when the scheduler
    cannot be reached within Dask's `distributed.comm.timeouts.connect` (30 s unless set,
    e.g. DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=5s)."""
    try:
        from distributed import Client
    except ImportError as exc:
        raise RuntimeError(
            "--dask needs dask.distributed: pip install 'gltf-framecull[dask]'"
        ) from exc
    with Client(address) as client:
        yield client.get_executor(pure=False)
