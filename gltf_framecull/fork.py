"""Independent tasks spread over the machine's cores with forked copies of this process:
the animations of a file (each one's plan, each one's final measure) and the slices of
evaluation rows of one long animation (its measures at every row) with `spread`; work
that this process will want later begun in a copy now with `ahead` (a long animation's
per-channel search, while its shared frames are selected). Also the command line's two
settings of how this process's memory pages are handed out (`small_pages`,
`reuse_freed_memory`), since forks make every first write to a page cost a copy, and the
one thread of BLAS per process (`one_blas_thread`).

The items are cut into as many runs, in order, as there are cores (balanced by the caller's
weights, this process's run larger where the copies send back much: OWN_SHARE). This
process works through the first run itself while each forked copy works through one of the
others, and sends back what it found (pickled). The copies see everything this process
holds without copying it. A task that fails in a copy is not reported from there: this
process runs it again when its turn comes, so that what is raised, and when, is what the
one-by-one loop raises (bad input names the same place; a bug keeps its traceback). The
items are the caller's own units (an animation, a slice of rows as the caller slices them
anyway), so the results are the same bits whether they were found here or there, on two
cores or on sixteen.

Copies are forked only where the caller says it pays and where it is safe: on Linux, in a
process of one thread that is not itself a pool's worker (a batch's), with two cores or
more, for two items or more; otherwise every task runs here, in order. A fork costs this
process a fault on each page it writes while the copy lives (measured: 12 ms over a pass
that writes 80 MB of arrays), so callers ask for it only for work of about 100 ms or more.
"""

from __future__ import annotations

import os
import pickle
import signal
import struct
import sys
import threading
from bisect import bisect_left
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from itertools import accumulate
from typing import Any, BinaryIO, TypeVar

Result = TypeVar("Result")

# Key times of a file's animations' samplers, summed, below which forking their plans and
# measures costs more than it saves. Measured with a first, pool-based version on the shared
# fixtures: Fox (3 animations, 2,646 keys) and bird (4, 1,455) took 20 ms longer forked,
# RobotExpressive (14, 6,089) 0.13 s less, Knight (76, 90,748) 0.6 s less; with this version
# Fox and bird were within the machine's noise either way.
FORK_MIN_KEYS = 4_000
# The share of the work this process keeps against each copy's where the copies send back
# much (`spread`'s own_share; the plans, with the original's poses): a copy pickles what it
# found, which this process then reads after its own run. Knight (76 animations, 2 cores):
# the process waited 220-250 ms for its copy at equal shares, 80-95 ms at 1.3; alternating
# runs, best of 5: 1,763 -> 1,619 ms (1.5: 2,012 -> 2,002). Results of a few floats (the
# measures) share equally.
OWN_SHARE = 1.3
_MISSING = object()
_in_copy = False  # set in a forked copy, which forks no copies of its own
_lent = 0  # cores this process's `spread` copies work on
_ahead: set[Ahead] = set()  # this process's `ahead` copies


def _free_cores() -> int:
    """The cores that no copy of this process works on now (in a copy: its own one; the
    copies it may have inherited in `_ahead` are not its children)."""
    if _in_copy:
        return 1
    return cores() - _lent - sum(a.running() for a in _ahead)


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # no affinity call on this platform
        return os.cpu_count() or 1


def _forkable() -> bool:
    """fork is safe here: on Linux, in a process of one thread (a forked copy of a threaded
    process may deadlock) that is neither one of these copies nor a worker of a
    multiprocessing pool."""
    if _in_copy or not sys.platform.startswith("linux") or threading.active_count() > 1:
        return False
    process = sys.modules.get("multiprocessing.process")
    return process is None or process.parent_process() is None


def small_pages() -> None:
    """Put numpy's new large arrays on ordinary 4 KiB pages, not transparent huge pages (the
    command line calls it; a library leaves the process's setting alone). After a fork,
    every page this process or a copy writes is copied first, and numpy asks for huge
    pages on arrays from 4 MiB: each first write then copies 2 MiB. Measured on the
    100-joint × 10,000-frame clip, 4 alternating runs on 2 cores: 9.5–12.0 s against
    11.5–15.5 s, 1.6 s less kernel time on average; no difference without forks (3 runs
    each), none beyond noise on jumps, Knight and the spider (5 runs each). Again with
    `reuse_freed_memory`: 5.06 s against 5.90 s (best of 3), jumps, Knight and salsa within
    3% either way (best of 7)."""
    import numpy as np

    core = getattr(np, "_core", None) or getattr(np, "core", None)
    setter = getattr(getattr(core, "multiarray", None), "_set_madvise_hugepage", None)
    if setter is not None:
        setter(False)


M_TOP_PAD, M_MMAP_THRESHOLD = -2, -3  # glibc's mallopt parameters
KEPT_FREE_BYTES = 256 << 20  # freed memory glibc keeps at the top of its heap
HEAP_ARRAY_BYTES = 32 << 20  # arrays up to this size come from the heap, larger ones from mmap


