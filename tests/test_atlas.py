"""The design atlas (deltalib.atlas, ``deltalib atlas``) on a real LocalCluster of two
worker processes: agreement with ``deltalib design`` cell by cell, reuse of finished
cells, resumption after Ctrl-C, a worker killed mid-cell, and bad [atlas] sections."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from helpers import run_cli, run_cli_batch

from deltalib import __version__
from deltalib.atlas import TABLE_NAME, atlas_client, atlas_from_dict, load_atlas, run_atlas
from deltalib.config import config_from_dict

TINY = """
[workspace]
grid = [6, 6, 4]
[ga]
population = 8
generations = 3
[atlas]
boxes = [[40, 40, 30], [30, 30, 20]]
targets = [[0.175, 0.175, 0.2]]
seeds = [1, 2]
"""
# cells of a second or more each: a signal sent when the first cell file appears, or a
# kill sent when a worker reports a cell running, lands while the other cells run
SLOW = """
[workspace]
grid = [10, 10, 6]
[ga]
population = 8
generations = 250
[atlas]
boxes = [[40, 40, 30], [30, 30, 20]]
targets = [[0.175, 0.175, 0.2]]
seeds = [1, 2]
"""


def run(*args, timeout=600):
    return run_cli(*args, timeout=timeout)


def write(tmp_path, text, name="atlas.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def cell_toml(cell) -> str:
    """The design config of one cell as TOML (for ``deltalib design``)."""
    d = cell.config.as_dict()
    lines = []
    for section, table in d.items():
        lines.append(f"[{section}]")
        for k, v in table.items():
            if v is not None:
                lines.append(f"{k} = {json.dumps(v)}")
    return "\n".join(lines) + "\n"


def test_four_cells_match_design_then_reuse(tmp_path):
    cfg = write(tmp_path, TINY)
    out = tmp_path / "out"
    p = run("atlas", "--config", str(cfg), "--out", str(out), "--workers", "2", "--json")
    assert p.returncode == 0, p.stderr
    first = json.loads(p.stdout)
    assert first["computed"] == 4 and first["reused"] == 0
    assert first["scheduler"].startswith("tcp://127.0.0.1:")
    assert "dask dashboard: http://" in p.stderr
    cells = load_atlas(cfg).cells()
    assert [(c["box"], c["targets"], c["seed"]) for c in first["cells"]] == \
        [(list(c.box), list(c.targets), c.seed) for c in cells]
    assert all(c["worker"].startswith("tcp://") for c in first["cells"])
    # the same cells one by one with `deltalib design` (one interpreter for the four)
    designs = run_cli_batch({cell.name: ["design", "--config", str(write(tmp_path, cell_toml(cell),
                                                                          f"{cell.name}.toml")), "--json"]
                             for cell in cells})
    for rec, cell in zip(first["cells"], cells):
        d = designs[cell.name]
        assert d.returncode == 0, d.stderr
        sel = json.loads(d.stdout)["selected"]
        got = rec["selected"]
        for k in ("a", "b", "R", "r", "eps_d_deg", "kappa_W", "eta_W", "min_type1", "min_type2"):
            assert got[k] == pytest.approx(sel[k], rel=1e-12, abs=0), (cell.name, k)
        assert got["axis"] == sel["level2"]["axis"]
        assert rec["pareto_size"] == len(json.loads(d.stdout)["pareto"])
    # one file per cell, with its config and version; the table readable by pandas and dask
    for cell in cells:
        data = json.loads((out / f"{cell.name}.json").read_text())
        assert data["version"] == __version__ and data["seed"] == cell.seed
        assert config_from_dict(data["config"]) == cell.config
    import dask.dataframe as dd
    import pandas as pd
    df = pd.read_csv(out / TABLE_NAME)
    assert len(df) == 4 and list(df["seed"]) == [1, 2, 1, 2]
    assert list(df["eps_d_deg"]) == [c["selected"]["eps_d_deg"] for c in first["cells"]]
    assert dd.read_csv(out / TABLE_NAME).compute()["kappa_W"].tolist() == df["kappa_W"].tolist()
    assert not list(out.glob(".*.tmp"))
    # a second run reuses all four cells and computes none
    p = run("atlas", "--config", str(cfg), "--out", str(out), "--workers", "2", "--json")
    assert p.returncode == 0, p.stderr
    second = json.loads(p.stdout)
    assert second["computed"] == 0 and second["reused"] == 4
    assert second["cells"] == first["cells"]
    # a cell from another version is computed again, the others are reused
    f = out / f"{cells[2].name}.json"
    data = json.loads(f.read_text())
    data["version"] = "0.0.0"
    f.write_text(json.dumps(data))
    p = run("atlas", "--config", str(cfg), "--out", str(out), "--workers", "2", "--json")
    third = json.loads(p.stdout)
    assert third["computed"] == 1 and third["reused"] == 3
    assert third["cells"][2]["selected"] == first["cells"][2]["selected"]
    assert json.loads(f.read_text())["version"] == __version__


def test_n_infeasible_counts_the_requirements_without_a_design_in_any_seed():
    """A requirement is infeasible when no seed found a design (chapter 9 reads the count
    from here); one seed with a design makes it feasible."""
    from deltalib.atlas import AtlasResult, run_cell
    huge = config_from_dict({"workspace": {"grid": [6, 6, 4], "box": [400, 400, 300]},
                             "ga": {"population": 8, "generations": 3}})
    rec = run_cell(huge.as_dict())  # no robot within the side constraints reaches that box
    assert rec["selected"] is None and "Level 1 found no feasible design" in rec["error"]
    t = [0.175, 0.175, 0.2]
    sel = {"a": 1.0, "eps_d_deg": 0.1}
    cells = [{"box": [40, 40, 30], "targets": t, "seed": 1, "selected": None},
             {"box": [40, 40, 30], "targets": t, "seed": 2, "selected": sel},
             {"box": [400, 400, 300], "targets": t, "seed": 1, "selected": None},
             {"box": [400, 400, 300], "targets": t, "seed": 2, "selected": None}]
    for c in cells:
        c.update(pareto_size=0, seconds=0.0, worker="w", error=None)
    res = AtlasResult(cells, 4, 0, "", None)
    assert res.infeasible == [((400, 400, 300), tuple(t))] and res.n_infeasible == 1
    assert res.as_dict()["n_infeasible"] == 1


def test_changed_config_is_not_reused(tmp_path):
    """A cell file of another config (a different GA mutation rate) is not reused."""
    from deltalib.atlas import AtlasStore
    a = atlas_from_dict(__import__("tomllib").loads(TINY))
    b = atlas_from_dict(__import__("tomllib").loads(TINY.replace("generations = 3", "generations = 3\nmutation = 0.1")))
    store = AtlasStore(tmp_path)
    ca, cb = a.cells()[0], b.cells()[0]
    assert ca.name == cb.name
    store.save(ca, {"selected": None, "pareto_size": 0, "error": "x", "seconds": 0.0, "worker": "w", "pid": 1})
    assert store.load(ca) is not None and store.load(cb) is None


@pytest.fixture(scope="module")
def slow_reference():
    """The SLOW atlas's selected designs, computed here cell by cell without Dask."""
    import tomllib

    from deltalib.design import design
    cells = atlas_from_dict(tomllib.loads(SLOW)).cells()
    return {c.name: design(c.config).selected for c in cells}


