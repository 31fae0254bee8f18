"""Glue of computed values into the book's text, as plain Python values.

A chapter states a number in its prose with myst-nb's ``{glue:text}`name:.4f``` role,
from a value the notebook glued.  myst-nb stores the value's ``text/plain`` repr and
parses it back (``ast.literal_eval``) before applying the format; numpy >= 2 writes its
scalars as ``np.float64(0.5)``, which does not parse.  :func:`glue` therefore converts a
numpy scalar (or 0-d array) to the Python ``float``, ``int`` or ``bool`` it holds and
glues that, without displaying it (``display=False``): the number appears only where the
text refers to it.  Anything other than a number, a bool or a string is refused, so that
every glued name can be formatted in the text.
"""

from __future__ import annotations

import numbers

import numpy as np

__all__ = ["plain", "glue", "glue_many"]


def plain(value, name: str = "value"):
    """``value`` as a plain Python bool, int, float or str.

    numpy scalars and 0-d arrays become the Python scalar they hold (``.item()``);
    Python numbers and strings are returned unchanged.  Raises ``TypeError`` for
    anything else (arrays, lists, None...), naming ``name`` and the value."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (bool, str)):
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    text = repr(value)
    text = text if len(text) <= 60 else text[:57] + "..."
    raise TypeError(f"glue {name!r}: expected a number, a bool or a string, got "
                    f"{type(value).__name__} {text}")


def glue(name: str, value) -> None:
    """Glue one value under ``name`` for ``{glue:text}`` in the text (not displayed)."""
    from myst_nb import glue as _glue

    _glue(name, plain(value, name), display=False)


def glue_many(**values) -> None:
    """Glue several values at once, one name per keyword (see :func:`glue`).

    All values are converted before any is glued, so a bad value glues nothing."""
    converted = {name: plain(v, name) for name, v in values.items()}
    from myst_nb import glue as _glue

    for name, v in converted.items():
        _glue(name, v, display=False)