def reuse_freed_memory() -> None:
    """Have glibc's malloc keep what this process frees for its next arrays (up to
    KEPT_FREE_BYTES at the top of the heap) instead of handing it back to the kernel, and
    take arrays up to HEAP_ARRAY_BYTES from the heap (the top of the range glibc adapts
    within by itself; setting one parameter stops that adapting). Every page handed back
    costs a fault and a zeroing when the next array touches it: a mocap clip's run faulted
    128,000 times (500 MB for a process of 116 MB) and 53,000 times with this, 0.66 → 0.55 s;
    the 100 × 10,000 clip 653,000 → 396,000 faults, 5.5 → 4.9 s, the same peak (820 MB); on
    a file of 840 samplers the peak grew from 67 to 97 MB. The command line calls it; a
    library leaves the process's allocator alone. Nothing happens outside glibc on Linux."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        mallopt = ctypes.CDLL(None).mallopt
    except (ImportError, OSError, AttributeError):  # no ctypes, no C library, no mallopt
        return
    mallopt(M_TOP_PAD, KEPT_FREE_BYTES)
    mallopt(M_MMAP_THRESHOLD, HEAP_ARRAY_BYTES)


BLAS_THREAD_VARIABLES = (  # read once, when numpy loads its BLAS
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "OMP_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
)
_blas_single_from_start = False


def one_blas_thread_from_start() -> None:
    """Before numpy is imported (the command line does this first): its BLAS starts with
    one thread. OpenBLAS otherwise starts a worker thread as numpy loads, which spun for
    about 100 ms of CPU beside the run on a machine of 2 cores (`python -c "import numpy"`:
    0.15-0.22 s of user time, 0.07-0.10 s with one thread), and `one_blas_thread` then has
    nothing left to do (threadpoolctl's import and library search: 3-5 ms). Nothing happens
    once numpy is loaded."""
    global _blas_single_from_start
    if "numpy" in sys.modules:
        return
    os.environ.update(dict.fromkeys(BLAS_THREAD_VARIABLES, "1"))
    _blas_single_from_start = True


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """BLAS on one thread within: the products are small, and a second thread only spins
    (or competes with the forked copies for the cores). threadpoolctl sets it unless
    `one_blas_thread_from_start` already has."""
    if _blas_single_from_start:
        yield
        return
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def _runs(weights: Sequence[float], count: int, first: float = 1.0) -> list[range]:
    """`count` runs of consecutive indices of `weights` (count ≤ len(weights)), none empty,
    the first about `first` times the share of each other one in their sum."""
    prefix = list(accumulate(weights))
    total, size = (prefix[-1] if prefix else 0.0) or 1.0, len(prefix)
    shares = first + count - 1
    bounds = [0]
    for k in range(1, count):  # each run ends where the sum first reaches its share
        end = bisect_left(prefix, total * (first + k - 1) / shares) + 1
        bounds.append(min(max(end, bounds[-1] + 1), size - (count - k)))
    bounds.append(size)
    return [range(bounds[k], bounds[k + 1]) for k in range(count)]


class _Copy:
    """A forked copy working through some items, and what it sent back."""

    def __init__(self, task: Callable[[int], Any], items: list[int]) -> None:
        self.items, self.found = items, None
        self.pid, self.reader = _forked(lambda writable: _work(task, items, writable))

    def result(self, item: int) -> Any:
        """The copy's result for `item`, or _MISSING when its task failed there."""
        if self.found is None:
            data = self.reader.read()
            self.close()
            try:
                self.found = pickle.loads(data) if data else {}
            except Exception:  # a copy that died on the way: its items run here
                self.found = {}
        return self.found.get(item, _MISSING)

    def close(self) -> None:
        if self.pid:
            self.reader.close()
            _stop(self.pid)
            self.pid = 0


def _forked(child: Callable[[int], Any]) -> tuple[int, BinaryIO]:
    """Fork a copy that runs child(the writable end of a new pipe), which never returns;
    here, (the copy's pid, the pipe's readable end)."""
    readable, writable = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(readable)
        child(writable)
    os.close(writable)
    return pid, os.fdopen(readable, "rb")


def _stop(pid: int) -> None:
    """End a copy and reap it (one that has exited is a zombie until waited for)."""
    with suppress(ProcessLookupError):
        os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)


def _work(task: Callable[[int], Any], items: list[int], writable: int) -> None:
    """In a copy: run the tasks, send {item: result} of those that succeeded, and exit
    without running anything of the parent's (no atexit, no buffered output)."""
    global _in_copy
    _in_copy, code = True, 0
    try:
        found = {}
        for item in items:
            with suppress(Exception):  # not sent: the parent runs it again, raising in order
                found[item] = task(item)
        with os.fdopen(writable, "wb") as pipe:
            pipe.write(pickle.dumps(found, protocol=pickle.HIGHEST_PROTOCOL))
    except BaseException:
        code = 1
    finally:
        os._exit(code)