def _same(rec, member):
    sel = rec["selected"]
    return (sel is not None and sel["eps_d_deg"] == member.eps_d_deg
            and [sel[k] for k in "abRr"] == [member.geometry.a, member.geometry.b, member.geometry.R,
                                            member.geometry.r])


def test_interrupted_run_resumes_to_the_same_atlas(tmp_path, slow_reference):
    cfg = write(tmp_path, SLOW)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "deltalib", "atlas", "--config", str(cfg), "--out", str(out),
                             "--workers", "2", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    deadline = time.time() + 600  # a hang guard, no assertion of speed
    while not list(out.glob("box*.json")):
        assert proc.poll() is None and time.time() < deadline, "no cell finished"
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the whole process group
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    assert stdout == "" and stderr.strip().splitlines()[-1] == "interrupted"
    assert "Traceback" not in stderr
    done = list(out.glob("box*.json"))
    assert 1 <= len(done) < 4
    p = run("atlas", "--config", str(cfg), "--out", str(out), "--workers", "2", "--json")
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    assert res["reused"] == len(done) and res["computed"] == 4 - len(done)
    names = [c.name for c in load_atlas(cfg).cells()]
    assert all(_same(rec, slow_reference[n]) for rec, n in zip(res["cells"], names))


def _executing(dask_worker):
    """In a worker: the keys of the tasks it is executing now."""
    return sorted(ts.key for ts in dask_worker.state.executing)


