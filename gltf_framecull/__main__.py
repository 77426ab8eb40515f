"""`python -m gltf_framecull` runs the command line."""

from .shell.cli import console

console()
