"""Independent tasks spread over the machine's cores: the animations of a file (each one's
plan, each one's final measure) with forked copies of this process (`spread`); the slices
of evaluation rows of one long animation (its measures at every row) on threads
(`on_threads`); work that this process will want later begun in a copy now with `ahead`
(a long animation's per-channel search, while its shared frames are selected). How this
process's memory and BLAS are set for forking is gltf_framecull/machine.py.

`spread` shares the items as they are done, not by a plan made beforehand: this process
works through them in order from the first; each forked copy from the last item of its run
(the items cut into as many runs as there are cores, by the caller's weights) towards the
first, until it meets an item another process has begun. Who begins an item marks it in
memory shared with the copies, so no core waits while another still has a queue of work;
at worst, when two begin the same item at the same instant, both make it. A copy sends
each result as soon as it is found (pickled, as `ahead`'s copy does), so this process
finds the results of the copies' items waiting when it comes to them. The copies see
everything this process holds without copying it. A task that fails in a copy is not
reported from there: this process runs it again when its turn comes, so that what is
raised, and when, is what the one-by-one loop raises (bad input names the same place; a
bug keeps its traceback). The items are the caller's own units (an animation, a slice of
rows as the caller slices them anyway), so the results are the same bits whether they
were found here or there, on two cores or on sixteen.

Work that spends its time in compiled code which releases the GIL (the kernels, NumPy's
loops, BLAS: the slices of rows of one animation's measures) goes on threads instead
(`on_threads`): a forked copy faults on every page either process writes while it lives,
which on the slices of a long clip cost more than the second core gave (measured inside
a run, best of 5: salsa's final measure, 4,207 rows, 50 ms on one thread, 64 ms forked,
43 ms on two threads; the 100 × 10,000 clip's, 554, 347 and 296 ms). The threads end
before it returns, so the process is again one thread, which may fork.

Copies are forked only where the caller says it pays and where it is safe: on Linux, in a
process of one thread that is not itself a pool's worker (a batch's), with two cores or
more, for two items or more; otherwise every task runs here, in order. A fork costs this
process a fault on each page it writes while the copy lives (measured: 12 ms over a pass
that writes 80 MB of arrays), so callers ask for it only for work of about 100 ms or more.
"""

from __future__ import annotations

import mmap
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
from itertools import count as count_from
from typing import Any, BinaryIO, TypeVar

Result = TypeVar("Result")

# Key times of a file's animations' samplers, summed, below which forking their plans and
# measures costs more than it saves. Measured with a first, pool-based version on the shared
# fixtures: Fox (3 animations, 2,646 keys) and bird (4, 1,455) took 20 ms longer forked,
# RobotExpressive (14, 6,089) 0.13 s less, Knight (76, 90,748) 0.6 s less; with this version
# Fox and bird were within the machine's noise either way.
FORK_MIN_KEYS = 4_000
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


def _runs(weights: Sequence[float], count: int) -> list[range]:
    """`count` runs of consecutive indices of `weights` (count ≤ len(weights)), none empty,
    of about equal sums."""
    prefix = list(accumulate(weights))
    total, size = (prefix[-1] if prefix else 0.0) or 1.0, len(prefix)
    bounds = [0]
    for k in range(1, count):  # each run ends where the sum first reaches its share
        end = bisect_left(prefix, total * k / count) + 1
        bounds.append(min(max(end, bounds[-1] + 1), size - (count - k)))
    bounds.append(size)
    return [range(bounds[k], bounds[k + 1]) for k in range(count)]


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


HERE = 255  # the mark of an item begun by this process (a copy's: its number, from 1)


def _claiming(
    task: Callable[[int], Any], items: Sequence[int], last: int, claims: mmap.mmap, mark: int
) -> Callable[[Callable[[Any, Any], None]], None]:
    """A copy's work (`Ahead`'s produce): the items from position `last` (marked for it
    before it was forked) down, each marked first, until one another process has begun;
    each emitted as (item, (True, result)), or (item, (False, None)) when its task fails
    or its result does not pickle (this process then makes it itself)."""

    def produce(emit: Callable[[Any, Any], None]) -> None:
        position = last
        while position >= 0 and (position == last or not claims[position]):
            claims[position] = mark
            item = items[position]
            try:
                emit(item, (True, task(item)))
            except Exception:  # not reported from here (module docstring)
                emit(item, (False, None))
            position -= 1

    return produce


def spreads(count: int, pays: bool, take_back: bool = False) -> bool:
    """`spread` of `count` items, where the caller says it pays, forks copies here and now
    (for a caller that prepares differently when it will, and then passes this answer to
    `spread` as `pays`: a core may come free in between); `on_threads` adds threads under
    the same conditions. `take_back`: where it would fork but for the cores lent to `ahead`
    copies, those are asked to yield them once they have emitted a value
    (`Ahead.yield_core`), for the spreads that follow: the first value is what their
    callers wait for, later ones are guesses, and this process's work is not."""
    forks = pays and min(_free_cores(), count) >= 2 and _forkable()
    if take_back and not forks and pays and min(cores(), count) >= 2 and _forkable():
        for copy in _ahead:
            copy.yield_core()
    return forks


