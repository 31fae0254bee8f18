"""The command line under hostile input, run as a user runs it (subprocess).

A table of bad inputs across every class the command line takes (lengths, points, the
actuator stiffness k, boxes, grids, eps and its interval, config files that cannot be read
or hold bad values, arguments that do not parse): each must end with exit status 2,
exactly one line on stderr naming the problem, nothing on stdout, and no traceback.
Then the output side: a reader that closes the pipe first (quiet, status 0), a full disk
(/dev/full as stdout: one line, status 2), and every command's ``--json`` output read
with a strict parser (no NaN, Infinity or -Infinity), also for robots at extreme scales.
"""

from __future__ import annotations

import json
import math
import os
import stat
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest
from helpers import run_cli, run_cli_batch

from deltalib import cli

DELTALIB = [sys.executable, "-m", "deltalib"]
G = ["--a", "30", "--b", "70", "--R", "20", "--r", "10"]
HUGE = ["--a", "1e200", "--b", "2e200", "--R", "1e200", "--r", "1e199"]
TINY_G = ["--a", "1e-200", "--b", "2e-200", "--R", "1e-200", "--r", "1e-201"]
QUICK = ["--grid", "5,5,4"]
TINY_DESIGN = """
[workspace]
grid = [6, 6, 4]
[ga]
population = 8
generations = 3
"""
TINY_ATLAS = TINY_DESIGN + """
[atlas]
boxes = [[40, 40, 30]]
targets = [[0.175, 0.175, 0.2]]
seeds = [1]
"""
AS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


def _files(tmp):
    """Config files of every unreadable kind, by name."""
    f = {}
    f["latin1"] = tmp / "latin1.toml"
    f["latin1"].write_bytes("[ga]\n# population for M\xfcller\npopulation = 8\n".encode("latin-1"))
    f["binary"] = tmp / "binary.toml"
    f["binary"].write_bytes(b"\xff\xfe\x00[\x00g\x00a\x00]")
    f["noperm"] = tmp / "noperm.toml"
    f["noperm"].write_text("[ga]\npopulation = 8\n")
    f["noperm"].chmod(0)
    f["bad_toml"] = tmp / "bad.toml"
    f["bad_toml"].write_text("[ga\npopulation = = 8\n")
    f["unknown"] = tmp / "unknown.toml"
    f["unknown"].write_text("[ga]\npopulaton = 8\n")
    f["tiny_bounds"] = tmp / "tiny_bounds.toml"
    f["tiny_bounds"].write_text("[bounds]\na = [1e-310, 1]\n")
    f["tiny_eps"] = tmp / "tiny_eps.toml"
    f["tiny_eps"].write_text("[level2]\neps_deg = [1e-12, 0.5]\n")
    f["nan_box"] = tmp / "nan_box.toml"
    f["nan_box"].write_text("[workspace]\nbox = [nan, 40, 30]\n")
    f["huge_int"] = tmp / "huge_int.toml"
    f["huge_int"].write_text("[ga]\npopulation = 99999999999999999999\n")
    f["dir"] = tmp
    f["population"] = tmp / "population.toml"  # NSGA-II alone would need about 200 GB
    f["population"].write_text("[workspace]\ngrid = [10, 10, 8]\n[ga]\npopulation = 100000\n")
    f["tiny_design"] = tmp / "tiny_design.toml"
    f["tiny_design"].write_text(TINY_DESIGN)
    f["klipper_cfg"] = tmp / "printer.cfg"  # the kinematics of Klipper's example rotary delta
    f["klipper_cfg"].write_text("[printer]\nkinematics: rotary_delta\nshoulder_radius: 33.9\n"
                                "shoulder_height: 412.9\n[stepper_a]\nstep_distance: 0.001963495\n"
                                "position_endstop: 252\nupper_arm_length: 170\nlower_arm_length: 320\n"
                                "[stepper_b]\nstep_distance: 0.001963495\n[stepper_c]\n"
                                "step_distance: 0.001963495\n")
    f["tiny_atlas"] = tmp / "tiny_atlas.toml"
    f["tiny_atlas"].write_text(TINY_ATLAS)
    return f


