"""Markdown tables of computed values, for the chapters' outputs.

myst-nb parses a cell's ``text/markdown`` output as MyST (``nb_render_markdown_format``
in ``_config.yml``), so a table built here is a real table in the book and in JupyterLab.
"""

from __future__ import annotations

import numpy as np

__all__ = ["md_table"]


def _cell(v, fmt: str) -> str:
    if v is None:
        return "-"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, float) or hasattr(v, "__float__"):
        return format(float(v), fmt)
    return str(v)


def md_table(header, rows, *, fmt: str = ".4g"):
    """A Markdown table (IPython ``Markdown``) of computed values.

    ``header``: the column titles; ``rows``: sequences of cells, one per column.
    Numbers are formatted with ``fmt`` (integers as integers), booleans as yes/no,
    None as a dash, strings as they are."""
    from IPython.display import Markdown

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(v, fmt) for v in row) + " |" for row in rows]
    return Markdown("\n".join(lines))
