"""The strict structural reader: the whole document checked before anything is computed,
since the tool reads accessors and rewrites indices across all of it.

JSON types of every property the tool reads, every index an integer in range (not a bool,
a float, a negative number or null), the accessor / bufferView / buffer layout (offsets,
alignment, strides, lengths, sparse storage), `extensionsRequired` the tool can keep, and
the extension objects of compressed data (meshopt.py, draco.py). A problem is an
`AssetError` with the JSON pointer (`/accessors/12/byteOffset: -4 is negative`).
`check_contents` checks what needs the bytes: index and joint values in range.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from . import draco, meshopt
from .layout import COMPONENT_DTYPES, TYPE_COMPONENTS, element_size
from .problems import AssetError, pointer
from .source import IMAGE_TYPES, confined_file

# Extensions whose objects hold no accessor or bufferView index the repack cannot see, so a
# document that requires them is kept correct (prune.py renumbers around them).
KEEPABLE_EXTENSIONS = frozenset(
    {
        "EXT_mesh_gpu_instancing",
        "KHR_mesh_quantization",
        "KHR_texture_transform",
        "KHR_texture_basisu",
        "EXT_texture_webp",
        "EXT_texture_avif",
        "KHR_lights_punctual",
        "KHR_materials_variants",
        "KHR_xmp_json_ld",
        "KHR_animation_pointer",
        "KHR_node_visibility",
    }
)
COMPRESSED = (draco.NAME, *meshopt.NAMES)  # decoded (draco.py, meshopt.py), written as they came
TOP_LISTS = (
    "accessors", "animations", "buffers", "bufferViews", "cameras", "images", "materials",
    "meshes", "nodes", "samplers", "scenes", "skins", "textures",
)  # fmt: skip
INTERPOLATIONS = ("LINEAR", "STEP", "CUBICSPLINE")
PATHS = ("translation", "rotation", "scale", "weights", "pointer")  # pointer: KHR_animation_pointer
INDEX_TYPES = (5121, 5123, 5125)
TEXTURE_SLOTS = ("baseColorTexture", "metallicRoughnessTexture")
VECTORS = {"translation": 3, "rotation": 4, "scale": 3, "matrix": 16}


def _is_int(value: Any) -> bool:
    return type(value) is int  # not a bool (a subclass), a float or a numeric string


def _is_number(value: Any) -> bool:
    return type(value) is int or type(value) is float  # finite: framing.py refused the rest


JSON_KINDS: dict[type, str] = {
    dict: "an object", list: "an array", str: "a string", bool: "a boolean",
    int: "a number", float: "a number", type(None): "null",
}  # fmt: skip


def shown(value: Any, limit: int = 60) -> str:
    """A parsed JSON value as JSON text for a message (null, true, "4"), cut at `limit`."""
    try:
        text = json.dumps(value, ensure_ascii=False, allow_nan=True)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def json_kind(value: Any) -> str:
    """What a parsed JSON value is, in JSON's terms ("an object", "null", ...)."""
    return JSON_KINDS.get(type(value), type(value).__name__)


