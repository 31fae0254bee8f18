"""The design atlas: the cascade over a product of requirements, run on dask.distributed.

An atlas sweeps the prescribed workspace (box edge lengths), the accuracy targets and the
GA's seed; each combination is one *cell*, a full cascade (:func:`deltalib.design.design`:
Level 1, Level 2 on every Pareto member, the selection rule) with the design config's
other settings.  This module owns:

* the ``[atlas]`` section of a design config (:func:`split_atlas`, :func:`atlas_from_dict`,
  :func:`load_atlas`): ``boxes = [[LX, LY, LZ], ...]``, ``targets = [[DX, DY, DZ], ...]``,
  ``seeds = [...]``, every list non-empty; the other sections are the design config's
  (:func:`deltalib.config.config_from_dict`, as strict as for ``deltalib design``) and
  are the defaults of every cell;
* the cells (:class:`Cell`) and the work of one (:func:`run_cell`, a plain function that a
  Dask worker runs; a requirement without a feasible design is a finished cell whose
  ``selected`` is None and whose ``error`` says why);
* the store in the output folder (:class:`AtlasStore`): one JSON file per finished cell,
  named by the cell's parameters, written atomically (temporary name, then rename), with
  the cell's config and the package version; a cell is reused only when both match.  The
  combined table ``atlas.csv`` (readable by pandas and dask.dataframe) is rewritten,
  atomically too, after every cell;
* the run on a Dask client (:func:`run_atlas`, :func:`atlas_client`): a
  :class:`distributed.LocalCluster` of worker processes with one thread each by default,
  or any running cluster through its scheduler's address.  Scheduling, retries (a cell
  whose worker died is run again elsewhere) and transport are Dask's.

Lengths are in the geometry's unit (the case study uses cm), angles in degrees.
"""

from __future__ import annotations

import contextlib
import csv
import io
import itertools
import json
import logging
import math
import os
import queue
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from . import __version__, interrupt
from .config import ConfigError, DesignConfig, config_from_dict, read_toml
from .design import DesignError, design

__all__ = ["ATLAS_KEYS", "Atlas", "Cell", "AtlasStore", "AtlasResult", "split_atlas",
           "atlas_from_dict", "load_atlas", "run_cell", "run_atlas", "atlas_client",
           "local_threads", "TABLE_NAME"]

#: The keys of the ``[atlas]`` section, each a non-empty list.
ATLAS_KEYS = ("boxes", "targets", "seeds")
#: File name of the combined table in the output folder.
TABLE_NAME = "atlas.csv"
_FORMAT = 2  # layout of a cell file (2: the selected member's singularity measures)


# --- the [atlas] section --------------------------------------------------------------
def _positive_triples(key: str, value) -> tuple:
    if not isinstance(value, list):
        raise ConfigError(f"config key atlas.{key} = {value!r} must be a list of [X, Y, Z] lists")
    if not value:
        raise ConfigError(f"config key atlas.{key} = [] is empty: give at least one [X, Y, Z]")
    out = []
    for i, t in enumerate(value):
        if (not isinstance(t, list) or len(t) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in t)):
            raise ConfigError(f"config key atlas.{key}[{i}] = {t!r} must be a list of three numbers")
        if not all(math.isfinite(v) and v > 0 for v in t):
            raise ConfigError(f"config key atlas.{key}[{i}] = {t!r} must be three positive finite numbers")
        out.append(tuple(float(v) for v in t))
    if len(set(out)) != len(out):
        raise ConfigError(f"config key atlas.{key} = {value!r} lists an entry twice")
    return tuple(out)


def _seeds(value) -> tuple:
    if not isinstance(value, list):
        raise ConfigError(f"config key atlas.seeds = {value!r} must be a list of integers")
    if not value:
        raise ConfigError("config key atlas.seeds = [] is empty: give at least one seed")
    for i, s in enumerate(value):
        if not isinstance(s, int) or isinstance(s, bool) or s < 0:
            raise ConfigError(f"config key atlas.seeds[{i}] = {s!r} must be a non-negative integer")
    if len(set(value)) != len(value):
        raise ConfigError(f"config key atlas.seeds = {value!r} lists a seed twice")
    return tuple(int(s) for s in value)


