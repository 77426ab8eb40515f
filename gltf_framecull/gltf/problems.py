"""The one bad-input exception of the reader, and JSON pointers (RFC 6901) to name where."""

from __future__ import annotations

import os
import re

# Characters that would break the one line of a refusal, or that no encoding can print:
# control characters, line and paragraph separators, lone surrogates.
_UNPRINTABLE = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029\ud800-\udfff]")


def one_line(text: str) -> str:
    """`text` with every unprintable character escaped as Python writes it (\\n, \\ud800)."""
    return _UNPRINTABLE.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), text)


class AssetError(Exception):
    """Bad input: the message names the file, the JSON pointer and the problem in one line
    (`model.glb: /accessors/12/byteOffset: -4 is negative`)."""

    def __init__(self, path: str | os.PathLike[str], problem: str, pointer: str = "") -> None:
        self.problem = one_line(f"{pointer}: {problem}" if pointer else problem)
        super().__init__(one_line(f"{path}: ") + self.problem)
        self.path = str(path)
        self.pointer = pointer


def pointer(*parts: str | int) -> str:
    """The JSON pointer of a path of keys and indices: pointer("accessors", 3) → /accessors/3."""
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in parts)
