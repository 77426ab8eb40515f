"""Every option of a run, in one place: its default, its range and its help text.

`Options` is the one options object. The command line (shell/cli.py) makes a flag of every
field, the config file (shell/config.py) a key (the flag's name without the dashes), the
settings record (gltf/record.py) records the fields that shape the output, and the library
takes the same names as keyword arguments: `cull(src, dst, max_error_rel=0.002)`,
`cull(src, dst, preset="mobile")`.

Units: `max_error`, `ta`, `td` are scene units (glTF: metres); `max_error_rel` is a fraction of
the diagonal of the model's bounding box at rest; `decimate_error` a fraction of each
primitive's own bounding-box diagonal.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

DEFAULT_MAX_ERROR_REL = 0.001  # the default mode: 0.1% of the model's size
KEY_MODES = ("auto", "shared", "per-channel")
COMPRESS_MODES = ("none", "meshopt", "meshopt-khr")
# OUTPUT options the file's record leaves out at their default (added after files were
# recorded without them; a missing option had its default), so default outputs keep their bytes
UNRECORDED_DEFAULTS = ("compress",)
MODE_GROUPS = (("keep",), ("ta", "td"), ("max_error",), ("max_error_rel",))  # give one
MODE_OPTIONS = tuple(name for group in MODE_GROUPS for name in group)
BOUNDED_OPTIONS = ("max_error", "max_error_rel")

# Named sets of options; options given (in Python, as flags or in a config file) win, and a
# preset's mode applies only when no mode is given.
# mobile: animation error 0.2% of the model's size (0.6 px on a character 300 px tall) and
# half the triangles of every primitive, where that moves its surface by at most 2% of its
# own size, at rest and in the most bent frames of its animations (6 px at that height for
# a part as tall as the character; at 1%, skinned characters keep three quarters).
PRESETS: dict[str, dict[str, float]] = {
    "mobile": {"max_error_rel": 0.002, "decimate": 0.5, "decimate_error": 0.02},
}


class OptionsError(ValueError):
    """Bad options: the message names the option (as the caller spells it) and the problem.
    `problem` alone reads after the value: "must be in (0, 1]"."""

    def __init__(self, message: str, problem: str = "") -> None:
        super().__init__(message)
        self.problem = problem or message


class Role(StrEnum):
    """What an option is for: OUTPUT options shape the file and are recorded in it; RUN
    options only say how to run (not recorded, not config keys); PRESET names a set."""

    OUTPUT = "output"
    RUN = "run"
    PRESET = "preset"


@dataclass(frozen=True)
class Spec:
    """How one option is given and checked. kind: "fraction" (0 < x ≤ 1), "non_negative"
    (0 ≤ x < ∞), "choice" (one of `choices`), "switch" (a bool) or "path"."""

    help: str
    kind: str
    metavar: str | None = None
    choices: tuple[str, ...] = ()
    role: Role = Role.OUTPUT


def _option(default: Any, **spec: Any) -> Any:
    return field(default=default, metadata={"spec": Spec(**spec)})


@dataclass(frozen=True)
class Options:
    """The options of one run (see the module docstring for units). Build it with
    `Options.make(...)`, which applies a preset, checks every value and fills in the
    default mode (max_error_rel = 0.001); the field order is the record's key order."""

    keep: float | None = _option(
        None,
        kind="fraction",
        metavar="F",
        help="the paper's criteria: keep this fraction of each animation's frames",
    )
    ta: float | None = _option(
        None,
        kind="non_negative",
        metavar="T_A",
        help="remove frames whose sum of joint accelerations is below T_A (scene units)",
    )
    td: float | None = _option(
        None,
        kind="non_negative",
        metavar="T_D",
        help="then remove frames whose deviation of joint accelerations is below T_D",
    )
    max_error: float | None = _option(
        None,
        kind="non_negative",
        metavar="E",
        help="keep the fewest frames with which no vertex moves more than E (scene units)",
    )
    max_error_rel: float | None = _option(
        None,
        kind="non_negative",
        metavar="R",
        help="the same bound as a fraction of the model's rest bounding-box diagonal "
        f"(the default mode, R = {DEFAULT_MAX_ERROR_REL})",
    )
    keys: str = _option(
        "auto",
        kind="choice",
        choices=KEY_MODES,
        help="error-bounded mode: one set of frames for all samplers of an animation "
        "(shared, the paper), each sampler its own keys (per-channel), or whichever writes "
        "fewer bytes (auto, the default; with --compress and quantized keys: whichever "
        "writes the smaller compressed file)",
    )
    decimate: float | None = _option(
        None,
        kind="fraction",
        metavar="RATIO",
        help="also simplify every triangle primitive to this fraction of its triangles "
        "(skin, texture seams and every vertex attribute kept; any animation mode)",
    )
    decimate_error: float | None = _option(
        None,
        kind="non_negative",
        metavar="E",
        help="decimate a primitive less where its surface would move more than E times its "
        "bounding-box diagonal, at rest or (skinned) in the most bent animation frames "
        "(alone: decimate as far as that allows)",
    )
    no_quantize: bool = _option(
        False,
        kind="switch",
        help="error-bounded mode: keep rotation and morph-weight keys as floats (by default "
        "they are stored as normalized 16-bit integers wherever the bound still holds, in "
        "core glTF)",
    )
    exact_keys: bool = _option(
        False,
        kind="switch",
        help="error-bounded mode: write the original values at the kept frames (by default "
        "the kept keys are fitted by least squares to every frame, which meets the bound with "
        "fewer keys; the bound is measured on the fitted keys either way)",
    )
    compress: str = _option(
        "none",
        kind="choice",
        choices=COMPRESS_MODES,
        help="meshopt: write the bufferViews with EXT_meshopt_compression (the extension "
        "required; runtimes need a meshopt decoder): mesh data losslessly, animation keys "
        "with the meshopt filters within the bound. meshopt-khr: the same with "
        "KHR_meshopt_compression and its newer vertex codec (often 10-15%% smaller; fewer "
        "runtimes read it). none (the default) compresses "
        "nothing the input did not: compressed mesh data stays as it came, and animation data "
        "is written compressed when the input's was",
    )
    compress_fallback: bool = _option(
        False,
        kind="switch",
        help="with compression: keep the uncompressed data too, so that runtimes without a "
        "meshopt decoder read the file (the extension used, not required; a larger file)",
    )
    force: bool = _option(
        False,
        kind="switch",
        role=Role.RUN,
        help="process files again from scratch even when they were already processed with "
        "the same settings (the error is then measured against the file as it is)",
    )
    keep_invalid: bool = _option(
        False,
        kind="switch",
        role=Role.RUN,
        help="leave animations whose keys cannot be decoded (times not increasing, values "
        "not finite, counts that do not match) unchanged with a warning instead of refusing "
        "the file",
    )
    report: str | None = _option(
        None,
        kind="path",
        metavar="FILE.html",
        role=Role.RUN,
        help="also write a self-contained HTML report: per animation the error over time, "
        "the kept frames, the paper's scores and the worst frame drawn (needs matplotlib: "
        "the report extra)",
    )
    preset: str | None = _option(
        None,
        kind="choice",
        choices=tuple(sorted(PRESETS)),
        role=Role.PRESET,
        help="a set of options: "
        + "; ".join(
            f"{name} = " + " ".join(f"--{k.replace('_', '-')} {v}" for k, v in values.items())
            for name, values in sorted(PRESETS.items())
        )
        + " (options given as flags or in a config file win)",
    )

    @classmethod
    def make(cls, spell: Callable[[str], str] = str, **given: Any) -> Options:
        """Options from keyword values (None: not given): the preset applied, every value
        checked, the default mode filled in. `spell(name)` is how the caller writes an
        option's name in messages (`--max-error` on the command line). Raises OptionsError."""
        unknown = sorted(set(given) - set(SPECS))
        if unknown:
            raise OptionsError(f"unknown option {spell(unknown[0])}")
        values = {name: value for name, value in given.items() if value is not None}
        for name, value in values.items():
            values[name] = check(name, value, spell)
        values = with_preset(values)
        _check_combination(values, spell)
        if not any(name in values for name in MODE_OPTIONS):
            values["max_error_rel"] = DEFAULT_MAX_ERROR_REL
        return cls(**values)

    def replace(self, spell: Callable[[str], str] = str, **changes: Any) -> Options:
        """These options with `changes` (checked as `make` does; a mode replaces the mode)."""
        base = self.given()
        if any(changes.get(name) is not None for name in MODE_OPTIONS):
            base = {k: v for k, v in base.items() if k not in MODE_OPTIONS}
        return Options.make(spell, **{**base, **changes})

    def given(self) -> dict[str, Any]:
        """The options that differ from their defaults, by name."""
        return {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if getattr(self, f.name) != f.default
        }

    @property
    def bounded(self) -> bool:
        """True in the error-bounded mode (max_error or max_error_rel)."""
        return self.max_error is not None or self.max_error_rel is not None

    def bound(self, size: float) -> float | None:
        """The error bound in scene units for a model of diagonal `size` (None: no bound)."""
        if self.max_error is not None:
            return self.max_error
        return None if self.max_error_rel is None else self.max_error_rel * size

    @property
    def decimating(self) -> bool:
        return self.decimate is not None or self.decimate_error is not None

    def record(self) -> dict[str, Any]:
        """The settings record (gltf/record.py): every OUTPUT option, JSON-normalized so it
        compares equal to a record read back from a file."""
        return json.loads(json.dumps({name: getattr(self, name) for name in OUTPUT_OPTIONS}))


