"""gltf-framecull: remove glTF animation frames that interpolation rebuilds.

The paper's method (Yang, Joo & Oh, "An Efficient 3D Animation Data Reduction Using Frame
Removal") on standard glTF 2.0 files: forward kinematics → joint accelerations (eq. 1) and
their deviation (eq. 2) → frame removal → LINEAR samplers that any runtime interpolates
(eq. 3). The public API is what this module exports; each name is imported at its first use
(so that the command line can set up the process before numpy loads).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

from .version import __version__

_EXPORTS = {
    "Asset": ".gltf.document",
    "AssetError": ".gltf.document",
    "read_asset": ".gltf.document",
    "write_asset": ".gltf.document",
    "PRESETS": ".options",
    "Options": ".options",
    "OptionsError": ".options",
    "Result": ".pipeline",
    "cull": ".pipeline",
    "transform": ".pipeline",
    "AnimationReport": ".results",
    "FileResult": ".results",
    "PrimitiveReport": ".results",
    "Report": ".results",
    "check_many": ".shell.batch",
    "cull_many": ".shell.batch",
}

__all__ = [
    "PRESETS",
    "AnimationReport",
    "Asset",
    "AssetError",
    "FileResult",
    "Options",
    "OptionsError",
    "PrimitiveReport",
    "Report",
    "Result",
    "__version__",
    "check_many",
    "cull",
    "cull_many",
    "read_asset",
    "transform",
    "write_asset",
]

if TYPE_CHECKING:
    from .gltf.document import Asset, AssetError, read_asset, write_asset
    from .options import PRESETS, Options, OptionsError
    from .pipeline import Result, cull, transform
    from .results import AnimationReport, FileResult, PrimitiveReport, Report
    from .shell.batch import check_many, cull_many


def __getattr__(name: str) -> Any:
    """A public name, imported from its module at its first use."""
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_EXPORTS[name], __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