def split_atlas(data: dict) -> tuple[dict, dict]:
    """``(design sections, [atlas] table)`` of a TOML-shaped dict; the [atlas] table is
    required."""
    if not isinstance(data, dict):
        raise ConfigError(f"an atlas configuration must be a table of sections, got {data!r}")
    rest = {k: v for k, v in data.items() if k != "atlas"}
    if "atlas" not in data:
        raise ConfigError("the atlas config has no [atlas] section (keys: " + ", ".join(ATLAS_KEYS) + ")")
    table = data["atlas"]
    if not isinstance(table, dict):
        raise ConfigError(f"config section [atlas] must be a table, got {table!r}")
    return rest, table


@dataclass(frozen=True)
class Cell:
    """One combination of the atlas: ``box`` (LX, LY, LZ), ``targets`` (dx, dy, dz) and
    ``seed``, with ``config`` the design config of its cascade."""

    box: tuple
    targets: tuple
    seed: int
    config: DesignConfig

    @property
    def name(self) -> str:
        """File-name stem from the parameters, e.g. ``box40x40x30_t0.175x0.175x0.2_seed1``."""
        fmt = lambda t: "x".join(repr(float(v)).removesuffix(".0") for v in t)  # noqa: E731
        return f"box{fmt(self.box)}_t{fmt(self.targets)}_seed{self.seed}"

    def params(self) -> dict:
        return {"box": list(self.box), "targets": list(self.targets), "seed": self.seed}


@dataclass(frozen=True)
class Atlas:
    """An atlas: the ``base`` design config (defaults of every cell) and the lists swept.
    :meth:`cells` is their product, boxes outermost, seeds innermost."""

    base: DesignConfig
    boxes: tuple
    targets: tuple
    seeds: tuple

    def cells(self) -> list[Cell]:
        return [Cell(b, t, s, self.base.replace(box=b, targets=t, seed=s))
                for b, t, s in itertools.product(self.boxes, self.targets, self.seeds)]

    def __len__(self) -> int:
        return len(self.boxes) * len(self.targets) * len(self.seeds)


def atlas_from_dict(data: dict) -> Atlas:
    """The :class:`Atlas` of a TOML-shaped dict: the design sections (as for
    ``deltalib design``) plus ``[atlas]``.  Raises :class:`ConfigError` (one line naming
    the key and the value) for an empty list, a wrong type or an unknown key."""
    rest, table = split_atlas(data)
    unknown = [k for k in table if k not in ATLAS_KEYS]
    if unknown:
        raise ConfigError(f"unknown config key atlas.{unknown[0]} (allowed in [atlas]: {', '.join(ATLAS_KEYS)})")
    base = config_from_dict(rest)
    boxes = _positive_triples("boxes", table["boxes"]) if "boxes" in table else (base.box,)
    targets = _positive_triples("targets", table["targets"]) if "targets" in table else (base.targets,)
    seeds = _seeds(table["seeds"]) if "seeds" in table else (base.seed,)
    return Atlas(base, boxes, targets, seeds)


def load_atlas(path) -> Atlas:
    """Read an atlas config (TOML: the design config's sections plus ``[atlas]``)."""
    return atlas_from_dict(read_toml(path))


# --- one cell -------------------------------------------------------------------------
def _worker_name() -> str:
    try:
        from distributed import get_worker
        return get_worker().address
    except (ImportError, ValueError):
        return f"local pid {os.getpid()}"


def _finite(x) -> float | None:
    return float(x) if math.isfinite(x) else None


