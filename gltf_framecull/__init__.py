"""gltf-framecull: remove glTF animation frames that interpolation rebuilds.

The paper's method (Yang, Joo & Oh, "An Efficient 3D Animation Data Reduction Using Frame
Removal") on standard glTF 2.0 files: forward kinematics → joint accelerations (eq. 1) and
their deviation (eq. 2) → frame removal → LINEAR samplers that any runtime interpolates
(eq. 3). The public API is what this module exports.
"""

from .gltf.document import Asset, AssetError, read_asset, write_asset
from .options import PRESETS, Options, OptionsError
from .pipeline import Result, cull, transform
from .results import AnimationReport, FileResult, PrimitiveReport, Report
from .shell.batch import check_many, cull_many
from .version import __version__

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
