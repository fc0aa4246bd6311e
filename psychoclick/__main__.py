"""``python -m psychoclick``: the same as the ``psychoclick`` command."""

import sys

from psychoclick.cli.main import main

sys.exit(main())