def run_cell(config_dict: dict, numba_threads: int | None = None) -> dict:
    """Run the cascade of one cell (``config_dict``: :meth:`DesignConfig.as_dict`) and
    return its record: ``selected`` (a, b, R, r, eps_d_deg, axis, the smallest type I and
    type II measures over the grid of W_P ``min_type1``, ``min_type2``, and the objectives
    by name; None when the requirement has no feasible design, and then ``error`` says why),
    ``pareto_size``, ``seconds`` (wall time of the cascade), ``worker`` (the Dask worker's
    address), ``pid``.  ``numba_threads``: numba's thread count in this process, set so
    that the workers of one machine do not oversubscribe its cores (None: unchanged)."""
    if numba_threads is not None:
        import numba
        numba.set_num_threads(max(1, min(int(numba_threads), numba.config.NUMBA_NUM_THREADS)))
    config = config_from_dict(config_dict)
    start = time.perf_counter()
    try:
        res = design(config)
    except DesignError as exc:
        selected, size, error = None, 0, str(exc)
    else:
        m = res.selected
        selected = {**m.geometry.as_dict(), "eps_d_deg": m.eps_d_deg, "axis": m.level2.axis,
                    "min_type1": _finite(m.min_type1), "min_type2": _finite(m.min_type2),
                    **{k: float(v) for k, v in m.objectives.items()}}
        size, error = len(res.members), None
    return {"selected": selected, "pareto_size": size, "error": error,
            "seconds": time.perf_counter() - start, "worker": _worker_name(), "pid": os.getpid()}


# --- the store ------------------------------------------------------------------------
def _json_clean(obj):
    return json.loads(json.dumps(obj))


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class AtlasStore:
    """The output folder of an atlas: ``<cell name>.json`` per finished cell and the
    combined table ``atlas.csv``.  A cell file holds the cell's parameters, its record
    (:func:`run_cell`), its ``config`` (the TOML layout), ``version`` (deltalib's) and
    ``format``."""

    def __init__(self, folder) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)

    def path(self, cell: Cell) -> Path:
        return self.folder / f"{cell.name}.json"

    def load(self, cell: Cell) -> dict | None:
        """The stored record of ``cell``, or None when there is none or it came from
        another config or version (then the cell is computed again)."""
        try:
            data = json.loads(self.path(cell).read_text(encoding="utf-8"))
        except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
            return None
        if (not isinstance(data, dict) or data.get("format") != _FORMAT
                or data.get("version") != __version__
                or data.get("config") != _json_clean(cell.config.as_dict())):
            return None
        return data

    def save(self, cell: Cell, record: dict) -> dict:
        data = {**cell.params(), **record, "config": _json_clean(cell.config.as_dict()),
                "version": __version__, "format": _FORMAT}
        _atomic_write(self.path(cell), json.dumps(data, indent=1) + "\n")
        return data

    def write_table(self, cells: list[Cell], records: dict, objectives) -> Path:
        """Rewrite ``atlas.csv``: one row per finished cell, in the atlas's order; empty
        fields for a cell without a feasible design."""
        cols = ["box_x", "box_y", "box_z", "dx", "dy", "dz", "seed", "feasible", "a", "b", "R", "r",
                "eps_d_deg", "axis", *objectives, "pareto_size", "seconds", "worker", "error"]
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(cols)
        for cell in cells:
            rec = records.get(cell.name)
            if rec is None:
                continue
            sel = rec["selected"] or {}
            row = [*cell.box, *cell.targets, cell.seed, rec["selected"] is not None]
            row += [repr(sel[k]) if k in sel else "" for k in ("a", "b", "R", "r", "eps_d_deg")]
            row.append(sel.get("axis", ""))
            row += [repr(sel[k]) if k in sel else "" for k in objectives]
            row += [rec["pareto_size"], repr(rec["seconds"]), rec["worker"], rec["error"] or ""]
            w.writerow(row)
        path = self.folder / TABLE_NAME
        _atomic_write(path, buf.getvalue())
        return path


