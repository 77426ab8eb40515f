"""The one map from an exception to what the user is told and the exit code, for the
command line and for every file of a batch.

Exit codes: 0 done; 1 `--check` found files that would change; 2 bad input or bad usage
(one line on stderr naming the file and the problem, nothing written).
"""

from __future__ import annotations

from pathlib import Path

from ..gltf.document import AssetError
from ..options import OptionsError

EXIT_OK, EXIT_WOULD_CHANGE, EXIT_BAD_INPUT = 0, 1, 2
# Errors of a document's structure that the reader does not name yet: malformed glTF.
MALFORMED = (KeyError, TypeError, IndexError, ValueError)


def bad_input(exc: Exception, source: Path, target: Path | None = None) -> str | None:
    """The one line for a failure caused by the input, the options or the output place
    (exit code 2), or None when `exc` is none of those."""
    if isinstance(exc, AssetError | OptionsError):
        return str(exc)
    if isinstance(exc, OSError) and target is not None:
        return f"{target}: cannot write ({exc.strerror or exc})"
    if isinstance(exc, MALFORMED):
        return f"{source}: malformed glTF ({type(exc).__name__}: {exc})"
    return None