SPECS: dict[str, Spec] = {f.name: f.metadata["spec"] for f in dataclasses.fields(Options)}
DEFAULTS: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(Options)}
OUTPUT_OPTIONS = tuple(name for name, spec in SPECS.items() if spec.role is Role.OUTPUT)
RUN_OPTIONS = tuple(name for name, spec in SPECS.items() if spec.role is Role.RUN)


def parse_text(name: str, text: str) -> Any:
    """The value of option `name` written as text (a flag's argument), unchecked."""
    kind = SPECS[name].kind
    if kind in ("fraction", "non_negative"):
        return float(text)
    if kind == "switch":
        return text.lower() in ("1", "true", "yes")
    return text


def check(name: str, value: Any, spell: Callable[[str], str] = str) -> Any:
    """`value` checked against option `name`'s range; numbers come back as float.
    Raises OptionsError naming the option as `spell` writes it."""
    spec = SPECS[name]
    problem = ""
    if spec.kind in ("fraction", "non_negative"):
        number = value if isinstance(value, int | float) and not isinstance(value, bool) else None
        if spec.kind == "fraction" and not (number is not None and 0.0 < number <= 1.0):
            problem = "must be in (0, 1]"
        elif spec.kind == "non_negative" and not (number is not None and 0.0 <= number < math.inf):
            problem = "must be a non-negative number"
        else:
            return float(number)
        raise OptionsError(f"{spell(name)} {problem}, not {value!r}", problem)
    if spec.kind == "choice" and value not in spec.choices:
        problem = f"give one of {', '.join(spec.choices)}"
        raise OptionsError(f"{spell(name)} = {value!r}: {problem}", problem)
    if spec.kind == "switch" and not isinstance(value, bool):
        raise OptionsError(f"{spell(name)} must be true or false", "must be true or false")
    if spec.kind == "path":
        return str(value)
    return value


