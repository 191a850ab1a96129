"""``python -m terrain_jump.cli ...``: the same as the ``terrain-jump`` command."""

import sys

from terrain_jump.cli.main import main

sys.exit(main())
