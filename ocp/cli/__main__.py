"""``python -m ocp.cli``: the ``reorient`` command."""

import sys

from ocp.cli import main

sys.exit(main())
