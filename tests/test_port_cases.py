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
    assert set(kinds) == {"ik", "fk", "workspace", "stiffness", "error", "level2", "builtFk", "tolerance",
                          "klipperConfig", "klipperFk", "klipperIk", "klipperError"}
    assert kinds["builtFk"] >= 100 and kinds["tolerance"] >= 100
    assert min(kinds[k] for k in port_cases.KLIPPER_KINDS) >= 40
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
        if "expect" not in c or c["fn"].startswith("klipper"):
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


def test_tolerance_cases_came_after_the_others_from_their_own_stream(cases):
    """Adding the tolerance functions left the earlier cases as they were."""
    first = [c["fn"] for c in cases]
    k = first.index("builtFk")
    last = first.index("klipperConfig")
    assert set(first[k:last]) == {"builtFk", "tolerance"} and "builtFk" not in first[:k]
    assert set(first[last:]) == set(port_cases.KLIPPER_KINDS)
    tol = [c for c in cases if c["fn"] == "tolerance" and "expect" in c]
    assert {c["expect"]["vertices"] for c in tol} >= {2**12, 2**15, 2**18}
    assert sum("error" in c for c in cases if c["fn"] == "tolerance") >= 10
    assert sum("error" in c for c in cases if c["fn"] == "builtFk") >= 5


def test_built_fk_answers_close_every_built_leg(cases):
    """The built point lies on each built leg's sphere |P - S_i| = b_i, with S_i written
    out here from the model's definition (not deltalib.tolerance's arithmetic)."""
    checked = 0
    for c in cases:
        if c["fn"] != "builtFk" or "expect" not in c:
            continue
        G, th_deg, q, ref = c["args"]
        q = np.asarray(q, float)
        th = np.radians(th_deg) + np.radians(q[15:18])
        P = np.asarray(c["expect"]["point"])
        for i in range(3):
            phi = np.radians(120.0 * i)
            dphi = np.radians(q[12 + i])
            e = np.array([np.cos(phi + dphi), np.sin(phi + dphi), 0.0])
            E_i = np.array([np.cos(phi), np.sin(phi), 0.0])
            a, b, R, r = G["a"] + q[i], G["b"] + q[3 + i], G["R"] + q[6 + i], G["r"] + q[9 + i]
            S = (R + a * np.cos(th[i])) * e + a * np.sin(th[i]) * np.array([0, 0, 1.0]) - r * E_i
            assert np.linalg.norm(P - S) == pytest.approx(b, rel=1e-10)
        checked += 1
    assert checked >= 90


def test_tolerance_answers_hold_independently(cases):
    """The linear estimate is the first-order maximum from finite-difference sensitivities;
    the worst case bounds every vertex sampled at random and is reached at one of them
    within the first-order vertices' reach (it is at least the largest of those)."""
    from itertools import product

    from deltalib import tolerance as tl

    rng = np.random.default_rng(5)
    tol_cases = [c for c in cases if c["fn"] == "tolerance" and "expect" in c]
    for c in tol_cases[:: max(1, len(tol_cases) // 6)]:
        G, P, T, A, eps = c["args"]
        g = Geometry(**G)
        t = tl.tolerance_vector(T, np.radians(A), np.radians(eps))[tl.CLASSIC]  # the port's 18
        # central differences of the pose error, column by column
        S = np.zeros((3, 18))
        for j in range(18):
            dq = np.zeros(18)
            dq[j] = 1e-6 * (1.0 if j < 12 else 1e-2)
            S[:, j] = (tl.pose_error(g, P, tl.from_classic(dq)) - tl.pose_error(g, P, tl.from_classic(-dq))) / (2 * dq[j])
        per_axis = np.abs(S) @ t
        lin = c["expect"]["linear"]
        assert [lin["dx"], lin["dy"], lin["dz"]] == pytest.approx(per_axis, rel=1e-5, abs=1e-12)
        wc = c["expect"]["worst_case"]
        active = np.flatnonzero(t)
        signs = rng.choice([-1.0, 1.0], size=(400, len(active)))
        q = np.zeros((400, 18))
        q[:, active] = signs * t[active]
        e = tl.pose_error(g, P, tl.from_classic(q))
        assert np.abs(e).max(axis=0).tolist() <= [wc["dx"] * (1 + 1e-12), wc["dy"] * (1 + 1e-12), wc["dz"] * (1 + 1e-12)]
        assert np.linalg.norm(e, axis=1).max() <= wc["overall"] * (1 + 1e-12)
        # the first-order vertices: each leg's parameters pushing its effective length one way
        best = 0.0
        for s in product((1.0, -1.0), repeat=3):
            qv = np.zeros(18)
            for j in active:
                qv[j] = s[j % 3] * np.sign(S[:, j] @ S[:, 3 + j % 3]) * t[j]  # sign of k_j: db_i has k = 1
            best = max(best, float(np.linalg.norm(tl.pose_error(g, P, tl.from_classic(qv)))))
        assert wc["overall"] >= best * (1 - 1e-9)


def test_agree_flags_wrong_tolerance_answers(cases):
    bf = next(c for c in cases if c["fn"] == "builtFk" and "expect" in c)
    moved = {"point": [v + 1e-5 * max(abs(x) for x in bf["expect"]["point"]) for v in bf["expect"]["point"]]}
    assert "relative" in port_cases.agree(bf, {"value": moved})
    tc = next(c for c in cases if c["fn"] == "tolerance" and "expect" in c and c["expect"]["worst_case"]["overall"] > 0)
    assert port_cases.agree(tc, {"value": tc["expect"]}) is None
    worse = copy.deepcopy(tc["expect"])
    worse["worst_case"]["dx"] += 1e-5 * worse["worst_case"]["overall"]
    assert "relative" in port_cases.agree(tc, {"value": worse})
    fewer = dict(tc["expect"], vertices=tc["expect"]["vertices"] // 2)
    assert "vertices" in port_cases.agree(tc, {"value": fewer})


def test_klipper_cases_hold_against_klippers_own_kinematics(cases):
    """The Klipper cases' answers against Klipper's kinematics re-derived in
    test_firmware.py (elbows and the spheres below them, in Klipper's frame)."""
    from test_firmware import klipper_fk, klipper_ik

    from deltalib.firmware import klipper

    kinds = Counter(c["fn"] for c in cases if c["fn"].startswith("klipper") and "error" in c)
    assert kinds["klipperConfig"] >= 9 and kinds["klipperFk"] >= 1 and kinds["klipperError"] >= 1, kinds
    checked = 0
    for c in cases:
        if c["fn"] not in ("klipperFk", "klipperIk") or "expect" not in c:
            continue
        p = klipper.parameters(klipper.parse(c["args"][0]))
        cfg = {"SR": p["shoulder_radius"], "SH": p["shoulder_height"], "ua": p["upper_arm_length"],
               "la": p["lower_arm_length"], "angle": p["angle"]}
        if c["fn"] == "klipperFk":
            assert np.max(np.abs(np.array(c["expect"]["point"]) - klipper_fk(cfg, np.radians(c["args"][1])))) <= 1e-9
        else:
            assert np.max(np.abs(np.radians(c["expect"]["theta_deg"]) - klipper_ik(cfg, c["args"][1]))) <= 1e-9
        checked += 1
    assert checked >= 60