class _Check:
    """One document's checks; every method raises AssetError on the first problem."""

    def __init__(self, path: Path, doc: dict[str, Any]) -> None:
        self.path, self.doc = path, doc
        self.counts: dict[str, int] = {}  # top-level array lengths, once their type is known

    def fail(self, where: str, problem: str) -> None:
        raise AssetError(self.path, problem, where)

    def items(self, name: str) -> list[dict[str, Any]]:
        return self.doc.get(name, [])

    def obj(self, holder: dict[str, Any], key: str, where: str, required: bool = False) -> Any:
        """holder[key] checked to be an object (None when absent and not required)."""
        if key not in holder:
            if required:
                self.fail(where, f"'{key}' is missing")
            return None
        if not isinstance(holder[key], dict):
            self.fail(f"{where}/{key}", f"{json_kind(holder[key])} where an object belongs")
        return holder[key]

    def array(self, holder: dict[str, Any], key: str, where: str, of: type | None = dict) -> list:
        """holder[key] checked to be an array (of objects by default; [] when absent)."""
        value = holder.get(key, [])
        if not isinstance(value, list):
            self.fail(f"{where}/{key}", f"{json_kind(value)} where an array belongs")
        for i, item in enumerate(value):
            if of is not None and not isinstance(item, of):
                belongs = JSON_KINDS.get(of, of.__name__)
                self.fail(f"{where}/{key}/{i}", f"{json_kind(item)} where {belongs} belongs")
        return value

    def integer(
        self, holder: dict[str, Any], key: str, where: str, low: int = 0, required: bool = False
    ) -> int | None:
        """holder[key] checked to be an integer ≥ low (None when absent and not required)."""
        if key not in holder:
            if required:
                self.fail(where, f"'{key}' is missing")
            return None
        value = holder[key]
        if not _is_int(value):
            self.fail(f"{where}/{key}", f"{shown(value)} is not an integer")
        if value < low:
            self.fail(f"{where}/{key}", f"{value} is less than {low}")
        return value

    def index(
        self, holder: dict[str, Any], key: str | int, where: str, target: str | int,
        required: bool = False,
    ) -> int | None:  # fmt: skip
        """holder[key] checked to be an index into `target` (a top-level array, or a count)."""
        if isinstance(holder, dict) and key not in holder:
            if required:
                self.fail(where, f"'{key}' is missing")
            return None
        value = holder[key]
        count = target if type(target) is int else self.counts[target]
        if type(value) is not int or not 0 <= value < count:
            name = "index" if isinstance(target, int) else f"index into /{target}"
            self.fail(f"{where}/{key}", f"{shown(value)} is not a valid {name} (0..{count - 1})")
        return value

    def indices(self, values: list, where: str, target: str) -> None:
        for i in range(len(values)):
            self.index(values, i, where, target)

    def string(self, holder: dict[str, Any], key: str, where: str, choices=None) -> str | None:
        value = holder.get(key)
        if key in holder and (not isinstance(value, str) or (choices and value not in choices)):
            allowed = ", ".join(shown(c) for c in choices) if choices else "the strings"
            self.fail(f"{where}/{key}", f"{shown(value)} is not one of {allowed}")
        return value

    def numbers(self, holder: dict[str, Any], key: str, where: str, size: int | None) -> None:
        values = holder.get(key)
        if key not in holder:
            return
        if not isinstance(values, list) or not all(map(_is_number, values)):
            self.fail(f"{where}/{key}", "is not an array of numbers")
        if size is not None and len(values) != size:
            self.fail(f"{where}/{key}", f"has {len(values)} numbers, not {size}")

    def top_level(self) -> None:
        """JSON types of the top-level properties, the asset version, the extensions
        required (every `extensions` object: `extension_objects`)."""
        doc = self.doc
        asset = self.obj(doc, "asset", "", required=True)
        version = asset.get("version")
        if not isinstance(version, str) or not version.startswith("2."):
            self.fail("/asset/version", f"{shown(version)}: only glTF 2.x is read")
        for name in TOP_LISTS:
            for i, item in enumerate(self.array(doc, name, "")):
                self.string(item, "name", f"/{name}/{i}")
        self.counts = {name: len(doc.get(name, [])) for name in TOP_LISTS}
        for name in ("extensionsUsed", "extensionsRequired"):
            self.array(doc, name, "", of=str)
        self.index(doc, "scene", "", "scenes")
        for i, name in enumerate(doc.get("extensionsRequired", [])):
            keepable = name in KEEPABLE_EXTENSIONS or name in COMPRESSED
            if not keepable and not name.startswith("KHR_materials_"):
                self.fail(f"/extensionsRequired/{i}", f"{name} is required but not supported")

    def extension_objects(self) -> None:
        """Every `extensions` of the document's glTF objects is an object of objects (the
        schema's extension.schema.json). What an extension object holds is its extension's
        (the ones read are checked by their readers), and `extras` are the application's:
        neither is looked into. glTF's arrays hold one kind, so an array of numbers or
        strings is not looked into either."""
        pending: list[tuple[Any, tuple]] = [(self.doc, ())]  # (value, its path of keys)
        while pending:
            value, path = pending.pop()
            named = type(value) is dict
            for key, item in value.items() if named else enumerate(value):
                if named and key == "extensions":
                    for name, body in self.obj(value, key, pointer(*path)).items():
                        if not isinstance(body, dict):
                            belongs = "where an extension object belongs"
                            self.fail(pointer(*path, key, name), f"{json_kind(body)} {belongs}")
                kind = type(item)
                nested = kind is dict or (kind is list and item and type(item[0]) in (dict, list))
                if nested and key not in ("extras", "extensions"):
                    pending.append((item, (*path, key)))

    def buffers(self) -> None:
        for i, buffer in enumerate(self.items("buffers")):
            where = f"/buffers/{i}"
            self.integer(buffer, "byteLength", where, low=1, required=True)
            self.string(buffer, "uri", where)

    def buffer_views(self) -> None:
        buffers = self.items("buffers")
        for i, view in enumerate(self.items("bufferViews")):
            where = f"/bufferViews/{i}"
            buffer = buffers[self.index(view, "buffer", where, "buffers", required=True)]
            offset = self.integer(view, "byteOffset", where) or 0
            length = self.integer(view, "byteLength", where, low=1, required=True)
            if offset + length > buffer["byteLength"]:
                self.fail(where, f"bytes {offset}..{offset + length} run past its buffer's "
                          f"byteLength {buffer['byteLength']}")  # fmt: skip
            stride = self.integer(view, "byteStride", where, low=4)
            if stride is not None and (stride > 252 or stride % 4):
                self.fail(f"{where}/byteStride", f"{stride} is not a multiple of 4 in 4..252")

    def _span(self, where: str, view_index: int, offset: int, count: int, size: int, item: int,
              stride: int | None = None) -> None:  # fmt: skip
        """Elements of `size` bytes (components of `item`) inside their bufferView, aligned."""
        view = self.items("bufferViews")[view_index]
        step = stride or size
        if (view.get("byteOffset", 0) + offset) % item:
            self.fail(where, f"byteOffset {offset} is not aligned to its {item}-byte components")
        end = offset + step * (count - 1) + size
        if end > view["byteLength"]:
            self.fail(where, f"data ends at byte {end}, past bufferView {view_index}'s "
                      f"byteLength {view['byteLength']}")  # fmt: skip

    def accessors(self) -> None:
        for i, accessor in enumerate(self.items("accessors")):
            where = f"/accessors/{i}"
            kind = accessor.get("componentType")
            if not _is_int(kind) or kind not in COMPONENT_DTYPES:
                self.fail(f"{where}/componentType", f"{shown(kind)} is not a component type")
            self.string(accessor, "type", where, tuple(TYPE_COMPONENTS))
            if "type" not in accessor:
                self.fail(where, "'type' is missing")
            count = self.integer(accessor, "count", where, low=1, required=True)
            offset = self.integer(accessor, "byteOffset", where) or 0
            components = TYPE_COMPONENTS[accessor["type"]]
            for key in ("min", "max"):
                self.numbers(accessor, key, where, components)
            if not isinstance(accessor.get("normalized", False), bool):
                self.fail(f"{where}/normalized", "is not a boolean")
            size, item = element_size(accessor), COMPONENT_DTYPES[kind].itemsize
            view = self.index(accessor, "bufferView", where, "bufferViews")
            if view is not None:
                stride = self.items("bufferViews")[view].get("byteStride")
                if stride is not None and stride < size:
                    self.fail(where, f"byteStride {stride} of bufferView {view} is less than "
                              f"the {size}-byte element")  # fmt: skip
                self._span(where, view, offset, count, size, item, stride)
            sparse = self.obj(accessor, "sparse", where)
            if sparse is not None:
                self._sparse(f"{where}/sparse", sparse, count, size, item)

    def _sparse(self, where: str, sparse: dict[str, Any], count: int, size: int, item: int) -> None:
        n = self.integer(sparse, "count", where, low=1, required=True)
        if n > count:
            self.fail(f"{where}/count", f"{n} is more than the accessor's count {count}")
        indices = self.obj(sparse, "indices", where, required=True)
        values = self.obj(sparse, "values", where, required=True)
        kind = indices.get("componentType")
        if not _is_int(kind) or kind not in INDEX_TYPES:
            problem = f"{shown(kind)} is not an unsigned integer type"
            self.fail(f"{where}/indices/componentType", problem)
        for part, body, length, unit in (
            ("indices", indices, COMPONENT_DTYPES[kind].itemsize, COMPONENT_DTYPES[kind].itemsize),
            ("values", values, size, item),
        ):
            view = self.index(body, "bufferView", f"{where}/{part}", "bufferViews", required=True)
            offset = self.integer(body, "byteOffset", f"{where}/{part}") or 0
            if "byteStride" in self.items("bufferViews")[view]:
                self.fail(f"{where}/{part}", f"bufferView {view} of sparse data has a byteStride")
            self._span(f"{where}/{part}", view, offset, n, length, unit)

    def meshes(self) -> None:
        for i, mesh in enumerate(self.items("meshes")):
            where = f"/meshes/{i}"
            primitives = self.array(mesh, "primitives", where)
            if not primitives:
                self.fail(f"{where}/primitives", "a mesh needs at least one primitive")
            for j, primitive in enumerate(primitives):
                at = f"{where}/primitives/{j}"
                attributes = self.obj(primitive, "attributes", at, required=True)
                for name in attributes:
                    self.index(attributes, name, f"{at}/attributes", "accessors")
                self.index(primitive, "indices", at, "accessors")
                self.index(primitive, "material", at, "materials")
                mode = self.integer(primitive, "mode", at)
                if mode is not None and mode > 6:
                    self.fail(f"{at}/mode", f"{mode} is not a primitive mode (0..6)")
                for k, target in enumerate(self.array(primitive, "targets", at)):
                    for name in target:
                        self.index(target, name, f"{at}/targets/{k}", "accessors")
            self.numbers(mesh, "weights", where, None)

    def nodes(self) -> None:
        for i, node in enumerate(self.items("nodes")):
            where = f"/nodes/{i}"
            self.indices(self.array(node, "children", where, of=None), f"{where}/children", "nodes")
            for key, target in (("camera", "cameras"), ("skin", "skins"), ("mesh", "meshes")):
                self.index(node, key, where, target)
            for key, size in VECTORS.items():
                self.numbers(node, key, where, size)
            if "rotation" in node:
                length = sum(float(x) * float(x) for x in node["rotation"])  # inf: overflow
                if length < 1e-12:
                    self.fail(f"{where}/rotation", "is the zero quaternion (not a rotation)")
                if length == float("inf"):
                    self.fail(f"{where}/rotation", "values too large to measure")
            self.numbers(node, "weights", where, None)
            instancing = node.get("extensions", {}).get("EXT_mesh_gpu_instancing")
            at = f"{where}/extensions/EXT_mesh_gpu_instancing"
            attributes = self.obj(instancing, "attributes", at) if instancing is not None else None
            for name in attributes or {}:
                self.index(attributes, name, f"{at}/attributes", "accessors")
        for i, skin in enumerate(self.items("skins")):
            where = f"/skins/{i}"
            joints = self.array(skin, "joints", where, of=None)
            if not joints:
                self.fail(f"{where}/joints", "a skin needs at least one joint")
            self.indices(joints, f"{where}/joints", "nodes")
            self.index(skin, "skeleton", where, "nodes")
            self.index(skin, "inverseBindMatrices", where, "accessors")
        for i, scene in enumerate(self.items("scenes")):
            where = f"/scenes/{i}"
            self.indices(self.array(scene, "nodes", where, of=None), f"{where}/nodes", "nodes")

    def animations(self) -> None:
        for i, animation in enumerate(self.items("animations")):
            where = f"/animations/{i}"
            samplers = self.array(animation, "samplers", where)
            for j, sampler in enumerate(samplers):
                at = f"{where}/samplers/{j}"
                self.index(sampler, "input", at, "accessors", required=True)
                self.index(sampler, "output", at, "accessors", required=True)
                self.string(sampler, "interpolation", at, INTERPOLATIONS)
            for j, channel in enumerate(self.array(animation, "channels", where)):
                at = f"{where}/channels/{j}"
                self.index(channel, "sampler", at, len(samplers), required=True)
                target = self.obj(channel, "target", at, required=True)
                self.index(target, "node", f"{at}/target", "nodes")
                if "path" not in target:
                    self.fail(f"{at}/target", "'path' is missing")
                self.string(target, "path", f"{at}/target", PATHS)

    def images_and_textures(self) -> None:
        for i, image in enumerate(self.items("images")):
            where = f"/images/{i}"
            self.index(image, "bufferView", where, "bufferViews")
            uri = self.string(image, "uri", where)
            if uri is not None and uri.startswith("data:"):
                mime = uri[5:].partition(",")[0].split(";")[0].strip().lower()
                if mime not in IMAGE_TYPES:
                    self.fail(f"{where}/uri", f"data URI type {mime!r} is not an image type")
            elif uri is not None:
                confined_file(self.path, self.path.parent, uri, f"{where}/uri")
        for i, texture in enumerate(self.items("textures")):
            self.index(texture, "sampler", f"/textures/{i}", "samplers")
            self.index(texture, "source", f"/textures/{i}", "images")
        for i, material in enumerate(self.items("materials")):
            where = f"/materials/{i}"
            pbr = self.obj(material, "pbrMetallicRoughness", where) or {}
            slots = [(pbr, key, f"{where}/pbrMetallicRoughness") for key in TEXTURE_SLOTS]
            slots += [(material, key, where) for key in ("normalTexture", "occlusionTexture")]
            for holder, key, at in [*slots, (material, "emissiveTexture", where)]:
                info = self.obj(holder, key, at)
                if info is not None:
                    self.index(info, "index", f"{at}/{key}", "textures", required=True)


def check_document(path: Path, doc: dict[str, Any], text: bytes | None = None) -> None:
    """Refuse (AssetError with a JSON pointer) a document the tool cannot read safely.
    `text`: its JSON text, when the caller has it; the walk over every `extensions` is
    skipped when the text names none (no "extensions", and no \\u escape that could spell it)."""
    check = _Check(path, doc)
    if text is None or b"extensions" in text or b"\\u" in text:
        check.extension_objects()
    check.top_level()
    check.buffers()
    check.buffer_views()
    check.accessors()
    check.meshes()
    check.nodes()
    check.animations()
    check.images_and_textures()
    meshopt.check_views(check)
    draco.check_primitives(check)
