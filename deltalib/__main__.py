"""``python -m deltalib``: the command line (:mod:`deltalib.entry`, :mod:`deltalib.cli`)."""

import sys

from .entry import main

sys.exit(main())
