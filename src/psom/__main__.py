"""``python -m psom ...`` is the ``psom`` command."""

import sys

from .cli import main

sys.exit(main())
