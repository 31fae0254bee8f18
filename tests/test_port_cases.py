"""The random cases that hold the book's JavaScript port to deltalib (deltalib.book.port_cases).

The browser test runs these cases through ``window.deltalib``; here we check, without a
browser, that the cases are what they claim: at least 1,000, reproducible, every kind
and refusals among them, answered as the command line answers them, and that the
agreement rule flags a wrong answer.
"""

from __future__ import annotations

import copy
import json
from collections import Counter

import numpy as np
import pytest

from deltalib import cli
from deltalib.book import port_cases
from deltalib.geometry import E, Geometry
from deltalib.workspace import h


@pytest.fixture(scope="module")
def cases():
    return port_cases.generate()


def test_at_least_1000_cases_of_every_kind_with_refusals(cases):
    assert len(cases) >= 1000
    kinds = Counter(c["fn"] for c in cases)
    assert set(kinds) == {"ik", "fk", "workspace", "stiffness", "error", "level2"}
    refused = Counter(c["fn"] for c in cases if "error" in c)
    assert set(refused) == set(kinds), f"every function needs refusals too: {refused}"
    assert all(("expect" in c) != ("error" in c) for c in cases)
    json.dumps(cases)  # JSON-ready for the page


def test_reproducible_from_the_seed(cases):
    again = port_cases.generate(seed=2026)
    assert again == cases
    assert port_cases.generate(n=20, seed=7) != port_cases.generate(n=20, seed=8)


def test_workspace_cases_include_both_answers_and_the_boundary(cases):
    ws = [c for c in cases if c["fn"] == "workspace" and "expect" in c]
    pairs = Counter((c["expect"]["corners_inside"], c["expect"]["box_inside"]) for c in ws)
    assert pairs[(True, True)] and pairs[(False, False)] and pairs[(True, False)], pairs
    near = [c for c in ws if abs(c["meta"]["worst_h"]) / c["meta"]["scale"] < port_cases.NEAR_BOUNDARY]
    assert {c["expect"]["box_inside"] for c in near} == {True, False}


@pytest.mark.parametrize("index", [0, 5, 250, 400, 520, 700, 930, 960])
def test_answers_are_the_command_lines(cases, index, capsys):
    """The recorded answer is what ``python -m deltalib ... --json`` prints."""
    case = cases[index]
    G, args = case["args"][0], case["args"]
    argv = [case["fn"], "--a", repr(G["a"]), "--b", repr(G["b"]), "--R", repr(G["R"]), "--r", repr(G["r"]), "--json"]
    join = lambda v: ",".join(repr(float(x)) for x in v)  # noqa: E731
    fn = case["fn"]
    if fn in ("ik", "stiffness", "error"):
        argv += ["--point", join(args[1])]
    if fn == "fk":
        argv += ["--theta-deg", join(args[1])]
    if fn == "stiffness":
        argv += ["--k", repr(args[2])]
    if fn == "error":
        argv += ["--eps-deg", repr(args[2])]
    if fn == "workspace":
        argv += ["--box", join(args[1])] + ([] if args[2] is None else ["--center", join(args[2])])
    if fn == "level2":
        opts = args[3]
        argv += ["--box", join(args[1]), "--accuracy", join(args[2]),
                 "--grid", ",".join(str(k) for k in opts["grid"]), "--eps-deg", join(opts["eps_deg"])]
    status = cli.main(argv)
    out, err = capsys.readouterr()
    if "error" in case:
        assert status == 2 and case["error"] in err
    else:
        assert status == 0 and json.loads(out) == case["expect"]


def test_answers_hold_independently(cases):
    """ik answers close every leg (|C_i - B_i| = b); workspace outside points are outside W."""
    checked = 0
    for c in cases:
        if "expect" not in c:
            continue
        g = Geometry(**c["args"][0])
        if c["fn"] == "ik":
            th = np.radians(c["expect"]["theta_deg"])
            B = g.R * E + g.a * (np.cos(th)[:, None] * E + np.sin(th)[:, None] * [0.0, 0.0, 1.0])
            C = np.asarray(c["args"][1]) + g.r * E
            assert np.allclose(np.linalg.norm(C - B, axis=1), g.b, rtol=1e-10)
            checked += 1
        if c["fn"] == "workspace" and c["expect"]["outside_point"] is not None:
            assert h(g, c["expect"]["outside_point"]).max() > 0
    assert checked > 100


def test_agree_accepts_deltalib_itself_and_flags_wrong_answers(cases):
    for c in cases:
        got = {"error": c["error"]} if "error" in c else {"value": c["expect"]}
        assert port_cases.agree(c, got) is None
    ik = next(c for c in cases if c["fn"] == "ik" and "expect" in c)
    bad = copy.deepcopy(ik["expect"])
    bad["theta_deg"][0] += 1e-7 * max(abs(t) for t in bad["theta_deg"])
    assert "relative" in port_cases.agree(ik, {"value": bad})
    assert "refuses" in port_cases.agree(ik, {"error": "no"})
    refused = next(c for c in cases if "error" in c)
    assert "refuses" in port_cases.agree(refused, {"value": {}})
    err = next(c for c in cases if c["fn"] == "error" and "expect" in c)
    ok = dict(err["expect"], dx=err["expect"]["dx"] * (1 + 1e-8))
    assert port_cases.agree(err, {"value": ok}) is None  # within 1e-6
    worse = dict(err["expect"], dx=err["expect"]["dx"] + 1e-5 * err["expect"]["overall"])
    assert port_cases.agree(err, {"value": worse}) is not None
    lv = next(c for c in cases if c["fn"] == "level2" and "expect" in c)
    nulls = dict(lv["expect"], roots_deg=[None, None, None])
    assert port_cases.agree(lv, {"value": nulls}) is not None


def test_agree_on_the_workspace_band(cases):
    far = next(c for c in cases if c["fn"] == "workspace" and "expect" in c
               and abs(c["meta"]["worst_h"]) / c["meta"]["scale"] > 1e-3 and c["expect"]["box_inside"])
    flipped = dict(far["expect"], box_inside=False, outside_point=[0.0, 0.0, 0.0])
    assert "band" in port_cases.agree(far, {"value": flipped})
    inside_missing_point = dict(far["expect"], outside_point=[1.0, 2.0, 3.0])
    assert "outside_point" in port_cases.agree(far, {"value": inside_missing_point})
    out = next(c for c in cases if c["fn"] == "workspace" and "expect" in c and not c["expect"]["box_inside"])
    centre = out["args"][2] or Geometry(**out["args"][0]).home.tolist()
    inside_point = dict(out["expect"], outside_point=list(centre))
    msg = port_cases.agree(out, {"value": inside_point})
    assert msg is not None and ("inside W" in msg or "not in the box" in msg)
