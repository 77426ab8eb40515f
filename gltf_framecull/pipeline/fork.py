"""The animations of one file planned and measured side by side, on the machine's cores.

Each animation's plan and each animation's final measure depend on nothing but the
original, the settings and (for the measure) the written file, so they can run in forked
copies of this process, which see all of it without copying it. Only the results come
back (pickled). A task that fails in a copy is not reported from there: the caller runs it
again itself, in order, so that what is raised, and when, is what the one-by-one loop
raises (bad input names the same place; a bug keeps its traceback).

Forking is used only where it pays and is safe: on Linux, in a process of one thread that
is not itself a pool's worker (a batch's, or one of these), with two cores or more, and
for at least two animations with FORK_MIN_KEYS keys between them. Otherwise nothing is
done ahead and the caller runs every task itself. The results are the same bits either
way.
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

Result = TypeVar("Result")

# Key times of the animations' samplers, summed, below which forking (tens of ms for the
# processes and the pickling) costs more than it saves: measured on the shared fixtures,
# Fox (3 animations, 2,646 keys) and bird (4, 1,455) took 20 ms longer forked,
# RobotExpressive (14, 6,089) 0.13 s less, Knight (76, 90,748) 0.6 s less.
FORK_MIN_KEYS = 4_000
_task: Callable[[int], Any] | None = None  # the task of the running map, seen by the copies


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # no affinity call on this platform
        return os.cpu_count() or 1


def _forkable() -> bool:
    """fork is safe here: on Linux, in a process of one thread (a forked copy of a threaded
    process may deadlock) that is not itself a worker of some pool."""
    if not sys.platform.startswith("linux") or threading.active_count() > 1:
        return False
    import multiprocessing

    return multiprocessing.parent_process() is None


def _run(item: int) -> tuple[bool, Any]:
    """(True, the task's result), or (False, None) when it raised."""
    try:
        return True, _task(item)  # type: ignore[misc]
    except Exception:  # the caller runs it again, and raises it in order
        return False, None


def ahead(task: Callable[[int], Result], items: Sequence[int], keys: int) -> dict[int, Result]:
    """{item: task(item)} computed ahead in forked processes, for the items whose task
    succeeded there; empty when forking does not pay or is not safe (module docstring).
    `keys`: the key times of the samplers the tasks evaluate, summed."""
    workers = min(cores(), len(items))
    if workers < 2 or keys < FORK_MIN_KEYS or not _forkable():
        return {}
    import multiprocessing

    global _task
    _task = task
    try:
        with multiprocessing.get_context("fork").Pool(workers) as pool:
            found = pool.map(_run, items, chunksize=1)
    finally:
        _task = None
    return {item: value for item, (done, value) in zip(items, found, strict=True) if done}
