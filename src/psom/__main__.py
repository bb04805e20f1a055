"""``python -m psom ...`` is the ``psom`` command."""

import sys

from ._cli import main

if __name__ == "__main__":      # not on import (the docstring tests import every module)
    sys.exit(main())
