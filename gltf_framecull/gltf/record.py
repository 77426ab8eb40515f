"""What was done to a file, recorded in the file itself, so that the tool is idempotent.

Every output carries `asset.extras["gltf-framecull"] = {"version", "settings", "animations"}`:
- `settings`: every option of `Options` that shapes the output (role OUTPUT) and is not
  None (nor a switch left off, nor `compress` at its default), with the mode filled in
  with its default and a preset expanded (`cull()` and `cull(max_error_rel=0.001)` both
  record `{"max_error_rel": 0.001, "keys": "auto"}`; the preset's name is not recorded, its
  values are). An option missing from a record had its default there;
- `animations`: a SHA-256 of the animation data as written (channels, interpolations and the
  stored key times and values), so an animation edited afterwards, by a tool that keeps
  `asset.extras`, is processed again;
- `version`: the tool's version, for information only. A newer version does not process a
  file again, since that would add its error to the first run's.

A file whose record has the same settings and whose animations still hash the same is passed
through unchanged. Processing again (other settings, or `force`) starts from the file as it
is: its error is measured against that input, not against the file before the first run.
"""

from __future__ import annotations

import json
from typing import Any

# CPython's own SHA-256 (3.12+: _sha2, 3.11: _sha256), the same digest: hashlib loads
# OpenSSL first (its import 3.8 ms against 1.2 ms, over 1% of a run on a small file)
try:
    from _sha2 import sha256
except ImportError:
    try:
        from _sha256 import sha256
    except ImportError:
        from hashlib import sha256

from ..options import DEFAULTS, OUTPUT_OPTIONS, UNRECORDED_DEFAULTS, Options
from ..version import __version__
from .accessors import read_accessor
from .document import Asset, AssetError

RECORD_KEY = "gltf-framecull"
NO_RECORD = "not processed by gltf-framecull yet"


def output_settings(options: dict[str, Any]) -> dict[str, Any]:
    """The settings record of a run with `options` (by name; missing ones take their
    defaults, a preset is applied): `Options.make(**options).record()`. Raises
    OptionsError (a ValueError) for bad options."""
    return Options.make(**options).record()


def _accessor_bytes(asset: Asset, index: Any) -> bytes:
    """What the digest takes of the accessor a sampler names: its stored dtype, shape and
    values, or the JSON of an accessor (or index) that cannot be read."""
    try:
        values = read_accessor(asset, int(index), raw=True)
    except (AssetError, KeyError, TypeError, ValueError):
        accessors = asset.gltf.get("accessors", [])
        known = isinstance(index, int) and 0 <= index < len(accessors)
        return json.dumps(accessors[index] if known else index, sort_keys=True).encode()
    return f"{values.dtype.str}{values.shape}".encode() + values.tobytes()


# json.dumps of the interpolations, made once (Knight: 8,712 samplers, 3 µs a call)
_JSON_NAMES = {name: json.dumps(name).encode() for name in ("LINEAR", "STEP", "CUBICSPLINE")}


def animation_digest(asset: Asset) -> str:
    """SHA-256 of every animation's channels, interpolations and stored keys (as stored:
    the same data written in another layout hashes the same). An accessor that several
    samplers share (their key times) is read once."""
    digest = sha256()
    known: dict[int, bytes] = {}
    for animation in asset.gltf.get("animations", []):
        targets = [(c.get("sampler"), c.get("target")) for c in animation.get("channels", [])]
        digest.update(json.dumps(targets, sort_keys=True).encode())
        for sampler in animation.get("samplers", []):
            interpolation = sampler.get("interpolation", "LINEAR")
            named = isinstance(interpolation, str) and _JSON_NAMES.get(interpolation)
            digest.update(named or json.dumps(interpolation).encode())
            for index in (sampler.get("input"), sampler.get("output")):
                if type(index) is not int:
                    digest.update(_accessor_bytes(asset, index))
                    continue
                if index not in known:
                    known[index] = _accessor_bytes(asset, index)
                digest.update(known[index])
    return "sha256:" + digest.hexdigest()


def read_record(asset: Asset) -> dict[str, Any] | None:
    """The record in `asset.extras`, or None."""
    meta = asset.gltf.get("asset")
    extras = meta.get("extras") if isinstance(meta, dict) else None
    record = extras.get(RECORD_KEY) if isinstance(extras, dict) else None
    return record if isinstance(record, dict) else None


def _recorded(name: str, value: Any) -> bool:
    """Whether a setting goes into the file's record: not None, not a switch left off, not
    an option of UNRECORDED_DEFAULTS at its default."""
    if value is None or value is False:
        return False
    return name not in UNRECORDED_DEFAULTS or value != DEFAULTS.get(name)


def stamp(asset: Asset, settings: dict[str, Any]) -> str:
    """Write the record into `asset.gltf` (call it on the final document: the digest is
    of its animations). Returns a warning, or '' when the record was written."""
    extras = asset.gltf.setdefault("asset", {}).setdefault("extras", {})
    if not isinstance(extras, dict):
        return "asset.extras is not an object: no record written, the file will be processed again"
    extras[RECORD_KEY] = {
        "version": __version__,
        "settings": {k: v for k, v in settings.items() if _recorded(k, v)},
        "animations": animation_digest(asset),
    }
    return ""


def why_process(asset: Asset, settings: dict[str, Any]) -> str:
    """'' when `asset` was already processed with `settings` and its animations are as
    written then; otherwise why it is to be processed."""
    record = read_record(asset)
    if record is None:
        return NO_RECORD
    recorded = record.get("settings")
    recorded = recorded if isinstance(recorded, dict) else {}
    defaults = json.loads(json.dumps({name: DEFAULTS[name] for name in OUTPUT_OPTIONS}))
    recorded = {name: recorded.get(name, defaults.get(name)) for name in settings}
    differ = [
        f"{name} {recorded[name]!r} -> {value!r}"
        for name, value in settings.items()
        if recorded[name] != value
    ]
    if differ:
        return f"processed before with other settings ({', '.join(differ)})"
    if record.get("animations") != animation_digest(asset):
        return "its animations changed after gltf-framecull processed them"
    return ""
