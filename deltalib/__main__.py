"""``python -m deltalib``: the command line of :mod:`deltalib.cli`."""

import sys

from .cli import main

sys.exit(main())
