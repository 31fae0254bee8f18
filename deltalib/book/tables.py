"""Markdown tables of computed values, for the chapters' outputs.

myst-nb parses a cell's ``text/markdown`` output as MyST (``nb_render_markdown_format``
in ``_config.yml``), so a table built here is a real table in the book and in JupyterLab.
"""

from __future__ import annotations

import re

import numpy as np

__all__ = ["md_table", "Table"]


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


class Table:
    """A numbered, captioned table of computed values.

    In the book its ``text/markdown`` form is chosen (``nb_mime_priority_overrides``
    in ``_config.yml``): a MyST ``{table}`` directive with the caption and ``:name:``,
    which Sphinx numbers (Table 2.1) and ``{numref}`` refers to.  In JupyterLab its
    ``text/html`` form shows the same table under its caption."""

    def __init__(self, header, body, caption: str, name: str) -> None:
        self.header, self.body, self.caption, self.name = list(header), body, caption, name

    def markdown(self) -> str:
        return _markdown(self.header, self.body)

    def _repr_markdown_(self) -> str:
        return (f"```{{table}} {self.caption}\n:name: {self.name}\n\n"
                f"{self.markdown()}\n```")

    def _repr_html_(self) -> str:
        import html

        head = "".join(f"<th>{html.escape(h)}</th>" for h in self.header)
        rows = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
                       for row in self.body)
        return (f"<table><caption>{html.escape(self.caption)}</caption>"
                f"<thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")


def md_table(header, rows, *, fmt: str = ".4g", caption: str | None = None,
             name: str | None = None):
    """A Markdown table of computed values.

    ``header``: the column titles; ``rows``: sequences of cells, one per column.
    Numbers are formatted with ``fmt`` (integers as integers), booleans as yes/no,
    None as a dash, strings as they are.

    With ``caption`` and ``name`` (a label such as ``tbl-ik-poses``) it is a numbered
    :class:`Table` that the text refers to by ``{numref}`tbl-ik-poses```; without,
    an IPython ``Markdown`` table."""
    from IPython.display import Markdown

    body = [[_cell(v, fmt) for v in row] for row in rows]
    if caption is not None or name is not None:
        if not caption or not name:
            raise ValueError("md_table: a numbered table needs both a caption and a name")
        if re.search(r"\{[a-z:]+\}`", caption):
            # Sphinx registers no label for a table whose caption holds a cross-reference
            raise ValueError(f"md_table: the caption of {name} holds a role ({caption!r}); "
                             "refer to other figures and tables in the text instead")
        return Table(header, body, caption, name)
    return Markdown(_markdown(header, body))


def _markdown(header, body) -> str:
    """The Markdown table; a ``|`` inside a cell (``|e|``) is escaped, since it would
    end the cell."""
    def row(cells):
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    return "\n".join([row(header), "|" + "---|" * len(header), *(row(r) for r in body)])
