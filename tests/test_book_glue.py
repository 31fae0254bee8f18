"""The book's glue helper and tables: plain values that myst-nb's {glue:text} can format."""

from __future__ import annotations

import numpy as np
import pytest

from deltalib.book.glue import glue_many, plain
from deltalib.book.tables import md_table


@pytest.mark.parametrize("value, kind, expected", [
    (np.float64(0.123456789), float, 0.123456789),
    (np.float32(0.5), float, 0.5),
    (np.int64(256000), int, 256000),
    (np.uint8(7), int, 7),
    (np.bool_(True), bool, True),
    (np.array(2.5), float, 2.5),
    (np.str_("inside"), str, "inside"),
    (3, int, 3),
    (1.25, float, 1.25),
    (False, bool, False),
    ("yes", str, "yes"),
])
def test_plain_gives_the_python_value(value, kind, expected):
    out = plain(value)
    assert type(out) is kind and out == expected


@pytest.mark.parametrize("value", [np.array([1.0, 2.0]), [1, 2], None, 1 + 2j])
def test_plain_refuses_what_the_text_cannot_format(value):
    with pytest.raises(TypeError, match="glue 'x'"):
        plain(value, "x")


@pytest.mark.parametrize("value, spec, text", [
    (np.float64(0.1309), ".3f", "0.131"),
    (np.float64(1.5e-7), ".1e", "1.5e-07"),
    (np.int64(256000), ",", "256,000"),
    (np.bool_(False), "", "False"),
    ("inside", "", "inside"),
])
def test_myst_nb_formats_the_glued_repr(value, spec, text):
    """myst-nb parses the text/plain repr of the glued value back before formatting it
    (numpy >= 2 writes np.float64(...), which it cannot parse)."""
    from myst_nb.core.variables import format_plain_text

    assert format_plain_text(repr(plain(value)), spec) == text
    if isinstance(value, np.generic) and spec in (".3f", ".1e", ","):
        with pytest.raises(ValueError):
            format_plain_text(repr(value), spec)


def test_glue_many_converts_everything_before_gluing(monkeypatch):
    import myst_nb

    calls = []
    monkeypatch.setattr(myst_nb, "glue", lambda name, value, display=True: calls.append((name, value, display)))
    glue_many(a=np.float64(0.5), b=np.int64(3), c="text")
    assert calls == [("a", 0.5, False), ("b", 3, False), ("c", "text", False)]
    assert [type(v) for _, v, _ in calls] == [float, int, str]
    calls.clear()
    with pytest.raises(TypeError, match="glue 'bad'"):
        glue_many(ok=1.0, bad=np.zeros(3))
    assert calls == []


def test_md_table_formats_cells():
    md = md_table(["name", "n", "x", "ok", "none"],
                  [["a", np.int64(3), np.float64(0.123456), np.bool_(True), None],
                   ["b", 4, 2.0, False, None]], fmt=".3g").data
    assert md.splitlines() == ["| name | n | x | ok | none |", "|---|---|---|---|---|",
                               "| a | 3 | 0.123 | yes | - |", "| b | 4 | 2 | no | - |"]