def with_preset(values: Mapping[str, Any]) -> dict[str, Any]:
    """`values` (None: not given) with their preset's options filled in where not given; the
    preset's mode only when no mode is given."""
    result = dict(values)
    moded = any(result.get(name) is not None for name in MODE_OPTIONS)
    for name, value in PRESETS.get(result.get("preset") or "", {}).items():
        if name in MODE_OPTIONS and moded:
            continue
        if result.get(name) is None:
            result[name] = value
    return result


def _check_combination(values: Mapping[str, Any], spell: Callable[[str], str]) -> None:
    given = [group for group in MODE_GROUPS if any(values.get(n) is not None for n in group)]
    if len(given) > 1:
        names = ", ".join("/".join(spell(n) for n in group) for group in MODE_GROUPS)
        raise OptionsError(f"give one mode: {names}")
    if values.get("keys", "auto") != "auto" and given and given[0][0] not in BOUNDED_OPTIONS:
        raise OptionsError(
            f"{spell('keys')} applies to the error-bounded mode ({spell('max_error')}, "
            f"{spell('max_error_rel')}), not to {'/'.join(spell(n) for n in given[0])}"
        )


def layered(*layers: Mapping[str, Any]) -> dict[str, Any]:
    """Option values from several sources, later ones winning (a config file, then flags):
    a layer that gives a mode replaces the earlier layers' mode, and their `keys` too when
    its mode has no bound. None means not given."""
    result: dict[str, Any] = {}
    for layer in layers:
        given = {name: value for name, value in layer.items() if value is not None}
        modes = [name for name in MODE_OPTIONS if name in given]
        if modes:
            result = {k: v for k, v in result.items() if k not in MODE_OPTIONS}
            if not set(modes) & set(BOUNDED_OPTIONS):
                result.pop("keys", None)
        result.update(given)
    return result
