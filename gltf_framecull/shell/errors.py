"""The one map from an exception to what the user is told and the exit code, for the
command line, for every file of a batch and for `--check` (pre-commit).

Exit codes: 0 done; 1 `--check` found files that would change; 2 bad input or bad usage
(one line on stderr naming the file, the JSON pointer and the problem, nothing written);
3 an internal error, a bug of the tool (one line; the traceback only with `--debug`).

Bad input is only what the reader or the options checks name (`AssetError`,
`OptionsError`) and a failure to write the output: a KeyError or an IndexError is a bug,
never "malformed glTF" (the strict reader, gltf/strict.py, refuses such documents first).
"""

from __future__ import annotations

import traceback
from pathlib import Path

from ..gltf.document import AssetError
from ..gltf.problems import one_line
from ..options import OptionsError

EXIT_OK, EXIT_WOULD_CHANGE, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3
PROG = "gltf-framecull"
INTERNAL = "internal error, please report it with the input file"


def bad_input(exc: BaseException, source: Path, target: Path | None = None) -> str | None:
    """The one line for a failure caused by the input, the options or the output place
    (exit code 2), or None when `exc` is none of those (a bug)."""
    if isinstance(exc, AssetError | OptionsError):
        return str(exc)
    if isinstance(exc, OSError) and target is not None:
        return f"{target}: cannot write ({exc.strerror or exc})"
    return None


def internal_error(exc: BaseException, source: Path | None) -> str:
    """The one line for a bug met while processing `source` (None: outside any file)."""
    text = " ".join(str(exc).split())[:200]
    where = "" if source is None else f"{source}: "
    return f"{where}{INTERNAL} ({type(exc).__name__}: {text})"


def classify(
    exc: BaseException, source: Path, target: Path | None = None
) -> tuple[int, str]:
    """(exit code, one line without the program name) for any exception of a run."""
    problem = bad_input(exc, source, target)
    if problem is not None:
        return EXIT_BAD_INPUT, problem
    return EXIT_INTERNAL, internal_error(exc, source)


def error_line(problem: str) -> str:
    """The line printed on stderr: `gltf-framecull: error: FILE: /pointer: problem` (one
    line, whatever the file's name holds)."""
    return f"{PROG}: error: {one_line(problem)}"


def debug_trace(exc: BaseException) -> str:
    """The traceback `--debug` prints after the line."""
    return "".join(traceback.format_exception(exc))
