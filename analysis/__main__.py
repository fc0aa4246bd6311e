"""``python -m analysis SESSION_DIR...``: the same as ``psychoclick report``."""

import sys

from analysis.cli import main

sys.exit(main())
