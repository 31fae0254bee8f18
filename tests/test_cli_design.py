"""The ``level2`` and ``design`` commands, run as a user runs them (subprocess)."""

import json
import math

import pytest
from helpers import run_cli, run_cli_batch

from deltalib.design import level2
from deltalib.geometry import Geometry

GEOM = ["--a", "39.9863", "--b", "79.9235", "--R", "10.0166", "--r", "9.9834"]
TINY = """
[workspace]
grid = [4, 4, 3]
[ga]
population = 8
generations = 4
seed = 2
"""


def run(*args):
    return run_cli(*args, timeout=300)


def test_level2_json_matches_library():
    p = run("level2", *GEOM, "--box", "40,40,30", "--accuracy", "0.175,0.175,0.2", "--grid", "6,6,4",
            "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert set(out) >= {"eps_d_deg", "roots_deg"}
    g = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
    res = level2(g, (0.175, 0.175, 0.2), box=(40, 40, 30), grid=(6, 6, 4))
    assert out["eps_d_deg"] == res.eps_d_deg and out["roots_deg"] == res.roots_deg
    assert out["axis"] == res.axis == "xyz"[out["roots_deg"].index(out["eps_d_deg"])]
    assert out["model"] == "geometric" and out["notes"] == []
    assert out["eps_d_deg"] == min(out["roots_deg"])


def test_level2_center_option_and_text():
    g = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
    c = g.home + [2.0, -1.0, 3.0]
    p = run("level2", *GEOM, "--box", "30,30,20", "--accuracy", "0.175,0.175,0.2", "--grid", "5,5,3",
            "--center", ",".join(map(str, c)))
    assert p.returncode == 0, p.stderr
    res = level2(g, (0.175, 0.175, 0.2), box=(30, 30, 20), center=c, grid=(5, 5, 3))
    assert p.stdout.startswith(f"eps_d = {res.eps_d_deg:.10g} deg (set by the {res.axis} axis)")


def test_level2_met_everywhere_gives_null_root():
    p = run("level2", *GEOM, "--box", "40,40,30", "--accuracy", "0.175,0.175,90", "--grid", "4,4,3",
            "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["roots_deg"][2] is None and out["eps_d_deg"] == min(out["roots_deg"][:2])


LEVEL2_BAD = [
    (["--accuracy", "0.00001,0.175,0.2"], "the x target 1e-05 is not met"),
    (["--accuracy", "0.175,0.175"], "--accuracy"),
    (["--accuracy", "0.175,-1,0.2"], "positive"),
    (["--accuracy", "0.175,0.175,0.2", "--grid", "80,80,1"], "--grid"),
    (["--accuracy", "0.175,0.175,0.2", "--eps-deg", "0.5,0.001"], "eps interval"),
]
DESIGN_BAD = [
    ("[ga]\npopulaton = 8\n", "unknown config key ga.populaton"),
    ("[ga]\ngenerations = 'many'\n", "ga.generations = 'many' must be an integer"),
    ("[bounds]\nb = [95, 55]\n", "bounds.b = [95, 55]"),
    ("[ga\n", "not valid TOML"),
]


@pytest.fixture(scope="module")
def refusals(tmp_path_factory):
    """The refused command lines below, run by one interpreter (run_cli_batch: its
    imports paid once)."""
    tmp = tmp_path_factory.mktemp("refusals")
    cases = {f"level2 {k}": ["level2", *GEOM, "--box", "40,40,30", "--grid", "4,4,3", *extra]
             for k, (extra, _) in enumerate(LEVEL2_BAD)}
    for k, (text, _) in enumerate(DESIGN_BAD):
        cfg = tmp / f"bad{k}.toml"
        cfg.write_text(text)
        cases[f"design {k}"] = ["design", "--config", str(cfg), "--json"]
    cases["missing config"] = ["design", "--config", str(tmp / "none.toml")]
    cases["bad seed"] = ["design", "--seed", "x"]
    return run_cli_batch(cases)


@pytest.mark.parametrize("k", range(len(LEVEL2_BAD)), ids=[m for _, m in LEVEL2_BAD])
def test_level2_bad_input(refusals, k):
    message = LEVEL2_BAD[k][1]
    p = refusals[f"level2 {k}"]
    assert p.returncode == 2 and p.stdout == ""
    assert len(p.stderr.strip().splitlines()) == 1 and message in p.stderr


def test_design_json_keys_and_progress(tmp_path):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    p = run("design", "--config", str(cfg), "--json", "--progress")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert set(out) >= {"pareto", "selected", "seconds"}
    assert out["pareto"] and all(set(m) >= {"a", "b", "R", "r", "eta_W", "kappa_W"} for m in out["pareto"])
    sel = out["selected"]
    assert set(sel) >= {"a", "b", "R", "r", "eta_W", "kappa_W", "eps_d_deg"}
    assert {k: sel[k] for k in "abRr"} in [{k: m[k] for k in "abRr"} for m in out["pareto"]]
    assert out["seconds"] > 0 and math.isfinite(sel["eps_d_deg"])
    assert "Level 1 generation    4/4" in p.stderr and "Level 2 member" in p.stderr
    # the seed on the command line overrides the file and reproduces
    q = run("design", "--config", str(cfg), "--seed", "2", "--json")
    assert json.loads(q.stdout)["pareto"] == out["pareto"]


@pytest.mark.parametrize("k", range(len(DESIGN_BAD)), ids=[m for _, m in DESIGN_BAD])
def test_design_bad_config(refusals, k):
    message = DESIGN_BAD[k][1]
    p = refusals[f"design {k}"]
    assert p.returncode == 2 and p.stdout == ""
    assert len(p.stderr.strip().splitlines()) == 1 and message in p.stderr


def test_design_missing_config_and_bad_seed(refusals):
    p = refusals["missing config"]
    assert p.returncode == 2 and "does not exist" in p.stderr
    p = refusals["bad seed"]
    assert p.returncode == 2 and "--seed" in p.stderr


def grid_of(member, box, grid):
    """The grid of W_P about the member's home position, built here from box_grid."""
    from deltalib.workspace import box_grid

    g = Geometry(a=member["a"], b=member["b"], R=member["R"], r=member["r"])
    return g, box_grid(box, g.home, grid).reshape(-1, 3)


def test_design_json_complete_and_quiet(tmp_path):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    p = run("design", "--config", str(cfg), "--json")
    assert p.returncode == 0 and p.stderr == ""  # no progress with --json unless asked
    out = json.loads(p.stdout)
    assert [o["name"] for o in out["objectives"]] == ["kappa_W", "eta_W"]
    assert [o["sense"] for o in out["objectives"]] == ["min", "max"]
    assert out["level2_model"] == "geometric" and out["n_evaluations"] == 8 * 4
    for m in out["pareto"] + [out["selected"]]:
        assert m["objectives"] == {"kappa_W": m["kappa_W"], "eta_W": m["eta_W"]}
        assert isinstance(m["box_inside"], bool)
        if m["level2"] is None:
            assert m["eps_d_deg"] is None and m["level2_error"]
        else:
            assert m["level2_error"] is None and m["eps_d_deg"] == m["level2"]["eps_d_deg"]
            assert m["level2"]["axis"] == "xyz"[m["level2"]["roots_deg"].index(m["eps_d_deg"])]
    # not a terminal and no --json: one line per stage, not one per generation
    p = run("design", "--config", str(cfg))
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 0 and len(lines) == 2, p.stderr
    assert lines[0].startswith("Level 1 generation    4/4") and lines[1].startswith("Level 2 member")
    assert "eps_d_deg" in p.stdout.splitlines()[0] and "kappa_W" in p.stdout.splitlines()[0]


def test_design_with_gci_json(tmp_path):
    import numpy as np

    from deltalib.kinematics import jacobian

    cfg = tmp_path / "gci.toml"
    cfg.write_text(TINY + '[level1]\nobjectives = ["kappa_W", "gci"]\n[level2]\nmodel = "first_order"\n')
    p = run("design", "--config", str(cfg), "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert [o["name"] for o in out["objectives"]] == ["kappa_W", "gci"] and out["level2_model"] == "first_order"
    for m in out["pareto"]:
        assert list(m["objectives"]) == ["kappa_W", "gci"] and "eta_W" not in m
        g, pts = grid_of(m, (40.0, 40.0, 30.0), (4, 4, 3))
        gci = np.mean(1.0 / np.linalg.cond(jacobian(g, pts)))
        assert math.isclose(m["objectives"]["gci"], gci, rel_tol=1e-9)
        assert m["level2"] is None or m["level2"]["model"] == "first_order"
    # minimise kappa_W: listed by increasing kappa_W, and along it gci is gained
    kap = [m["kappa_W"] for m in out["pareto"]]
    gci = [m["objectives"]["gci"] for m in out["pareto"]]
    assert kap == sorted(kap) and all(x < y for x, y in zip(gci, gci[1:]))
    p = run("design", "--config", str(cfg))
    assert p.returncode == 0 and "gci" in p.stdout.splitlines()[0]


def test_design_unknown_objective(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[level1]\nobjectives = ["kappa_W", "gcii"]\n')
    p = run("design", "--config", str(cfg), "--json")
    assert p.returncode == 2 and p.stdout == "" and len(p.stderr.strip().splitlines()) == 1
    assert "unknown objective 'gcii'" in p.stderr and "known: kappa_W, eta_W, gci" in p.stderr


def test_level2_first_order_model():
    import numpy as np

    from deltalib.kinematics import jacobian
    from deltalib.workspace import box_grid

    p = run("level2", *GEOM, "--box", "40,40,30", "--accuracy", "0.175,0.175,0.2", "--grid", "5,5,4",
            "--model", "first_order", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    g = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
    J = jacobian(g, box_grid((40, 40, 30), g.home, (5, 5, 4)).reshape(-1, 3))
    roots = np.degrees(np.array([0.175, 0.175, 0.2]) / np.abs(J).sum(axis=-1).max(axis=0))
    assert out["model"] == "first_order"
    np.testing.assert_allclose(out["roots_deg"], roots, rtol=1e-9)
    assert out["axis"] == "xyz"[int(np.argmin(roots))]
    p = run("level2", *GEOM, "--box", "40,40,30", "--accuracy", "0.175,0.175,0.2", "--model", "exact")
    assert p.returncode == 2 and "--model" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_stage_progress_live_and_lines():
    import io

    from deltalib.cli import StageProgress

    live = io.StringIO()
    prog = StageProgress(live, live=True)
    for i in range(1, 5):
        prog("level1", i, 4)
    prog("level2", 1, 2)
    prog("level2", 2, 2)
    prog.close()
    text = live.getvalue()
    assert "Level 1 (NSGA-II)" in text and "4/4" in text and "Level 2 (Brent)" in text and "2/2" in text
    logged = io.StringIO()
    prog = StageProgress(logged)  # a StringIO is not a terminal
    assert not prog.live
    for i in range(1, 401):
        prog("level1", i, 400)
    for i in range(1, 21):
        prog("level2", i, 20)
    lines = logged.getvalue().splitlines()
    assert len(lines) == 2 and lines[0].startswith("Level 1 generation  400/400")
    assert lines[1].startswith("Level 2 member       20/20")
