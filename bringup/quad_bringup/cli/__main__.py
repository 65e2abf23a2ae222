"""python -m quad_bringup.cli: the quad command."""
import sys

from . import main

sys.exit(main())