def spreads(count: int, pays: bool) -> bool:
    """`spread` of `count` items, where the caller says it pays, forks copies here and now
    (for a caller that prepares differently when it will)."""
    return pays and min(_free_cores(), count) >= 2 and _forkable()


@contextmanager
def spread(
    task: Callable[[int], Result],
    items: Sequence[int],
    pays: bool,
    weights: Sequence[float] | None = None,
    own_share: float = 1.0,
) -> Iterator[Callable[[int], Result]]:
    """A function result(item) → task(item), to be called for the items in order: found
    here for the first run of items, by a forked copy for the others (module docstring).
    `weights`: each item's share of the work (default: equal); `own_share`: this process's
    run against each copy's (more where the copies send back much, OWN_SHARE)."""
    global _lent
    workers = min(_free_cores(), len(items))
    if not spreads(len(items), pays):
        yield task
        return
    runs = _runs(weights if weights is not None else [1.0] * len(items), workers, own_share)
    copies: dict[int, _Copy] = {}
    _lent += workers - 1
    try:
        for run in runs[1:]:
            copy = _Copy(task, [items[k] for k in run])
            copies.update((item, copy) for item in copy.items)

        def result(item: int) -> Result:
            copy = copies.get(item)
            found = _MISSING if copy is None else copy.result(item)
            return task(item) if found is _MISSING else found

        yield result
    finally:
        _lent -= workers - 1
        for copy in set(copies.values()):
            copy.close()


class Ahead:
    """Results that a forked copy works out ahead of this process (`ahead`): `get(key)`
    is the value the copy emitted for key, waiting for the copy while it still works, or
    None when it never emits one (it has finished, failed, or was never started). Values
    travel pickled through an anonymous memory file; the pipe carries only their places
    in it, so the copy never waits for this process to read."""

    def __init__(self, produce: Callable[[Callable[[Any, Any], None]], None] | None) -> None:
        self.found: dict[Any, Any] = {}
        self.pid, self.reader, self.store = 0, None, -1
        if produce is None:
            return
        self.store = os.memfd_create("gltf-framecull-ahead", os.MFD_CLOEXEC)
        self.pid, self.reader = _forked(lambda writable: _produce(produce, self.store, writable))

    def running(self) -> bool:
        """The copy still works (it is reaped here once it has ended; what it sent stays
        readable)."""
        if self.pid and os.waitpid(self.pid, os.WNOHANG)[0]:
            self.pid = 0
        return bool(self.pid)

    def get(self, key: Any) -> Any:
        while key not in self.found and self.reader is not None:
            place = self.reader.read(_PLACE.size)
            if len(place) < _PLACE.size:  # the copy has ended
                self.close()
                break
            offset, size = _PLACE.unpack(place)
            with suppress(Exception):  # a value that does not load: as if never emitted
                found_key, value = pickle.loads(os.pread(self.store, size, offset))
                self.found[found_key] = value
        return self.found.get(key)

    def close(self) -> None:
        if self.reader is not None:
            self.reader.close()
            self.reader = None
        if self.pid:
            _stop(self.pid)
            self.pid = 0
        if self.store >= 0:
            os.close(self.store)
            self.store = -1


_PLACE = struct.Struct("<QQ")  # (offset, size) of one emitted value in the memory file


def _produce(produce: Callable, store: int, writable: int) -> None:
    """In the copy of `Ahead`: run produce(emit), each emitted (key, value) appended to the
    memory file and its place sent on the pipe; then exit as `_work` does."""
    global _in_copy
    _in_copy, code, end = True, 0, 0

    def emit(key: Any, value: Any) -> None:
        nonlocal end
        data = pickle.dumps((key, value), protocol=pickle.HIGHEST_PROTOCOL)
        os.pwrite(store, data, end)
        os.write(writable, _PLACE.pack(end, len(data)))
        end += len(data)

    try:
        with suppress(Exception):  # what it did not emit, this process works out itself
            produce(emit)
    except BaseException:
        code = 1
    finally:
        os._exit(code)


@contextmanager
def ahead(
    produce: Callable[[Callable[[Any, Any], None]], None], pays: bool
) -> Iterator[Ahead]:
    """An `Ahead` whose forked copy runs produce(emit) on a core this process does not use
    (where `spread` would fork, and a core is free), while this process goes on; the copy
    is stopped when the block ends. Not forked: an `Ahead` that has nothing. The caller
    asks only for values it would otherwise compute itself, the same bits either way."""
    started = pays and _free_cores() >= 2 and _forkable()
    found = Ahead(produce if started else None)
    _ahead.add(found)
    try:
        yield found
    finally:
        _ahead.discard(found)
        found.close()