def test_killed_worker_still_yields_the_complete_atlas(tmp_path, slow_reference):
    atlas = load_atlas(write(tmp_path, SLOW))
    killed = {}

    def kill_one(futures):
        # wait until a worker runs a cell (its own state says so), then SIGKILL its process
        client = futures[0].client
        deadline = time.time() + 600  # a hang guard, no assertion of speed
        while True:
            running = {w: keys for w, keys in client.run(_executing).items() if keys}
            if running or time.time() > deadline:
                break
            time.sleep(0.05)
        assert running, "no cell started"
        pids = client.run(os.getpid)
        addr = sorted(running)[0]
        killed["pid"], killed["tasks"] = pids[addr], set(running[addr])
        os.kill(pids[addr], signal.SIGKILL)

    keys = ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
    environ_before = {k: os.environ.get(k) for k in keys}
    with atlas_client(workers=2, dashboard_address=":0") as (client, threads):
        res = run_atlas(atlas, tmp_path / "out", client, numba_threads=threads, submitted=kill_one)
    # the nanny that restarted the worker set the workers' environment in this process
    # too; it is put back, or numba here would refuse its thread count ever after
    assert {k: os.environ.get(k) for k in keys} == environ_before
    assert killed and res.computed == 4 and res.reused == 0
    assert len(list((tmp_path / "out").glob("box*.json"))) == 4
    assert killed["pid"] not in {c["pid"] for c in res.cells}  # its cell was run again elsewhere
    names = [c.name for c in atlas.cells()]
    assert all(_same(rec, slow_reference[n]) for rec, n in zip(res.cells, names))


BAD_SECTIONS = [
    ("boxes = []", "config key atlas.boxes = [] is empty"),
    ("seeds = [1, 2.5]", "config key atlas.seeds[1] = 2.5 must be a non-negative integer"),
    ("targets = [0.1, 0.1, 0.2]", "config key atlas.targets[0] = 0.1 must be a list of three numbers"),
    ("boxes = 'big'", "config key atlas.boxes = 'big' must be a list"),
    ("sizes = [[1, 2, 3]]", "unknown config key atlas.sizes"),
]


@pytest.fixture(scope="module")
def refusals(tmp_path_factory):
    """The refused command lines below, run by one interpreter (its imports paid once):
    name -> (CompletedProcess, folder)."""
    tmp = tmp_path_factory.mktemp("refusals")
    cases, folders = {}, {}
    for k, (section, _) in enumerate(BAD_SECTIONS):
        d = tmp / f"section{k}"
        d.mkdir()
        cfg = write(d, f"[ga]\npopulation = 8\n[atlas]\n{section}\n")
        cases[section], folders[section] = ["atlas", "--config", str(cfg), "--out", str(d / "out")], d
    cfg = write(tmp, TINY)
    cases["design"] = ["design", "--config", str(cfg)]
    cases["workers 0"] = ["atlas", "--config", str(cfg), "--out", str(tmp), "--workers", "0"]
    cases["workers and scheduler"] = ["atlas", "--config", str(cfg), "--out", str(tmp), "--workers", "2",
                                      "--scheduler", "tcp://127.0.0.1:1"]
    cases["missing config"] = ["atlas", "--config", str(tmp / "missing.toml"), "--out", str(tmp)]
    done = run_cli_batch(cases)
    return {name: (done[name], folders.get(name, tmp)) for name in cases}


@pytest.mark.parametrize("atlas_section, message", BAD_SECTIONS)
def test_bad_atlas_section_is_one_line_and_status_2(refusals, atlas_section, message):
    p, folder = refusals[atlas_section]
    assert p.returncode == 2 and p.stdout == ""
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], p.stderr
    assert not (folder / "out").exists()


