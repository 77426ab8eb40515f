"""The tool's version: written into every output's record (gltf/record.py)."""

__version__ = "0.1.0"
