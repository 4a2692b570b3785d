"""``python -m designrl``: the same as the ``designrl`` command."""

import sys

from designrl.apps.cli import main

sys.exit(main())
