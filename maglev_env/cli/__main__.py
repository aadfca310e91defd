"""``python -m maglev_env.cli``: the ``maglev`` command."""

import sys

from maglev_env.cli import main

sys.exit(main())