# (id, arguments (a callable of the config files for config cases), words the one line must hold)
HOSTILE = [
    # --- lengths
    ("negative a", ["ik", "--a", "-30", *G[2:], "--point", "0,0,60"], "must be positive"),
    ("zero b", ["ik", "--a", "30", "--b", "0", *G[4:], "--point", "0,0,60"], "must be positive"),
    ("nan R", ["ik", *G[:4], "--R", "nan", "--r", "10", "--point", "0,0,60"], "finite"),
    ("inf r", ["ik", *G[:6], "--r", "inf", "--point", "0,0,60"], "finite"),
    ("length 1e301", ["ik", "--a", "1e301", "--b", "2e301", "--R", "1e301", "--r", "1e300",
                      "--point", "0,0,1e301"], "accepted range"),
    ("length 1e-301", ["stiffness", "--a", "1e-301", "--b", "2e-300", "--R", "1e-300", "--r", "1e-301",
                       "--point", "0,0,1e-300"], "accepted range"),
    ("overflowing 1e999", ["fk", "--a", "1e999", *G[2:], "--theta-deg", "0,0,0"], "finite"),
    ("length ratio 1e-12", ["ik", *G[:6], "--r", "1e-11", "--point", "0,0,60"], "times the longest"),
    ("cannot assemble", ["ik", "--a", "30", "--b", "40", "--R", "20", "--r", "10", "--point", "0,0,30"],
     "cannot assemble"),
    ("length not a number", ["ik", "--a", "thirty", *G[2:], "--point", "0,0,60"], "expected a number"),
    ("length with underscore", ["ik", "--a", "3_0", *G[2:], "--point", "0,0,60"], "expected a number"),
    ("length empty", ["ik", "--a", "", *G[2:], "--point", "0,0,60"], "expected a number"),
    # --- points and angles
    ("point nan", ["ik", *G, "--point", "0,nan,60"], "finite"),
    ("point two values", ["ik", *G, "--point", "0,60"], "three comma-separated"),
    ("point four values", ["stiffness", *G, "--point", "0,0,60,1"], "three comma-separated"),
    ("point far 1e300", ["ik", *G, "--point", "0,0,1e300"], "2^120"),
    ("point far, huge robot", ["ik", *HUGE, "--point", "1e300,0,0"], "2^120"),
    ("point unreachable, huge robot", ["ik", *HUGE, "--point", "0,0,9e200"], "cannot reach"),
    ("point unreachable, tiny robot", ["error", *TINY_G, "--point", "0,0,9e-200", "--eps-deg", "0.1"],
     "cannot reach"),
    ("point at a singularity", ["stiffness", *G, "--point", "0,0,0"], "outside the workspace"),
    ("theta inf", ["fk", *G, "--theta-deg", "0,inf,0"], "finite"),
    ("theta 1e300 degrees", ["fk", *G, "--theta-deg", "1e300,0,0"], "within -360..360"),
    ("theta cannot close", ["fk", *G, "--theta-deg", "0,0,170"], "cannot assemble"),
    # --- k
    ("k zero", ["stiffness", *G, "--point", "0,0,60", "--k", "0"], "positive"),
    ("k negative", ["stiffness", *G, "--point", "0,0,60", "--k", "-1"], "positive"),
    ("k subnormal", ["stiffness", *G, "--point", "0,0,60", "--k", "1e-310"], "smallest normal"),
    ("k overflows kappa", ["stiffness", *G, "--point", "0,0,60", "--k", "1e-306", "--json"],
     "above the largest double"),
    ("tiny robot: kappa underflows", ["stiffness", *TINY_G, "--point", "0,0,1.5e-200"],
     "below the smallest normal"),
    ("huge robot: kappa overflows", ["stiffness", "--a", "1e160", "--b", "2e160", "--R", "1e160",
                                     "--r", "1e159", "--point", "0,0,1.5e160", "--json"], "kappa_s"),
    # --- eps
    ("eps zero", ["error", *G, "--point", "0,0,60", "--eps-deg", "0"], "positive"),
    ("eps 90", ["error", *G, "--point", "0,0,60", "--eps-deg", "90"], "below 90"),
    ("eps below the digits", ["error", *G, "--point", "0,0,60", "--eps-deg", "1e-12"], "below 1e-09 rad"),
    ("eps interval reversed", ["level2", *G, "--box", "4,4,3", "--accuracy", "1,1,1", *QUICK,
                               "--eps-deg", "0.5,0.001"], "eps interval"),
    ("eps interval three", ["level2", *G, "--box", "4,4,3", "--accuracy", "1,1,1", *QUICK,
                            "--eps-deg", "0.1,0.2,0.3"], "LO,HI"),
    # --- boxes
    ("box negative", ["workspace", *G, "--box", "-40,40,30"], "positive"),
    ("box zero", ["level2", *G, "--box", "0,40,30", "--accuracy", "1,1,1", *QUICK], "positive"),
    ("box 1e300", ["workspace", *G, "--box", "1e300,1e300,1e300"], "2^120"),
    ("box 1e308 off centre", ["workspace", *G, "--box", "1.7e308,1,1", "--center", "1.7e308,0,0"],
     "range of a float"),
    ("box centre nan", ["workspace", *G, "--box", "4,4,3", "--center", "nan,0,60"], "finite"),
    # --- grids
    ("grid of one", ["level2", *G, "--box", "4,4,3", "--accuracy", "1,1,1", "--grid", "1,5,5"], ">= 2"),
    ("grid axis too long", ["level2", *G, "--box", "4,4,3", "--accuracy", "1,1,1", "--grid", "200000,2,2"],
     "at most 100000"),
    ("grid too many points", ["level2", *G, "--box", "4,4,3", "--accuracy", "1,1,1",
                              "--grid", "100000,100000,100"], "grid points in all"),
    ("grid fraction", ["tolerance", *G, "--box", "4,4,3", "--tol-length", "0.01", "--grid", "2.5,3,3"],
     "three integers"),
    ("grid 5000 digits", ["level2", *G, "--box", "4,4,3", "--accuracy", "1,1,1",
                          "--grid", "9" * 5000 + ",2,2"], "three integers"),
    # --- other numbers
    ("tolerance larger than the link", ["tolerance", *G, "--point", "0,0,60", "--tol-length", "1e300"],
     "not smaller than"),
    ("tolerance on a huge robot", ["tolerance", *HUGE, "--point", "0,0,1.5e200", "--tol-length", "1e197"],
     "another unit"),
    ("accuracy negative", ["level2", *G, "--box", "4,4,3", "--accuracy", "-1,1,1", *QUICK], "positive"),
    ("seed negative", ["design", "--seed", "-1"], "non-negative"),
    # --- work too large for the memory (refused before it starts)
    ("sub-boxes beyond the memory", ["tolerance", *G, "--box", "10,10,10", "--tol-length", "0.01",
                                     "--max-boxes", "1000000000000"], "use fewer sub-boxes"),
    ("samples beyond the memory", ["tolerance", *G, "--point", "0,0,60", "--tol-length", "0.01",
                                   "--samples", "1000000000000"], "use fewer samples"),
    ("population beyond the memory", lambda f: ["design", "--config", str(f["population"])],
     "use a smaller population"),
    # --- config files
    ("config not UTF-8 (Latin-1)", lambda f: ["design", "--config", str(f["latin1"])], "not UTF-8"),
    ("config binary", lambda f: ["design", "--config", str(f["binary"])], "not UTF-8"),
    ("config a directory", lambda f: ["design", "--config", str(f["dir"])], "is a directory"),
    ("config empty name", ["design", "--config", ""], "name is empty"),
    ("config missing", ["design", "--config", "/nonexistent/deltalib.toml"], "does not exist"),
    pytest.param(("config without permission", lambda f: ["design", "--config", str(f["noperm"])],
                  "permission denied"), marks=pytest.mark.skipif(
                     AS_ROOT, reason="root reads any file whatever its permissions; the next case "
                                     "uses a file that even root cannot read"),
                 id="config without permission"),
    ("config unreadable even for root", ["design", "--config", "/proc/self/mem"], "cannot be read"),
    ("config invalid TOML", lambda f: ["design", "--config", str(f["bad_toml"])], "not valid TOML"),
    ("config unknown key", lambda f: ["design", "--config", str(f["unknown"])], "unknown config key"),
    ("config subnormal bound", lambda f: ["design", "--config", str(f["tiny_bounds"])], "accepted range"),
    ("config eps below the digits", lambda f: ["design", "--config", str(f["tiny_eps"])], "at least"),
    ("config nan box", lambda f: ["design", "--config", str(f["nan_box"])], "finite"),
    ("atlas config a directory", lambda f: ["atlas", "--config", str(f["dir"]), "--out", str(f["dir"] / "o")],
     "is a directory"),
    ("atlas config not UTF-8", lambda f: ["atlas", "--config", str(f["latin1"]), "--out", str(f["dir"] / "o")],
     "not UTF-8"),
    # --- the cycle (tests/test_cli_cycle.py holds the full table)
    ("cycle negative mass", ["cycle", *G, "--unit", "cm", "--motor", "max_torque_Nm=3,gear=10", "--masses",
                             "platform_kg=0.5,payload_kg=-1,arm_kg=0.3,rod_kg=0.03"], "must not be negative"),
    ("cycle zero torque", ["cycle", *G, "--unit", "cm", "--motor", "max_torque_Nm=0", "--masses",
                           "platform_kg=0.5,payload_kg=0.2,arm_kg=0.3,rod_kg=0.03"], "must be positive"),
    ("cycle outside W", ["cycle", *G, "--unit", "cm", "--motor", "max_torque_Nm=3,gear=10", "--masses",
                         "platform_kg=0.5,payload_kg=0.2,arm_kg=0.3,rod_kg=0.03", "--at", "0,0,200"],
     "cannot be run"),
    ("cycle time too short", ["cycle", *G, "--unit", "cm", "--motor", "max_torque_Nm=3,gear=10", "--masses",
                              "platform_kg=0.5,payload_kg=0.2,arm_kg=0.3,rod_kg=0.03", "--cycle-time", "0.01"],
     "shorter than the motors allow"),
    ("cycle Klipper robot outside W", ["cycle", "--preset", "klipper-example", "--motor", "max_torque_Nm=3,gear=5",
                                       "--masses", "platform_kg=0.2,payload_kg=0.1,arm_kg=0.1,rod_kg=0.02",
                                       "--at", "0,0,300"], "it reaches (-152.5, 0, 307.5"),
    # --- the command line itself
    ("unknown command", ["frobnicate"], "invalid choice"),
    ("missing argument", ["ik", *G], "required"),
    ("unknown option", ["ik", *G, "--point", "0,0,60", "--colour", "red"], "unrecognized"),
]


