"""`python -m gltf_framecull` runs the command line."""

import sys

from .shell.cli import main

sys.exit(main())
