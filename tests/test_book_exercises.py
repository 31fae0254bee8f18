"""The exercises' check and the prose helper of deltalib.book."""

from __future__ import annotations

import numpy as np
import pytest

from deltalib.book.exercises import NotYet, check
from deltalib.book.glue import Text, prose


def test_check_accepts_an_answer_within_tolerance(capsys):
    assert check("2.1", 1.0 + 1e-9, 1.0, rtol=1e-6) is None
    assert "Exercise 2.1: correct" in capsys.readouterr().out


@pytest.mark.parametrize("answer, expected, match", [
    (1.1, 1.0, "off by 0.1"),
    ([1.0, 2.5], [1.0, 2.0], r"component 1"),
    ([1.0, 2.0], 1.0, "shape"),
    (None, 1.0, "no answer yet"),
    (..., 1.0, "no answer yet"),
    (float("nan"), 1.0, "NaN"),
    ("abc", 1.0, "number"),
])
def test_check_refuses_a_wrong_or_missing_answer(answer, expected, match):
    with pytest.raises(NotYet, match=match):
        check("2.1", answer, expected, rtol=1e-6)


def test_check_does_not_give_the_answer_away():
    with pytest.raises(NotYet) as info:
        check("3.2", 12.0, 17.123456)
    assert "17.12" not in str(info.value)


def test_prose_sets_formatted_text_in_the_namespace():
    ns = {"eps": 0.0864123}
    out = prose(ns, eps_txt=(np.float64(0.0864123), ".4f"), n=(np.int64(20), "d"),
                word="inside")
    assert out is None
    assert ns["eps_txt"] == "0.0864" and repr(ns["eps_txt"]) == "0.0864"
    assert isinstance(ns["n"], Text) and ns["n"] == "20" and ns["word"] == "inside"
    assert {k: ns[k] for k in ("eps_txt", "n", "word")} == {"eps_txt": "0.0864", "n": "20", "word": "inside"}


def test_prose_never_replaces_a_computed_value():
    ns = {"eps": 0.0864}
    with pytest.raises(ValueError, match="'eps'"):
        prose(ns, eps=(0.0864, ".3f"), other=(1.0, ".1f"))
    assert ns == {"eps": 0.0864}  # nothing set


def test_prose_refuses_what_it_cannot_format():
    with pytest.raises(TypeError):
        prose({}, x=(np.array([1.0, 2.0]), ".2f"))
    with pytest.raises(TypeError):
        prose({}, x=(1.0, 2, 3))


def test_numbered_table_has_caption_name_and_both_forms():
    from deltalib.book.tables import Table, md_table

    t = md_table(["a", "b"], [[1, 0.123456], [True, None]], caption="Two rows.",
                 name="tbl-two")
    assert isinstance(t, Table)
    md = t._repr_markdown_()
    assert md.startswith("```{table} Two rows.\n:name: tbl-two\n") and md.endswith("```")
    assert "| 1 | 0.1235 |" in md and "| yes | - |" in md
    assert "<caption>Two rows.</caption>" in t._repr_html_() and "<td>0.1235</td>" in t._repr_html_()
    with pytest.raises(ValueError, match="caption and a name"):
        md_table(["a"], [[1]], caption="only a caption")
    # a cross-reference in the caption leaves the table without a label in the book
    # (Sphinx then reports the table's own {numref} as undefined): refused by name
    with pytest.raises(ValueError, match="caption of tbl-ref holds a role"):
        md_table(["a"], [[1]], caption="Beside {numref}`tbl-two`.", name="tbl-ref")
    assert md_table(["a"], [[1]], caption="Math $W_P$ and `code`.", name="tbl-m").caption
    # a | inside a cell would end it ("exactly one table expected", and no label)
    piped = md_table(["worst |e| (cm)", "b"], [["x|y", 1]], caption="Pipes.", name="tbl-p")
    body = piped._repr_markdown_().splitlines()[3:-1]
    assert body[0] == "| worst \\|e\\| (cm) | b |" and body[2] == "| x\\|y | 1 |"
    assert [len(line.replace("\\|", "").split("|")) for line in body] == [4, 4, 4]
    assert "<th>worst |e| (cm)</th>" in piped._repr_html_()
    assert "worst \\|e\\|" in md_table(["worst |e|"], [[1]]).data