def _id(case):
    return case.id if hasattr(case, "id") else case[0]


def _unpack(case):
    return case.values[0] if hasattr(case, "values") else case


def _run(args, timeout=300, **kw):
    return run_cli(*args, timeout=timeout, **kw)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("hostile")
    f = _files(tmp)
    yield f
    f["noperm"].chmod(stat.S_IRUSR | stat.S_IWUSR)


@pytest.fixture(scope="module")
def hostile_runs(files):
    """Every case of the table, by the command line's main() in one fresh interpreter
    (run_cli_batch: a case is a parse and a refusal, the interpreter's start would be
    most of its time), and the first case also as a process of its own."""
    todo = {}
    for case in HOSTILE:
        name, args, _ = _unpack(case)
        if name == "config without permission" and AS_ROOT:
            continue
        todo[name] = [str(a) for a in (args(files) if callable(args) else args)]
    runs = run_cli_batch(todo)
    first = next(iter(todo))
    alone = _run(todo[first])
    assert (alone.returncode, alone.stdout, alone.stderr) == \
        (runs[first].returncode, runs[first].stdout, runs[first].stderr)
    return runs


def test_the_table_covers_every_class():
    assert len(HOSTILE) >= 40
    names = " ".join(_id(c) for c in HOSTILE)
    for word in ("length", "point", "k ", "eps", "box", "grid", "config", "UTF-8", "directory",
                 "empty name", "permission", "unreadable"):
        assert word in names, word


