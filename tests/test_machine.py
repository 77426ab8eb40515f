"""How the process uses the machine (gltf_framecull/machine.py): numpy's arrays on small
pages, freed memory kept for the next arrays, one BLAS thread set before numpy loads."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from strict_cases import run

from gltf_framecull import machine


def test_the_command_line_puts_numpy_arrays_on_small_pages(capsys, synthetic, tmp_path) -> None:
    setter = np._core.multiarray._set_madvise_hugepage
    before = setter(True)  # huge pages on, as numpy starts where the kernel offers them
    try:
        code, lines = run(capsys, synthetic / "chain.glb", tmp_path / "out.glb")
        assert code == 0, lines
        assert setter(True) is False  # the run turned them off
    finally:
        setter(before)


def test_freed_memory_is_reused_without_new_faults() -> None:
    """After `reuse_freed_memory`, arrays of 8-16 MiB made and freed again fault (the kernel
    giving fresh zeroed pages) only the first time: the second round of the same sizes
    faults at most a tenth as often. In a fresh process, so that its heap is known."""
    probe = """
import resource, numpy as np
from gltf_framecull.machine import reuse_freed_memory
reuse_freed_memory()
def rounds():
    start = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for mib in (8, 12, 16):
        a = np.ones((mib << 20) // 8); b = a * 2; del a, b
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - start
print(rounds(), rounds())
"""
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    first, second = map(int, done.stdout.split())
    assert first > 1000 and second <= first / 10, (first, second)


BLAS_THREADS_PROBE = """
import json, sys
{setup}
import numpy, threadpoolctl
from gltf_framecull.machine import one_blas_thread
outside = [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]
with one_blas_thread():
    inside = [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]
print(json.dumps([outside, inside]))
"""


def _blas_threads(setup: str) -> tuple[list[int], list[int]]:
    """BLAS threads (per BLAS library numpy loaded) outside and inside `one_blas_thread`,
    in a fresh process of two BLAS threads or more unless `setup` changes that."""
    env = {k: v for k, v in os.environ.items() if k not in machine.BLAS_THREAD_VARIABLES}
    env["OPENBLAS_NUM_THREADS"] = env["OMP_NUM_THREADS"] = "2"  # as on a machine of 2 cores
    probe = BLAS_THREADS_PROBE.format(setup=setup)
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    outside, inside = json.loads(done.stdout)
    assert outside, "numpy loaded no BLAS that threadpoolctl knows"
    return outside, inside


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="BLAS runs one thread on one core anyway")
def test_one_blas_thread_from_start_sets_blas_before_numpy_loads() -> None:
    """Called before numpy is imported (as the command does), BLAS has one thread from the
    start; called after, it changes nothing, and `one_blas_thread` limits it itself."""
    before = "from gltf_framecull import machine\nmachine.one_blas_thread_from_start()"
    outside, inside = _blas_threads(before)
    assert outside == inside == [1] * len(outside)
    after = "import numpy\n" + before
    outside, inside = _blas_threads(after)
    assert min(outside) >= 2 and inside == [1] * len(inside)


def test_the_command_loads_numpy_after_its_set_up() -> None:
    """The command's module imports nothing that loads numpy, so that `console` can set
    BLAS up first (the package exports its names at their first use)."""
    probe = "import sys, gltf_framecull.shell.entry; print('numpy' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == "False", done.stderr
