"""pytest set-up for the notebooks: pytest loads this file only when it collects
``notebooks/`` (``pytest --nbmake notebooks``), so the unit tests run unpatched.

nbmake executes the notebooks with nbclient in the pytest process: apply the
kernel-reply polling fix of ``book/_ext/zmq_poll.py`` there, as the book build does.
"""

import importlib.util
from pathlib import Path

_PATH = Path(__file__).resolve().parents[1] / "book" / "_ext" / "zmq_poll.py"
_spec = importlib.util.spec_from_file_location("zmq_poll", _PATH)
zmq_poll = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(zmq_poll)
zmq_poll.apply()