def test_design_still_rejects_an_atlas_section(refusals):
    p, _ = refusals["design"]
    assert p.returncode == 2 and "unknown config section [atlas]" in p.stderr


def test_bad_options(refusals):
    p, _ = refusals["workers 0"]
    assert p.returncode == 2 and "--workers must be a positive integer, got 0" in p.stderr
    p, _ = refusals["workers and scheduler"]
    assert p.returncode == 2 and "--workers is for the local cluster" in p.stderr
    p, _ = refusals["missing config"]
    assert p.returncode == 2 and "does not exist" in p.stderr


def test_cells_go_to_a_running_cluster_given_its_scheduler(tmp_path):
    """--scheduler: the cells run on an existing cluster (here one started by the test)."""
    import tomllib

    from distributed import LocalCluster

    from deltalib.design import design
    cfg = write(tmp_path, TINY)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        addr = cluster.scheduler_address
        p = run("atlas", "--config", str(cfg), "--out", str(tmp_path / "out"), "--scheduler", addr, "--json")
        worker_addrs = set(cluster.scheduler_info["workers"])
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    assert res["scheduler"] == addr and res["computed"] == 4
    assert {c["worker"] for c in res["cells"]} <= worker_addrs
    assert "dask dashboard" not in p.stderr
    for rec, cell in zip(res["cells"], atlas_from_dict(tomllib.loads(TINY)).cells()):
        assert rec["selected"]["eps_d_deg"] == design(cell.config).selected.eps_d_deg


def test_a_requirement_without_design_is_a_finished_cell(tmp_path):
    """A box no geometry within the side constraints reaches: selected None, the reason kept,
    an empty row in the table; a feasible cell beside it as design() gives it."""
    import tomllib

    import pandas as pd

    from deltalib.atlas import AtlasStore, run_cell
    from deltalib.design import DesignError, design
    a = atlas_from_dict(tomllib.loads(TINY.replace("[[40, 40, 30], [30, 30, 20]]", "[[150, 150, 100], [40, 40, 30]]")
                                      .replace("seeds = [1, 2]", "seeds = [1]")))
    big, ok = a.cells()
    with pytest.raises(DesignError) as exc:
        design(big.config)
    store = AtlasStore(tmp_path)
    records = {c.name: store.save(c, run_cell(c.config.as_dict())) for c in (big, ok)}
    assert records[big.name]["selected"] is None and records[big.name]["error"] == str(exc.value)
    assert records[ok.name]["selected"]["eps_d_deg"] == design(ok.config).selected.eps_d_deg
    store.write_table([big, ok], records, ["kappa_W", "eta_W"])
    df = pd.read_csv(tmp_path / TABLE_NAME)
    assert list(df["feasible"]) == [False, True]
    assert df["eps_d_deg"].isna().tolist() == [True, False]
    assert df["error"].iloc[0].startswith("Level 1 found no feasible design")


def test_a_local_cluster_closes_without_error_logs(monkeypatch):
    """distributed logs a worker's heartbeat that meets the closing scheduler as an ERROR
    with a long traceback (a race of its shutdown, seen in a built chapter): before the
    cluster closes, its workers' loggers are set to CRITICAL, and this process's loggers
    are quiet while it closes and as they were afterwards."""
    import logging

    import distributed

    seen = {}
    real_close = distributed.Client.close

    def close(self, *args, **kwargs):
        seen["workers"] = self.run(lambda: logging.getLogger("distributed.worker").getEffectiveLevel())
        return real_close(self, *args, **kwargs)

    monkeypatch.setattr(distributed.Client, "close", close)
    here = logging.getLogger("distributed")
    before = here.level
    with atlas_client(workers=1, dashboard_address=":0") as (client, _):
        seen["during"] = client.run(lambda: logging.getLogger("distributed.worker").getEffectiveLevel())
    assert list(seen["during"].values()) != [logging.CRITICAL]  # errors of the run still show
    assert list(seen["workers"].values()) == [logging.CRITICAL]
    assert here.level == before