@pytest.mark.parametrize("case", HOSTILE, ids=[_id(c) for c in HOSTILE])
def test_hostile_input_is_one_line_and_status_2(case, hostile_runs):
    name, _, words = _unpack(case)
    p = hostile_runs[name]
    assert "Traceback" not in p.stderr, p.stderr
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert p.stdout == "", p.stdout
    lines = p.stderr.splitlines()
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("deltalib: error: ") or lines[0].startswith("deltalib: "), lines[0]
    assert words in lines[0], (words, lines[0])


def test_unreadable_config_really_is_unreadable(files):
    """The cases above test what they claim: the files cannot be read as UTF-8 TOML."""
    for key in ("latin1", "binary"):
        with pytest.raises(UnicodeDecodeError):
            files[key].read_bytes().decode("utf-8")
    with pytest.raises(OSError):
        with open("/proc/self/mem", "rb") as fh:
            fh.read(1)
    if not AS_ROOT:
        with pytest.raises(PermissionError):
            files["noperm"].read_bytes()


# --- output errors ------------------------------------------------------------------------
#: The command line itself: main() writes through :func:`deltalib.cli.write_output`.
WRITER = DELTALIB


@pytest.mark.parametrize("as_json", [False, True])
def test_closed_pipe_exits_quietly(as_json):
    """The reader (``head -c0``) goes before the command writes: no message, status 0."""
    args = ["stiffness", *G, "--point", "0,0,60"] + (["--json"] if as_json else [])
    proc = subprocess.Popen([*WRITER, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader has gone
    err = proc.stderr.read().decode()
    proc.stderr.close()
    assert proc.wait(timeout=300) == 0, err
    assert err == ""


def test_closed_pipe_in_a_shell_pipeline():
    cmd = " ".join(f"'{a}'" for a in [*WRITER, "ik", *G, "--point", "0,0,60"]) + " | head -c0"
    p = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0 and p.stderr == "", p.stderr


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full (Linux)")
@pytest.mark.parametrize("as_json", [False, True])
def test_full_disk_is_one_line_and_status_2(as_json):
    args = ["fk", *G, "--theta-deg", "0,0,0"] + (["--json"] if as_json else [])
    with open("/dev/full", "w") as full:
        p = subprocess.run([*WRITER, *args], stdout=full, stderr=subprocess.PIPE, text=True, timeout=300)
    assert "Traceback" not in p.stderr
    assert p.returncode == 2
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and "No space left on device" in lines[0], p.stderr


def test_write_output_reports_other_errors_in_process(capsys):
    class Broken:
        def __init__(self, exc):
            self.exc = exc

        def write(self, s):
            raise self.exc

        def flush(self):
            pass

    assert cli.write_output({"x": 1}, "x", True, Broken(BrokenPipeError(32, "Broken pipe"))) == 0
    assert capsys.readouterr().err == ""
    assert cli.write_output({"x": 1}, "x", False, Broken(OSError(28, "No space left on device"))) == 2
    assert capsys.readouterr().err.splitlines() == ["deltalib: error: cannot write the output: "
                                                     "No space left on device"]


# --- strict JSON -------------------------------------------------------------------------
def _strict(text: str):
    def refuse(name):
        raise ValueError(f"not JSON: {name}")
    return json.loads(text, parse_constant=refuse)


def test_json_text_never_writes_nan_or_infinity():
    out = {"a": math.nan, "b": [1.0, math.inf, -math.inf], "c": {"d": 2, "e": float("nan")},
           "f": None, "g": True}
    data = _strict(cli.json_text(out))
    assert data["a"] is None and data["a_null_reason"] == "not a number"
    assert data["b"] == [1.0, None, None] and "+infinity" in data["b_null_reason"]
    assert data["c"] == {"d": 2, "e": None, "e_null_reason": "not a number"}
    assert data["f"] is None and "f_null_reason" not in data and data["g"] is True
    with pytest.raises(ValueError):
        _strict('{"x": NaN}')  # the parser is strict indeed


JSON_RUNS = {
    "ik": ["ik", *G, "--point", "0,0,60"],
    "ik huge": ["ik", *HUGE, "--point", "0,0,1.5e200"],
    "ik tiny": ["ik", *TINY_G, "--point", "0,0,1.5e-200"],
    "fk": ["fk", *G, "--theta-deg", "10,-5,20"],
    "fk huge": ["fk", *HUGE, "--theta-deg", "10,-5,20"],
    "workspace": ["workspace", *G, "--box", "40,40,38"],
    "workspace huge": ["workspace", *HUGE, "--box", "4e199,4e199,3e199"],
    "stiffness": ["stiffness", *G, "--point", "0,0,60"],
    "stiffness k 1e80": ["stiffness", *G, "--point", "0,0,60", "--k", "1e80"],
    "stiffness k 1e-300": ["stiffness", *G, "--point", "0,0,60", "--k", "1e-300"],
    "stiffness 1e100": ["stiffness", "--a", "3e101", "--b", "7e101", "--R", "2e101", "--r", "1e101",
                        "--point", "0,0,6e101"],
    "error": ["error", *G, "--point", "0,0,60", "--eps-deg", "0.1"],
    "error tiny": ["error", *TINY_G, "--point", "0,0,1.5e-200", "--eps-deg", "0.1"],
    "level2": ["level2", *G, "--box", "10,10,8", "--accuracy", "0.5,0.5,0.5", *QUICK],
    "level2 huge": ["level2", "--a", "3e100", "--b", "7e100", "--R", "2e100", "--r", "1e100",
                    "--box", "1e100,1e100,8e99", "--accuracy", "5e98,5e98,5e98", *QUICK],
    "tolerance": ["tolerance", *G, "--point", "0,0,60", "--tol-length", "0.01", "--samples", "50"],
    "robot": ["robot", *G],
    "cycle": ["cycle", *G, "--unit", "cm", "--motor", "max_torque_Nm=3,max_speed_rpm=3000,gear=10",
              "--masses", "platform_kg=0.5,payload_kg=0.2,arm_kg=0.3,rod_kg=0.03", "--samples", "60"],
    "cycle static": ["cycle", *G, "--unit", "cm", "--masses", "platform_kg=0.5", "--static"],
    "cycle Klipper box": ["cycle", "--preset", "klipper-example", "--motor", "max_torque_Nm=1.5,gear=5",
                          "--masses", "platform_kg=0.2,payload_kg=0.1,arm_kg=0.1,rod_kg=0.02",
                          "--box", "100,60,40", "--center", "0,0,120", "--grid", "2,2,2", "--samples", "60"],
    "robot huge": ["robot", *HUGE],
    "calibrate": ["calibrate", *G, "--plan", "10", "--box", "10,10,8", "--candidates", "200"],
    "calibrate klipper": ["calibrate", "--preset", "klipper-example", "--plan", "10", "--box",
                          "100,100,60", "--candidates", "200"],
    "design": lambda f: ["design", "--config", str(f["tiny_design"])],
    "atlas": lambda f: ["atlas", "--config", str(f["tiny_atlas"]), "--out", str(f["dir"] / "atlas_out"),
                        "--workers", "1"],
    "import": lambda f: ["import", str(f["klipper_cfg"])],
    "export": ["export", "--preset", "klipper-example", "--format", "klipper"],
    "presets": ["presets"],
}


@pytest.fixture(scope="module")
def json_runs(files):
    with ThreadPoolExecutor(max_workers=3) as pool:
        futures = {name: pool.submit(_run, [*(a(files) if callable(a) else a), "--json"])
                   for name, a in JSON_RUNS.items()}
        return {name: fut.result() for name, fut in futures.items()}


def test_every_command_is_covered():
    commands = {(a if isinstance(a, list) else a(_files_stub()))[0] for a in JSON_RUNS.values()}
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert commands == set(sub.choices)


def _files_stub():
    from pathlib import Path
    return {k: Path("/x") for k in ("tiny_design", "tiny_atlas", "dir", "klipper_cfg")}


@pytest.mark.parametrize("name", list(JSON_RUNS))
def test_json_output_is_strict_json(name, json_runs):
    p = json_runs[name]
    assert p.returncode == 0, p.stderr
    # (stderr may hold progress lines and the dashboard's address; numpy's warnings never)
    assert "Traceback" not in p.stderr and "RuntimeWarning" not in p.stderr, p.stderr
    data = _strict(p.stdout)
    assert isinstance(data, dict) and data


def test_extreme_scales_give_the_unit_scaled_answers(json_runs):
    """The robot of ``stiffness 1e100`` is (30, 70, 20, 10) times 1e100 / 10: kappa_s scales
    with length^2, eta_s not at all; ik and error alike (angles equal, errors scaled)."""
    ref = _strict(_run(["stiffness", "--a", "3", "--b", "7", "--R", "2", "--r", "1",
                        "--point", "0,0,6", "--json"]).stdout)
    big = _strict(json_runs["stiffness 1e100"].stdout)
    assert math.isclose(big["stiffness_index"], ref["stiffness_index"] * 1e202, rel_tol=1e-9)
    assert math.isclose(big["condition_index"], ref["condition_index"], rel_tol=1e-9)
    small = _strict(_run(["ik", "--a", "1", "--b", "2", "--R", "1", "--r", "0.1", "--point", "0,0,1.5",
                          "--json"]).stdout)
    for key in ("ik huge", "ik tiny"):
        got = _strict(json_runs[key].stdout)["theta_deg"]
        assert got == pytest.approx(small["theta_deg"], rel=1e-12)
    err = _strict(_run(["error", "--a", "1", "--b", "2", "--R", "1", "--r", "0.1", "--point", "0,0,1.5",
                        "--eps-deg", "0.1", "--json"]).stdout)
    tiny = _strict(json_runs["error tiny"].stdout)
    for k in ("dx", "dy", "dz", "overall"):
        assert math.isclose(tiny[k], err[k] * 1e-200, rel_tol=1e-9)
