"""The presets reproduce their sources' numbers: ``deltalib robot --preset NAME --json``
against the values each source publishes (typed once, in deltalib.presets) through the
conversion formulas written here again (R = f / sqrt(12) for a triangle side f, Klipper's
R - r = shoulder_radius, ...); the ABB estimate re-derived from its stated method."""

from __future__ import annotations

import json
import math
import re
import statistics
from pathlib import Path

import numpy as np
import pytest

from deltalib import cli
from deltalib.presets import ABB_MARGINS, PRESETS, preset

ROOT = Path(__file__).resolve().parents[1]
S12 = math.sqrt(12.0)


def robot_json(capsys, name):
    rc = cli.main(["robot", "--preset", name, "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    return json.loads(out)


def legs(data, key):
    return [leg[key] for leg in data["legs"]]


def test_every_source_is_cited_in_the_books_references():
    bib = (ROOT / "book" / "references.bib").read_text(encoding="utf-8")
    keys = set(re.findall(r"^@\w+\{([^,]+),", bib, re.M))
    for p in PRESETS.values():
        assert p.source in keys, p.key
        assert p.stated or p.estimated, p.key


def test_gstar_is_the_thesis_drawing(capsys):
    d = robot_json(capsys, "gstar")
    assert d["unit"] == "cm" and d["frame"] == "thesis"
    for k, v in {"a": 39.9863, "b": 79.9235, "R": 10.0166, "r": 9.9834}.items():
        assert legs(d, k) == [v] * 3


def test_klipper_example(capsys):
    d = robot_json(capsys, "klipper-example")
    assert d["unit"] == "mm" and d["frame"] == "klipper"
    assert legs(d, "a") == [170.0] * 3 and legs(d, "b") == [320.0] * 3
    assert [R - r for R, r in zip(legs(d, "R"), legs(d, "r"))] == pytest.approx([33.9] * 3, abs=1e-12)
    m = d["machine"]
    assert m["frame"]["height"] == 412.9
    assert m["firmware"]["position_endstop"] == [252.0] * 3
    assert m["step_deg"] == pytest.approx(0.001963495 * 180 / math.pi, rel=1e-15)
    # the steppers at Klipper's default angles: stepper k is leg legs_of_actuators[k]
    phi = legs(d, "phi_deg")
    for k, alpha in enumerate((30.0, 150.0, 270.0)):
        leg = m["frame"]["legs_of_actuators"][k] - 1
        assert (phi[leg] - 90.0) % 360.0 == pytest.approx(alpha, abs=1e-12)


def test_firepick_delta_is_smoothiewares_defaults(capsys):
    d = robot_json(capsys, "firepick-delta")
    assert d["frame"] == "smoothieware"
    assert legs(d, "R") == pytest.approx([190.526 / S12] * 3, rel=1e-15)
    assert legs(d, "r") == pytest.approx([131.636 / S12] * 3, rel=1e-15)
    assert legs(d, "a") == [90.0] * 3 and legs(d, "b") == [270.0] * 3
    assert d["machine"]["frame"]["height"] == pytest.approx(290.7 - 30.5 - 15.0, abs=1e-12)
    assert "step_deg" not in d["machine"]


@pytest.mark.parametrize("name,f,e,rf,re_", [("deltax-s", 259.04, 120.0, 130.0, 315.0),
                                              ("deltax-v2", 260.0, 120.0, 120.0, 305.0),
                                              ("trossen-tutorial", 457.3, 115.0, 112.0, 232.0)])
def test_trossen_geometry_presets(capsys, name, f, e, rf, re_):
    d = robot_json(capsys, name)
    assert d["frame"] == "trossen" and d["machine"]["frame"]["height"] == 0.0
    assert legs(d, "R") == pytest.approx([f / S12] * 3, rel=1e-15)
    assert legs(d, "r") == pytest.approx([e / S12] * 3, rel=1e-15)
    assert legs(d, "a") == [rf] * 3 and legs(d, "b") == [re_] * 3
    if name.startswith("deltax"):
        assert d["machine"]["step_deg"] == pytest.approx(360.0 / 9600, rel=1e-15)
    # the Trossen frame: the base joints' plane is z = 0 and the effector below it
    assert d["machine"]["home"][2] < 0


def _ratios():
    """b/a and (R - r)/a of the five rotary presets, r/a of the four that state r."""
    pub = {k: PRESETS[k].published for k in ("klipper-example", "firepick-delta", "deltax-s", "deltax-v2",
                                             "trossen-tutorial")}
    k = pub["klipper-example"]
    ba = [k["lower_arm_length"] / k["upper_arm_length"]]
    da = [k["shoulder_radius"] / k["upper_arm_length"]]
    ra = []
    for name in ("firepick-delta", "deltax-s", "deltax-v2", "trossen-tutorial"):
        p = pub[name]
        e, f, rf, re_ = (p["delta_e"], p["delta_f"], p["delta_rf"], p["delta_re"]) if "delta_e" in p else \
            (p["e"], p["f"], p["rf"], p["re"])
        ba.append(re_ / rf)
        da.append((f - e) / S12 / rf)
        ra.append(e / S12 / rf)
    return statistics.median(ba), statistics.median(da), statistics.median(ra)


def _holds_working_range(a, ba, da, ra):
    """Whether the drawing of a and the ratios (to 0.1 mm) has a usable workspace (margins of
    chapter 6) holding a cylinder 1130 mm across and 250 mm high at some height (1 mm steps)."""
    from deltalib.geometry import Geometry
    from deltalib.usable import Limits, pose_check

    g = Geometry(a=a, b=round(ba * a, 1), R=round((da + ra) * a, 1), r=round(ra * a, 1))
    t = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    rings = [np.stack([rr * np.cos(t), rr * np.sin(t)], axis=1) for rr in np.linspace(0, 565.0, 8)]
    disc = np.concatenate(rings)
    lim = Limits(*ABB_MARGINS)
    for zc in np.arange(0.2 * g.b, g.a + g.b, 1.0):
        pts = np.concatenate([np.column_stack([disc, np.full(len(disc), z)])
                              for z in np.linspace(zc - 125.0, zc + 125.0, 11)])
        if pose_check(g, pts, lim).ok.all():
            return g
    return None


def test_the_abb_estimate_follows_its_stated_method(capsys):
    ba, da, ra = _ratios()
    p = PRESETS["abb-irb360"].published
    a = p["a"]
    assert a == int(a)
    g = _holds_working_range(a, ba, da, ra)
    assert g is not None, "the estimate does not hold ABB's working range"
    assert (g.a, g.b, g.R, g.r) == (p["a"], p["b"], p["R"], p["r"])
    assert _holds_working_range(a - 1, ba, da, ra) is None, "a smaller robot would do: not the smallest"
    assert set(PRESETS["abb-irb360"].estimated) == {"a", "b", "R", "r"}
    d = robot_json(capsys, "abb-irb360")
    assert legs(d, "a") == [a] * 3 and d["unit"] == "mm"


def test_presets_are_machines_of_the_same_conversions_as_an_import():
    from deltalib.firmware import klipper, smoothieware

    k = preset("klipper-example").machine()
    text = klipper.export(k).text
    assert klipper.parse(text).same_as(k)
    f = preset("firepick-delta").machine()
    sm = smoothieware.parse("arm_solution rotary_delta\n")    # every key at its default
    assert sm.robot == f.robot and sm.frame == f.frame
