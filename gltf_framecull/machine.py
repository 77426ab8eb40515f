"""How this process uses the machine: its memory pages and freed memory (forked copies,
gltf_framecull/fork.py, make every first write to a page cost a copy) and one thread of
BLAS. The command line sets them; a library leaves the process's settings alone.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager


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
