"""Independent tasks spread over the machine's cores with forked copies of this process:
the animations of a file (each one's plan, each one's final measure) and the slices of
evaluation rows of one long animation (its measures at every row).

The items are cut into as many runs, in order, as there are cores (balanced by the
caller's weights). This process works through the first run itself while each forked copy
works through one of the others, and sends back what it found (pickled). The copies see
everything this process holds without copying it. A task that fails in a copy is not
reported from there: this process runs it again when its turn comes, so that what is
raised, and when, is what the one-by-one loop raises (bad input names the same place; a bug
keeps its traceback). The items are the caller's own units (an animation, a slice of rows
as the caller slices them anyway), so the results are the same bits whether they were found
here or there, on two cores or on sixteen.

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
import sys
import threading
from bisect import bisect_left
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from itertools import accumulate
from typing import Any, TypeVar

Result = TypeVar("Result")

# Key times of a file's animations' samplers, summed, below which forking their plans and
# measures costs more than it saves. Measured with a first, pool-based version on the shared
# fixtures: Fox (3 animations, 2,646 keys) and bird (4, 1,455) took 20 ms longer forked,
# RobotExpressive (14, 6,089) 0.13 s less, Knight (76, 90,748) 0.6 s less; with this version
# Fox and bird were within the machine's noise either way.
FORK_MIN_KEYS = 4_000
_MISSING = object()
_in_copy = False  # set in a forked copy, which forks no copies of its own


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
    """`count` runs of consecutive indices of `weights` (count ≤ len(weights)), each about
    an equal share of their sum, none empty."""
    prefix = list(accumulate(weights))
    total, size = (prefix[-1] if prefix else 0.0) or 1.0, len(prefix)
    bounds = [0]
    for k in range(1, count):  # each run ends where the sum first reaches its share
        end = bisect_left(prefix, total * k / count) + 1
        bounds.append(min(max(end, bounds[-1] + 1), size - (count - k)))
    bounds.append(size)
    return [range(bounds[k], bounds[k + 1]) for k in range(count)]


class _Copy:
    """A forked copy working through some items, and what it sent back."""

    def __init__(self, task: Callable[[int], Any], items: list[int]) -> None:
        self.items, self.found = items, None
        readable, writable = os.pipe()
        self.pid = os.fork()
        if self.pid == 0:  # the copy: never returns
            os.close(readable)
            _work(task, items, writable)
        os.close(writable)
        self.reader = os.fdopen(readable, "rb")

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
            with suppress(ProcessLookupError):  # it has exited: it is a zombie until waited for
                os.kill(self.pid, signal.SIGKILL)
            os.waitpid(self.pid, 0)
            self.pid = 0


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


@contextmanager
def spread(
    task: Callable[[int], Result],
    items: Sequence[int],
    pays: bool,
    weights: Sequence[float] | None = None,
) -> Iterator[Callable[[int], Result]]:
    """A function result(item) → task(item), to be called for the items in order: found
    here for the first run of items, by a forked copy for the others (module docstring).
    `weights`: each item's share of the work (default: equal)."""
    workers = min(cores(), len(items))
    if not pays or workers < 2 or not _forkable():
        yield task
        return
    runs = _runs(weights if weights is not None else [1.0] * len(items), workers)
    copies: dict[int, _Copy] = {}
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
        for copy in set(copies.values()):
            copy.close()
