"""Checkpoints: atomic files tied to their run, and a design that resumes from them to the
result of an uninterrupted run."""

import json
import os
import pickle

import numpy as np
import pytest

from deltalib import checkpoint as ckm
from deltalib import design as dz
from deltalib import level1 as level1_mod
from deltalib.checkpoint import Checkpoint, CheckpointError, write_atomic
from deltalib.cli import main
from deltalib.config import DesignConfig

SMALL = DesignConfig(grid=(6, 6, 4), population=8, generations=12, seed=2)


def same(a, b):
    """Two DesignResults (or Level1Results) agree in everything but the wall times."""
    if isinstance(a, dz.Level1Result):
        assert a.geometries == b.geometries and a.n_evaluations == b.n_evaluations
        assert {k: v.tolist() for k, v in a.objectives.items()} == {k: v.tolist() for k, v in b.objectives.items()}
        np.testing.assert_array_equal(a.constraints, b.constraints)
        return True
    da, db = a.as_dict(), b.as_dict()
    da.pop("seconds"), db.pop("seconds")
    assert da == db
    return True


# --- the file ----------------------------------------------------------------------------
def test_write_atomic_replaces_or_leaves_as_it_was(tmp_path, monkeypatch):
    f = tmp_path / "state.bin"
    write_atomic(f, b"one")
    write_atomic(f, b"two")
    assert f.read_bytes() == b"two" and os.listdir(tmp_path) == ["state.bin"]
    assert oct(f.stat().st_mode & 0o777) == oct(0o666 & ~_umask())

    def broken(fd):
        raise KeyboardInterrupt  # Ctrl-C in the middle of a write

    monkeypatch.setattr(ckm.os, "fsync", broken)
    with pytest.raises(KeyboardInterrupt):
        write_atomic(f, b"three")
    assert f.read_bytes() == b"two" and os.listdir(tmp_path) == ["state.bin"]  # no temporary left
    monkeypatch.undo()
    with pytest.raises(CheckpointError, match="cannot write the checkpoint .*missing"):
        write_atomic(tmp_path / "missing" / "x.bin", b"")


def _umask():
    m = os.umask(0)
    os.umask(m)
    return m


def test_a_checkpoint_is_refused_for_another_key_or_content(tmp_path):
    f = tmp_path / "c.ck"
    assert Checkpoint(f, {"a": 1}).load() is None
    Checkpoint(f, {"config": {"ga": {"seed": 1}}}).save({"stage": "x"})
    assert Checkpoint(f, {"config": {"ga": {"seed": 1}}}).load() == {"stage": "x"}
    with pytest.raises(CheckpointError, match=r"another run \(config.ga.seed is 1 there, 2 here\)"):
        Checkpoint(f, {"config": {"ga": {"seed": 2}}}).load()
    f.write_bytes(b"not a pickle")
    with pytest.raises(CheckpointError, match="is not a deltalib checkpoint"):
        Checkpoint(f, {}).load()
    f.write_bytes(pickle.dumps({"format": ("something else", 1), "state": 1}))
    with pytest.raises(CheckpointError, match="is not a deltalib checkpoint"):
        Checkpoint(f, {}).load()


# --- Level 1 and the design resume -------------------------------------------------------
class Stop(KeyboardInterrupt):
    pass


def interrupt_at(stage, k):
    def progress(s, i, n):
        if s == stage and i == k:
            raise Stop()
    return progress


def test_level1_resumes_to_the_uninterrupted_pareto_set(tmp_path, monkeypatch):
    ref = dz.level1(SMALL)
    f = tmp_path / "l1.ck"
    monkeypatch.setattr(level1_mod, "CHECKPOINT_EVERY_S", 1e9)  # only the interrupt writes
    with pytest.raises(Stop):
        dz.level1(SMALL, progress=lambda i, n: interrupt_at("level1", 5)("level1", i, n), checkpoint=f)
    saved = dz._as_checkpoint(f, SMALL, "auto").load()
    assert saved["stage"] == "level1"
    algo = pickle.loads(saved["algorithm"])
    assert algo.n_gen - 1 == 4  # generation 5 was interrupted inside: generation 4 is kept
    seen = []
    res = dz.level1(SMALL, progress=lambda i, n: seen.append(i), checkpoint=f)
    assert same(res, ref)
    assert seen[0] == 4 and seen[-1] == SMALL.generations and 1 not in seen  # resumed, not redone
    # the finished Level 1 is in the file: another call returns it without the GA
    monkeypatch.setattr(level1_mod, "NSGA2", None)
    assert same(dz.level1(SMALL, checkpoint=f), ref)


def test_design_resumes_in_level1_and_in_level2(tmp_path, monkeypatch):
    ref = dz.design(SMALL)
    assert len(ref.members) >= 3
    f = tmp_path / "d.ck"
    with pytest.raises(Stop):
        dz.design(SMALL, progress=interrupt_at("level1", 7), checkpoint=f)
    assert dz._as_checkpoint(f, SMALL, "auto").load()["stage"] == "level1"
    with pytest.raises(Stop):
        dz.design(SMALL, progress=interrupt_at("level2", 2), checkpoint=f)
    saved = dz._as_checkpoint(f, SMALL, "auto").load()
    assert saved["stage"] == "level2" and len(saved["members"]) == 2
    assert same(saved["level1"], ref.level1)
    done = []
    real = dz._member

    def member(*a, **k):
        done.append(a[0])
        return real(*a, **k)

    monkeypatch.setattr(dz, "_member", member)
    monkeypatch.setattr(dz, "level1", None)  # Level 1 is not run again
    res = dz.design(SMALL, checkpoint=f)
    assert same(res, ref)
    assert done == list(ref.level1.geometries[2:])  # only the members not yet finished
    done.clear()
    assert same(dz.design(SMALL, checkpoint=f), ref) and done == []  # finished: nothing to do


def test_a_changed_config_does_not_reuse_the_checkpoint(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[workspace]\ngrid = [4, 4, 3]\n[ga]\npopulation = 8\ngenerations = 3\nseed = 2\n")
    f = tmp_path / "run.ck"
    assert main(["design", "--config", str(cfg), "--checkpoint", str(f), "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert main(["design", "--config", str(cfg), "--checkpoint", str(f), "--json", "--seed", "5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "config.ga.seed is 2 there, 5 here" in err[0] and "refusing" in err[0]
    # the memory limit is not part of the key
    assert main(["design", "--config", str(cfg), "--checkpoint", str(f), "--json",
                 "--max-memory-gb", "4"]) == 0
    again = json.loads(capsys.readouterr().out)
    first.pop("seconds"), again.pop("seconds")
    assert again == first
    f.write_bytes(b"garbage")
    assert main(["design", "--config", str(cfg), "--checkpoint", str(f)]) == 2
    assert "is not a deltalib checkpoint" in capsys.readouterr().err