# --- the run --------------------------------------------------------------------------
def local_threads(n_workers: int) -> int:
    """numba threads per worker of a local cluster: the cores shared out, at least one."""
    return max(1, (os.cpu_count() or 1) // max(1, n_workers))


def dask_setup(worker) -> None:
    """Run in every worker process of a local cluster as it starts (Dask's ``preload`` of
    this module), a restarted one too: ignore SIGINT.  Ctrl-C on a terminal reaches the
    whole process group, and it is the client that stops the cluster cleanly (the
    client's own handlers record the signal: :mod:`deltalib.interrupt`)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def atlas_client(scheduler: str | None = None, workers: int | None = None, *,
                 numba_threads: int | None = None, dashboard_address: str = ":8787",
                 timeout: float = 20.0):
    """A Dask client for an atlas, yielded as ``(client, numba_threads)``.

    With ``scheduler`` (an address such as ``tcp://host:8786``) the client connects to
    that running cluster, whose workers keep their own thread settings.  Without it, a
    :class:`distributed.LocalCluster` starts with ``workers`` worker processes (default:
    the cores), one thread each; numba's threads per worker default to
    :func:`local_threads`.  Client and cluster are closed on exit, also on Ctrl-C."""
    from distributed import Client, LocalCluster  # optional, heavy: loaded to run an atlas

    if scheduler is not None:
        client = Client(scheduler, timeout=timeout)
        try:
            yield client, numba_threads
        finally:
            client.close()
        return
    n = workers or (os.cpu_count() or 1)
    threads = local_threads(n) if numba_threads is None else numba_threads
    # NUMBA_NUM_THREADS joins Dask's pre-spawn environment (OMP, MKL, OpenBLAS on one thread)
    # so that it is set before a worker imports numba; Dask sets these in this process's
    # environment while it spawns, so the previous value is put back afterwards.  The
    # worker processes ignore SIGINT (dask_setup, preloaded): Ctrl-C on a terminal reaches
    # the whole process group, and it is this process that stops the cluster cleanly.
    import dask

    pre = dict(dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {})
    pre["NUMBA_NUM_THREADS"] = str(threads)
    saved = {k: os.environ.get(k) for k in pre}
    try:
        # Dask's statistical profiler samples every thread's stack every 10 ms under the
        # GIL, a cost to the pure-Python parts of the GA; the dashboard works without it.
        with dask.config.set({"distributed.nanny.pre-spawn-environ": pre,
                              "distributed.worker.profile.enabled": False}), interrupt.patient():
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=dashboard_address, silence_logs=logging.ERROR,
                                   preload=[__name__])
    finally:
        _restore_environ(saved)
    try:
        with interrupt.patient():
            client = Client(cluster)
        try:
            yield client, threads
        finally:
            with interrupt.patient():
                _quiet_shutdown(client)
                client.close()
    finally:
        with _quiet_logs_here(), interrupt.patient():
            cluster.close()
        # a nanny that restarts a dead worker sets the pre-spawn environment in this
        # process again; numba here would then refuse its own thread count
        _restore_environ(saved)


#: Loggers that report a cluster's own shutdown as errors.
_SHUTDOWN_LOGGERS = ("distributed", "tornado")


def _quiet_logs() -> None:
    """In a worker: from now on only CRITICAL records of Dask's and tornado's loggers."""
    for name in _SHUTDOWN_LOGGERS:
        logging.getLogger(name).setLevel(logging.CRITICAL)


def _quiet_shutdown(client) -> None:
    """Before a local cluster closes, quiet its workers' logs: a worker whose heartbeat
    meets the closing scheduler logs "Failed to communicate with scheduler during
    heartbeat" with a 30-line traceback (a known race of distributed's shutdown), which
    would land on the user's terminal, or in a chapter of the book, after a run that went
    well.  Errors during the run still reach the client as exceptions."""
    try:
        client.run(_quiet_logs)
    except Exception:  # a worker that is already gone has nothing left to say
        pass


@contextlib.contextmanager
def _quiet_logs_here():
    """The same for this process's scheduler and nannies while the cluster closes."""
    loggers = [logging.getLogger(name) for name in _SHUTDOWN_LOGGERS]
    levels = [lg.level for lg in loggers]
    _quiet_logs()
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


def _restore_environ(saved: dict) -> None:
    """Put the environment variables ``saved`` (name -> value, None: unset) back."""
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@dataclass
class AtlasResult:
    """Outcome of :func:`run_atlas`: ``cells`` (the records in the atlas's order, each
    with box, targets, seed, selected, pareto_size, seconds, worker, error),
    ``computed`` and ``reused`` (counts), ``scheduler`` (address), ``table`` (path)."""

    cells: list
    computed: int
    reused: int
    scheduler: str
    table: Path

    @property
    def infeasible(self) -> list:
        """The requirements (box, targets) for which no seed found a selectable design, in
        the atlas's order."""
        found: dict = {}
        for c in self.cells:
            key = (tuple(c["box"]), tuple(c["targets"]))
            found[key] = found.get(key, False) or c["selected"] is not None
        return [key for key, ok in found.items() if not ok]

    @property
    def n_infeasible(self) -> int:
        """How many requirements (box, targets) have no design in any seed."""
        return len(self.infeasible)

    def as_dict(self) -> dict:
        """The JSON layout of ``deltalib atlas --json``: the cells, ``computed``,
        ``reused``, ``scheduler`` and ``n_infeasible``."""
        keys = ("box", "targets", "seed", "selected", "pareto_size", "seconds", "worker", "error")
        return {"cells": [{k: c[k] for k in keys} for c in self.cells], "computed": self.computed,
                "reused": self.reused, "scheduler": self.scheduler, "n_infeasible": self.n_infeasible}


#: Longest wait for a cell between two checks for Ctrl-C / SIGTERM, seconds.
WAIT_S = 0.2


def _completed(futures):
    """The futures in the order they finish (a finished cell's result, an error, a
    cancellation), like distributed's ``as_completed``; while waiting, a signal is acted
    on every :data:`WAIT_S` seconds (:func:`deltalib.interrupt.check`), since the handlers
    only record it and a wait without a timeout would never notice."""
    done: queue.Queue = queue.Queue()
    for fut in futures:
        fut.add_done_callback(done.put)  # called from the client's thread
    for _ in range(len(futures)):
        while True:
            interrupt.check()
            try:
                fut = done.get(timeout=WAIT_S)
            except queue.Empty:
                continue
            break
        yield fut


@interrupt.deferring
def run_atlas(atlas: Atlas, out_dir, client, *, numba_threads: int | None = None,
              progress: Callable | None = None, submitted: Callable | None = None) -> AtlasResult:
    """Run every cell of ``atlas`` not already finished in ``out_dir`` on the Dask
    ``client``, storing each as it finishes.

    ``progress(done, total, record)`` is called once with ``(reused, total, None)`` and
    after each computed cell.  ``submitted(futures)`` is called once the cells are on the
    cluster (tests use it).  Returns an :class:`AtlasResult`; an error other than "no
    feasible design" in a cell is raised."""
    store = AtlasStore(out_dir)
    cells = atlas.cells()
    records = {}
    for cell in cells:
        rec = store.load(cell)
        if rec is not None:
            records[cell.name] = rec
    reused = len(records)
    todo = [c for c in cells if c.name not in records]
    objectives = list(atlas.base.objectives)
    store.write_table(cells, records, objectives)
    if progress:
        progress(reused, len(cells), None)
    by_key = {}
    futures = []
    for cell in todo:
        fut = client.submit(run_cell, cell.config.as_dict(), numba_threads, pure=False,
                            key=f"atlas-cell-{cell.name}-{os.urandom(4).hex()}")
        by_key[fut.key] = cell
        futures.append(fut)
    if submitted:
        submitted(futures)
    try:
        for fut in _completed(futures):
            cell = by_key[fut.key]
            records[cell.name] = store.save(cell, fut.result())
            store.write_table(cells, records, objectives)
            if progress:
                progress(len(records), len(cells), records[cell.name])
    finally:
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending)
    address = client.scheduler.address if client.scheduler is not None else ""
    return AtlasResult([records[c.name] for c in cells], len(todo), reused, address,
                       store.folder / TABLE_NAME)
