"""What a long design run keeps and shows: its checkpoint, tied to the run, and its
progress bars.

:func:`as_checkpoint` keys a :class:`deltalib.checkpoint.Checkpoint` to everything the
saved state depends on (the config but its ``[limits]``, the backend, the versions of
deltalib, pymoo and numpy), so that a checkpoint written for another run is refused;
:func:`bars` gives ``progress=True`` its tqdm.auto bars (:data:`STAGES`: Level 1's
generations, Level 2's members).
"""

from __future__ import annotations

import os

import numpy as np

from . import backend as _backend
from .checkpoint import Checkpoint
from .config import DesignConfig

__all__ = ["STAGES", "bars", "as_checkpoint"]


def bars(stages: dict):
    """``progress=True``: one tqdm.auto bar per stage (a widget in a notebook, text on a
    terminal).  ``stages``: stage -> (description, unit).  Returns ``(callback, close)``.

    While the static book is built (``DELTALIB_BOOK_BUILD=1``) there are no bars: a
    widget would be saved into a page that has no kernel to move it."""
    if os.environ.get("DELTALIB_BOOK_BUILD", "0") not in ("", "0"):
        return (lambda stage, i, n: None), (lambda: None)
    from tqdm.auto import tqdm  # only when a bar is asked for: it probes for a notebook

    shown: dict = {}

    def callback(stage, i, n):
        if stage not in shown:
            desc, unit = stages[stage]
            shown[stage] = tqdm(total=n, desc=desc, unit=unit)
        bar = shown[stage]
        bar.update(i - bar.n)
        if i >= n:
            bar.close()

    def close():
        for bar in shown.values():
            bar.close()

    return callback, close


#: The stages of a design: stage -> (description, unit) of its bar.
STAGES = {"level1": ("Level 1 (NSGA-II)", "gen"), "level2": ("Level 2 (Brent)", "member")}


def as_checkpoint(checkpoint, config: DesignConfig, backend: str):
    """A :class:`deltalib.checkpoint.Checkpoint` for ``checkpoint`` (a path, or one already),
    keyed to the config, the backend and the versions the saved state depends on."""
    if checkpoint is None or isinstance(checkpoint, Checkpoint):
        return checkpoint
    import pymoo

    from . import __version__

    settings = config.as_dict()
    settings.pop("limits", None)  # the memory limit does not change the result
    key = {"config": settings, "backend": _backend.select(backend), "deltalib": __version__,
           "pymoo": pymoo.__version__, "numpy": np.__version__}
    return Checkpoint(checkpoint, key)