@contextmanager
def spread(
    task: Callable[[int], Result],
    items: Sequence[int],
    pays: bool,
    weights: Sequence[float] | None = None,
) -> Iterator[Callable[[int], Result]]:
    """A function result(item) → task(item), to be called for the items in order: found
    here, or by a forked copy that began the item first (module docstring). `weights`:
    each item's share of the work (default: equal), where the copies begin."""
    global _lent
    workers = min(_free_cores(), len(items), HERE)
    if not spreads(len(items), pays, take_back=True):
        yield task
        return
    runs = _runs(weights if weights is not None else [1.0] * len(items), workers)
    position = {item: k for k, item in enumerate(items)}
    claims = mmap.mmap(-1, len(items))  # shared with the copies: who began each item
    copies: list[Ahead] = []
    _lent += workers - 1
    try:
        for mark, run in enumerate(runs[1:], 1):
            claims[run.stop - 1] = mark
            copies.append(Ahead(_claiming(task, items, run.stop - 1, claims, mark)))

        def result(item: int) -> Result:
            at = position[item]
            owner = claims[at]
            if not owner:
                claims[at] = HERE
            elif owner != HERE:
                found = copies[owner - 1].get(item)
                if found is not None and found[0]:
                    return found[1]
            return task(item)

        yield result
    finally:
        _lent -= workers - 1
        for copy in copies:
            copy.close()


def on_threads(task: Callable[[int], Result], count: int, pays: bool) -> list[Result]:
    """[task(0), …, task(count − 1)], where the caller says it pays also on one more thread
    per free core (`_free_cores`; where `ahead` copies hold them, they are asked to yield
    them, as `spreads` does): for tasks that spend their time in code that releases the GIL
    (module docstring). Only where this process could fork (`_forkable`: not in a copy, a
    pool's worker or a process with threads of its own, which each keep to one core). Each
    thread takes the next item not begun. A task that raises on any thread is run again
    here, in order, after the others: what is raised is what the loop raises. The threads
    have ended when this returns."""
    if not spreads(count, pays, take_back=True):
        return [task(k) for k in range(count)]
    workers = min(_free_cores(), count)
    results: list[Any] = [None] * count
    failed: list[int] = []
    begun = count_from(0)  # next() is one step under the GIL: each item to one thread

    def work() -> None:
        for k in begun:
            if k >= count:
                return
            try:
                results[k] = task(k)
            except Exception:  # run again in order below, where it raises as in the loop
                failed.append(k)

    threads = [threading.Thread(target=work, daemon=True) for _ in range(workers - 1)]
    for thread in threads:
        thread.start()
    try:
        work()
    finally:
        for thread in threads:
            thread.join()
    for k in sorted(failed):
        results[k] = task(k)
    return results


class Ahead:
    """Results that a forked copy works out ahead of this process (`ahead`): `get(key)`
    is the value the copy emitted for key, waiting for the copy while it still works, or
    None when it never emits one (it has finished, failed, or was never started). Values
    travel pickled through an anonymous memory file; the pipe carries only their places
    in it, so the copy never waits for this process to read. `yield_core()` asks the copy
    to end once it has emitted a value."""

    def __init__(self, produce: Callable[[Callable[[Any, Any], None]], None] | None) -> None:
        self.found: dict[Any, Any] = {}
        self.pid, self.reader, self.store = 0, None, -1
        self.flags = mmap.mmap(-1, 2)  # shared with the copy: [wanted back, emitted one]
        if produce is None:
            return
        self.store = os.memfd_create("gltf-framecull-ahead", os.MFD_CLOEXEC)
        self.pid, self.reader = _forked(
            lambda writable: _produce(produce, self.store, writable, self.flags)
        )

    def yield_core(self) -> None:
        """End the copy now if it has emitted a value, else once it has emitted one; what
        it sent stays readable."""
        if self.pid and self.flags[1]:
            _stop(self.pid)
            self.pid = 0
        self.flags[0] = 1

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


def _produce(produce: Callable, store: int, writable: int, flags: mmap.mmap) -> None:
    """In the copy of `Ahead`: run produce(emit), each emitted (key, value) appended to the
    memory file and its place sent on the pipe (flags[1] set once one is), until produce
    returns or flags[0] is set; then exit without running anything of the parent's (no
    atexit, no buffered output)."""
    global _in_copy
    _in_copy, code, end = True, 0, 0

    def emit(key: Any, value: Any) -> None:
        nonlocal end
        data = pickle.dumps((key, value), protocol=pickle.HIGHEST_PROTOCOL)
        os.pwrite(store, data, end)
        flags[1] = 1  # before the place is sent: whoever reads it may end this copy at once
        os.write(writable, _PLACE.pack(end, len(data)))
        end += len(data)
        if flags[0]:  # this process wants the core back: what is sent stays readable
            os._exit(0)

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
