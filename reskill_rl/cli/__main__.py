"""``python -m reskill_rl.cli``: the ``reskill`` command."""

import sys

from reskill_rl.cli import main

sys.exit(main())
