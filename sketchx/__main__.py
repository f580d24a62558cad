"""``python -m sketchx ARGS`` is ``sketchx ARGS``."""
import sys

from sketchx.cli import main

sys.exit(main())
