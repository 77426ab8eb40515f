"""The one bad-input exception of the reader, and JSON pointers (RFC 6901) to name where."""

from __future__ import annotations

import os


class AssetError(Exception):
    """Bad input: the message names the file, the JSON pointer and the problem in one line
    (`model.glb: /accessors/12/byteOffset: -4 is negative`)."""

    def __init__(self, path: str | os.PathLike[str], problem: str, pointer: str = "") -> None:
        self.problem = f"{pointer}: {problem}" if pointer else problem
        super().__init__(f"{path}: {self.problem}")
        self.path = str(path)
        self.pointer = pointer


def pointer(*parts: str | int) -> str:
    """The JSON pointer of a path of keys and indices: pointer("accessors", 3) → /accessors/3."""
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in parts)
