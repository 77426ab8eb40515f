"""The installed command `gltf-framecull` and `python -m gltf_framecull`: the process set up
for one run of `cli.main`, and ended as soon as that has returned."""

from __future__ import annotations

import gc
import os
import sys
from typing import NoReturn

from ..machine import one_blas_thread_from_start, reuse_freed_memory


def console() -> NoReturn:
    """The installed command and `python -m gltf_framecull`: `main` in a process of its
    own, which then ends at once with main's exit code, once stdout and stderr are flushed.
    That skips the interpreter's teardown (freeing every module, object and array: 40-60 ms
    with numpy loaded, more than the whole work on a small file), which would change
    nothing: main has written and closed every file and reaped every forked copy when it
    returns. Python's collector of cyclic garbage runs less often (the objects of the
    imports frozen, the first generation at 10,000 allocations instead of 700): the run
    makes little cyclic garbage, and the collections cost about 2% of a run with many
    animations. Memory the run frees is kept for its next arrays (`reuse_freed_memory`).
    BLAS is set to one thread before numpy loads (`one_blas_thread_from_start`). The last
    run's documents are not freed before the exit (`leave_last_run_for_exit`). An
    exception main does not handle ends the process the usual way."""
    one_blas_thread_from_start()
    reuse_freed_memory()
    from ..pipeline import leave_last_run_for_exit
    from .cli import EXIT_OK, main  # numpy loads here, after the BLAS thread setting

    leave_last_run_for_exit()
    gc.freeze()
    gc.set_threshold(10_000, 10, 10)
    try:
        code = main()
    except SystemExit as exc:  # argparse: --help, a bad flag
        code = exc.code
    if code is None:
        code = EXIT_OK
    elif not isinstance(code, int):
        print(code, file=sys.stderr)
        code = 1
    for stream in (sys.stdout, sys.stderr):  # None where the shell closed it (`>&-`)
        try:
            if stream is not None:
                stream.flush()
        except OSError:  # a closed pipe: as the interpreter's own exit reports it
            code = code or 120
    os._exit(code)
