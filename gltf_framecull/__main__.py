"""`python -m gltf_framecull` runs the command line."""

from .shell.entry import console

console()
