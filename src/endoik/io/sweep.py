"""Sweeps: many solves over a grid or a seeded random sample, on Dask, into a Parquet folder.

A sweep file is TOML, read as data (``tomllib``; numbers may be written as constant
expressions such as ``"2*pi"``, read by :func:`endoik.expressions.parse_number`, never by
``eval``)::

    [problem]                       # as in a problem file (see endoik.io.config.build_problem):
    model = "chained-form"          # model, basis, basis_size, T, steps, q0, metric, params,
    steps = 200                     # lengths, and a [problem.constraints] table

    [solver]                        # fixed settings of iteration (17): tol, max_iter,
    tol = 1e-6                      # inverse, step, h_max, grow, shrink, h_min, rcond,
    max_iter = 2000                 # div_bound, verify, max_refinements

    [sweep]
    kind = "grid"                   # "grid" (cartesian product) or "random" (seeded sample)
    chunk = 64                      # rows per chunk (one Parquet file each)
    # seed = 0, samples = 1000      # random only
    target = { values = [[1, 1, 1], [-1, 1, -1], [2, 3, 4]] }
    c0 = [0.1, 0.1, 0.1, 0.1]       # a plain value: the same for every row
    kappa = { values = [0.1, 0.5] }
    h = 0.1
    basis_size = { values = [3, 5] }    # functions per control (the model's basis kind)
    params = { l1 = { values = [0.8, 1.0] } }   # model parameters

A model with a pose task (such as ``tiago``) takes its targets as 6 numbers ``x y z roll pitch
yaw`` (URDF's fixed-axis angles, radians), so that ``{ low = [...], high = [...] }`` samples
positions and orientations in a box, or as 16 numbers (a 4x4 pose row-major); the results
hold each row's flat target ``(p, R row-major)``.

Each of ``target``, ``c0``, ``kappa``, ``h``, ``basis_size`` and each entry of ``params`` is a
plain value (fixed), ``{ values = [...] }`` (alternatives: a grid axis, or drawn uniformly
among them), ``{ axes = [[...], ...] }`` (a vector's components on a cartesian grid) or
``{ low = ..., high = ... }`` (uniform; random only; not for ``basis_size``). ``c0`` may be left
out (the default start of each problem; it must be left out when ``basis_size`` varies, since
the length of ``c0`` depends on it), ``kappa`` and ``h`` too (0.5 and 0.1; for a robot, as
``endoik solve`` takes its problem, kappa 1e-3 with the adaptive step where ``[solver]`` gives
no ``inverse`` or ``step``).

A ``model = "file.py:factory"`` spec **imports and runs that Python file**, in this process
and on every Dask worker: name only files you trust. TOML model files are data.

Everything is checked before a cluster starts (every problem is built, every solver setting
checked as :func:`endoik.solve` checks it, the output folder tested), so a refused sweep
leaves nothing behind. Rows are split into chunks; each chunk runs
:func:`endoik.solve_many` (one call for each distinct problem, ``kappa`` and ``h``; a
constrained problem's rows one by one, as ``solve`` solves them) on a Dask worker and is
written atomically to ``OUT/chunk-NNNNN.parquet`` with a record ``OUT/_chunk-NNNNN.json``
(its row count and SHA-256). A robot's problem without ``T`` is timed as ``endoik solve``
times it: each row by :func:`endoik.solve`, its motion on a horizon of its own, which the
column ``T`` holds (every row's horizon, whatever the problem). ``OUT/_sweep.json`` holds the
sweep's digest, which covers the sweep file's tables and the contents of the model file and
the collision scene files it names, so a changed sweep or an edited model is refused rather
than mixed in. A rerun skips the chunks
whose record verifies and redoes the others (a truncated chunk is redone). The folder is a
Parquet dataset as it is: ``pandas.read_parquet(OUT)`` and ``dask.dataframe.read_parquet(OUT)``
read the chunks and skip the ``_`` records.

The folder belongs to the sweep: while it runs, an OS lock on the folder (released when the
process ends, however it ends) refuses a second writer; a folder holding anything but this
sweep's files (its chunks, their records, its manifest, temporary files of a killed writer)
is refused before any work; the manifest lists exactly the chunk files in the folder, which
are the files ``pandas.read_parquet(OUT)`` reads. Every record of the folder is read only if
it is a regular file of bounded size. A chunk that fails on a worker (a full disk, a worker
that died) ends the run with a one-line message; the chunks written before it are kept, so
rerunning the same command finishes the sweep.

This module runs the chunks; the plan (:mod:`endoik.io.sweep_plan`: :class:`Sweep`,
:func:`load_sweep`) and the folder (:mod:`endoik.io.sweep_folder`: its records, manifest and
:func:`load_results`) live in their own modules, and their names are importable from here too.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from endoik._io import FolderLock, Progress, jsonable, write_atomic
from endoik.errors import InvalidInputError
from endoik.io.sweep_folder import (
    CHUNK_LIMIT,
    FILE_LIMIT,
    MANIFEST,
    check_out,
    chunk_ok,
    chunk_path,
    finish,
    load_results,
    manifest_info,
    record_path,
    sha256,
    write_parquet_atomic,
)
from endoik.io.sweep_plan import (
    KINDS,
    PROBLEM_KEYS,
    SOLVER_KEYS,
    SWEEP_KEYS,
    Sweep,
    load_sweep,
    sweep_from_dict,
)
from endoik.problem.problem import Problem
from endoik.solver.solver import solve, solve_many

__all__ = [
    "CHUNK_LIMIT",
    "FILE_LIMIT",
    "KINDS",
    "MANIFEST",
    "PROBLEM_KEYS",
    "SCHEDULER_TIMEOUT",
    "SOLVER_KEYS",
    "SWEEP_KEYS",
    "Sweep",
    "SweepSummary",
    "check_out",
    "chunk_ok",
    "load_results",
    "load_sweep",
    "run_sweep",
    "solve_chunk",
    "sweep_from_dict",
]

#: How long to wait for a Dask scheduler given by address before refusing it.
SCHEDULER_TIMEOUT = "10s"


@dataclass(frozen=True)
class SweepSummary:
    """What :func:`run_sweep` did: chunks in all, skipped (already written) and run now, and
    over every row written so far the converged count and the iteration quantiles.

    Parameters
    ----------
    out_dir : Path
        The sweep's folder.
    rows, chunks : int
        Rows and chunks of the sweep.
    skipped, ran : list of int
        The chunks already written, and those run now.
    files : list of Path
        The chunk files in the folder.
    scheduler : str
        Where the chunks ran.
    written, converged : int
        Rows written so far, and those converged.
    iterations : dict
        Quantiles of the iterations (``50%``, ``90%``, ``max``).
    error : str
        The failure that ended the run, if any.
    """

    out_dir: Path
    rows: int
    chunks: int
    skipped: list[int] = field(default_factory=list)
    ran: list[int] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    scheduler: str = ""
    written: int = 0
    converged: int = 0
    iterations: dict[str, float] = field(default_factory=dict)
    error: str = ""

    @property
    def complete(self) -> bool:
        return len(self.skipped) + len(self.ran) == self.chunks

    @property
    def converged_fraction(self) -> float:
        return self.converged / self.written if self.written else math.nan

    def to_dict(self) -> dict[str, Any]:
        return jsonable({"out_dir": str(self.out_dir), "rows": self.rows,
                         "chunks": self.chunks, "skipped": self.skipped, "ran": self.ran,
                         "complete": self.complete, "files": [str(f) for f in self.files],
                         "scheduler": self.scheduler, "written": self.written,
                         "converged": self.converged,
                         "converged_fraction": self.converged_fraction,
                         "iterations": self.iterations, "error": self.error})

    def __str__(self) -> str:
        head = (f"sweep: {self.rows} rows in {self.chunks} chunks -> {self.out_dir}; "
                f"{len(self.ran)} run now, {len(self.skipped)} already written"
                + ("" if self.complete else " (incomplete)"))
        if self.error:
            head += f"\n{self.error}"
        if not self.written:
            return head
        q = self.iterations
        return (head + f"\nconverged {self.converged} of {self.written} rows "
                f"({100 * self.converged_fraction:.1f} %); iterations: median {q['50%']:g}, "
                f"90% {q['90%']:g}, max {q['max']:g}")


# --- parsing ------------------------------------------------------------------------------


# --- running ------------------------------------------------------------------------------
def _solver_kwargs(solver: Mapping[str, Any], kappa: float, h: float) -> dict[str, Any]:
    """Keyword arguments of :func:`endoik.solve_many` for these settings (``kappa`` only for
    the SRI inverse, whose parameter it is)."""
    kw = dict(solver)
    if kw.get("inverse", "sri") == "sri":
        kw["kappa"] = kappa
    kw["h"] = h
    return kw


def solve_chunk(sweep: Sweep, index: int, problem: Problem | None = None) -> pd.DataFrame:
    """Solve the rows of chunk ``index`` with :func:`~endoik.solve_many` (one call for each
    distinct problem, ``kappa`` and ``h``; a problem timed automatically row by row with
    :func:`~endoik.solve`) and return one table row per sweep row.
    ``problem`` may be given for a sweep of one problem (it is then used as is).

    Parameters
    ----------
    sweep : Sweep
        The sweep.
    index : int
        The chunk.
    problem : Problem, optional
        The problem of a sweep of one problem.

    Returns
    -------
    pandas.DataFrame
        One row per sweep row: its inputs, status, iterations, evaluations, final error, the
        horizon ``T`` of its motion and its coefficients.
    """
    rows = np.arange(sweep.chunk_rows(index).start, sweep.chunk_rows(index).stop)
    variant = sweep.row_variants()[rows]
    P, s_max = rows.size, sweep.c0s.shape[1]
    status = np.empty(P, dtype=object)
    its = np.zeros(P, dtype=np.int64)
    evals = np.zeros(P, dtype=np.int64)
    err = np.zeros(P)
    C = np.full((P, s_max), np.nan)
    horizon = np.full(P, np.nan)
    keys = np.c_[variant, sweep.kappas[rows], sweep.hs[rows]]
    for var, kap, h in dict.fromkeys(map(tuple, keys.tolist())):
        j = int(var)
        pr = problem if problem is not None and len(sweep.variants) <= 1 else sweep.problem(j)
        sel = np.flatnonzero((variant == j) & (keys[:, 1] == kap) & (keys[:, 2] == h))
        if pr.timing == "auto":  # each motion timed to a horizon of its own, as solve times it
            _solve_timed(pr, sweep, rows[sel], _solver_kwargs(sweep.solver, kap, h),
                         (sel, status, its, evals, err, C, horizon))
            continue
        res = solve_many(pr, sweep.targets[rows[sel]], sweep.c0s[rows[sel], : pr.s],
                         **_solver_kwargs(sweep.solver, kap, h))
        status[sel] = np.asarray(res.status).astype(str)
        its[sel] = res.iterations
        evals[sel] = getattr(res, "evaluations", res.iterations)
        err[sel] = res.final_error
        C[np.ix_(sel, np.arange(pr.s))] = res.c
        horizon[sel] = pr.T
    r = sweep.targets.shape[1]
    cols: dict[str, Any] = {"row": rows.astype(np.int64),
                            "chunk": np.full(P, index, dtype=np.int64)}
    cols |= {f"target_{j}": sweep.targets[rows, j] for j in range(r)}
    cols |= {f"c0_{j}": sweep.c0s[rows, j] for j in range(s_max)}
    cols |= {"kappa": sweep.kappas[rows], "h": sweep.hs[rows]}
    for key in sweep.varied:
        col = "basis_size" if key == "basis_size" else "param_" + key.split(".", 1)[1]
        cols[col] = np.array([sweep.variants[int(j)][key] if key == "basis_size"
                              else sweep.variants[int(j)]["params"][key.split(".", 1)[1]]
                              for j in variant])
    cols |= {"status": status.astype(str), "iterations": its, "evaluations": evals,
             "final_error": err, "T": horizon}
    cols |= {f"c_{j}": C[:, j] for j in range(s_max)}
    return pd.DataFrame(cols)


def _solve_timed(pr: Problem, sweep: Sweep, rows: NDArray[np.int64], kw: dict[str, Any],
                 out: tuple[Any, ...]) -> None:
    """The rows ``rows`` of a problem timed automatically (a robot's default, ``T = 'auto'``),
    each by :func:`~endoik.solve` (its motion timed to the robot's speed limits, so each row
    has a horizon of its own, written in the column ``T``), into the chunk's arrays ``out``
    (at the chunk's positions ``out[0]``)."""
    sel, status, its, evals, err, C, horizon = out
    for at, row in zip(sel, rows, strict=True):
        res = solve(pr, sweep.targets[row], sweep.c0s[row, : pr.s], **kw)
        status[at], its[at], evals[at] = str(res.status), res.iterations, res.evaluations
        err[at], horizon[at] = res.final_error, res.problem.T
        C[at, : pr.s] = res.c


def _run_chunk(sweep: Sweep, index: int, out_dir: str, threads: int | None
               ) -> tuple[int, str, str]:
    """Dask task: :func:`_write_chunk`, returning ``(index, "", "")``, or, when it fails,
    ``(index, kind, one line)`` (``kind`` "disk" for an OSError): a failure comes back as a
    value, so the worker logs no traceback and the driver ends with one line."""
    try:
        return _write_chunk(sweep, index, out_dir, threads), "", ""
    except OSError as exc:
        return index, "disk", f"{exc.strerror or exc}"
    except Exception as exc:  # whatever the worker met, reported in one line
        text = " ".join(str(exc).split())
        return index, "worker", f"{type(exc).__name__}: {text[:300]}"


def _write_chunk(sweep: Sweep, index: int, out_dir: str, threads: int | None) -> int:
    """Solve chunk ``index``, write it atomically, then its record (row count and SHA-256);
    returns the index."""
    if threads is not None:
        from endoik.kernels.adapter import set_threads

        set_threads(threads)
    frame = solve_chunk(sweep, index)
    out = Path(out_dir)
    path = chunk_path(out, index)
    write_parquet_atomic(frame, path)
    record = {"digest": sweep.digest, "chunk": index, "rows": len(frame),
              "sha256": sha256(path)}
    write_atomic(record_path(out, index), json.dumps(record) + "\n")
    return index


def _connect(scheduler: str | None, workers: int) -> tuple[Any, Any, int | None, str]:
    """A Dask client: to ``scheduler``, or to a new local cluster of ``workers`` processes."""
    from dask.distributed import Client, LocalCluster

    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0")
        return Client(cluster), cluster, max(1, (os.cpu_count() or 1) // workers), \
            f"local cluster ({workers} processes)"
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise InvalidInputError("scheduler", scheduler, "a Dask scheduler address such as "
                                "tcp://host:8786")
    try:
        # reached first on a connection of its own: a Client whose start fails is left
        # half-built with its event loop's thread running, and its collection later, in
        # another event loop's thread, blocks that loop (a next cluster's start)
        _reach(scheduler)
        return Client(scheduler, timeout=SCHEDULER_TIMEOUT), None, None, scheduler
    except Exception as exc:  # a service that is not Dask answers with anything
        text = " ".join(str(exc).split())[:200]
        raise InvalidInputError("scheduler", scheduler, f"a reachable Dask scheduler "
                                f"({type(exc).__name__}: {text})") from None


def _reach(scheduler: str) -> None:
    """Connect to ``scheduler`` with Dask's handshake and close again, on a thread and event
    loop of this call's own (so that it also runs where the caller's loop is running);
    raises what the connection raised."""
    import asyncio
    import threading

    from distributed.comm import connect

    async def probe() -> None:
        comm = await connect(scheduler, timeout=SCHEDULER_TIMEOUT)
        await comm.close()

    failure: list[BaseException] = []

    def run() -> None:
        try:
            asyncio.run(probe())
        except BaseException as exc:  # handed to the caller below
            failure.append(exc)

    thread = threading.Thread(target=run, name="endoik scheduler probe", daemon=True)
    thread.start()
    thread.join()
    if failure:
        raise failure[0]


def run_sweep(path: str | Path | Sweep, out_dir: str | Path, *, scheduler: str | None = None,
              progress: bool = False, workers: int = 2,
              chunks: Iterable[int] | None = None) -> SweepSummary:
    """Run a sweep file on Dask and write each finished chunk to ``out_dir`` as Parquet.

    ``scheduler`` is the address of a running Dask scheduler (``tcp://host:8786``); None
    starts a local cluster of ``workers`` processes (one thread each) for this call.
    Chunks already in ``out_dir`` whose record verifies are skipped, so rerunning an
    interrupted sweep finishes it; ``chunks`` restricts the run to some chunk indices.
    ``progress`` shows a bar of chunks. Everything is checked before the cluster starts;
    a refusal leaves ``out_dir`` as it was.

    Parameters
    ----------
    path : str, Path or Sweep
        The sweep file, or a sweep already read.
    out_dir : str or Path
        The sweep's folder.
    scheduler : str, optional
        A Dask scheduler's address.
    progress : bool
        Show a bar of chunks.
    workers : int
        Processes of the local cluster.
    chunks : iterable of int, optional
        The chunks to run (default: all).

    Returns
    -------
    SweepSummary
        What was run and what the folder holds.

    Raises
    ------
    InvalidInputError
        A chunk index out of range, a folder that is not this sweep's or cannot be written,
        a scheduler that cannot be reached.
    """
    sweep = path if isinstance(path, Sweep) else load_sweep(path)
    out = Path(out_dir)
    wanted = _wanted(sweep, chunks)
    check_out(sweep, out)  # before the folder is made or locked: a refusal leaves it as it was
    made = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvalidInputError("out", str(out), f"a writable folder ({exc.strerror or exc})"
                                ) from None
    client = cluster = None
    ran: list[int] = []
    error = ""
    started = False
    try:
        with FolderLock("out", out):
            fresh = check_out(sweep, out)  # again, now that no other sweep can write here
            skipped = [i for i in wanted if chunk_ok(sweep, out, i)]
            todo = [i for i in wanted if i not in skipped]
            label = scheduler or f"local cluster ({workers} processes)"
            if todo:
                client, cluster, threads, label = _connect(scheduler, workers)
            started = _start(sweep, out, fresh, todo)
            if client is not None:  # connected (by _connect) exactly when there is work
                ran, error = _run_on(client, sweep, todo, out, threads, progress,
                                     len(wanted), len(skipped))
            finish(sweep, out)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        if made and not started:
            with contextlib.suppress(OSError):
                out.rmdir()  # made for this run, refused before anything was written
    files = [chunk_path(out, i) for i in range(sweep.chunks) if chunk_path(out, i).exists()]
    return SweepSummary(out, sweep.rows, sweep.chunks, skipped, sorted(ran), files, label,
                        error=error, **_written(out, sweep))


def _wanted(sweep: Sweep, chunks: Iterable[int] | None) -> list[int]:
    """The chunk indices to run, sorted: all, or those of ``chunks``, each checked."""
    wanted = list(range(sweep.chunks)) if chunks is None else sorted(set(chunks))
    for i in wanted:
        if isinstance(i, bool) or not isinstance(i, int | np.integer) or \
                not 0 <= i < sweep.chunks:
            raise InvalidInputError("chunks", i, f"chunk indices in [0, {sweep.chunks})")
    return wanted


def _start(sweep: Sweep, out: Path, fresh: bool, todo: list[int]) -> bool:
    """Write the manifest where it is ``fresh`` and remove what is left of the chunks
    ``todo`` (a chunk that does not verify is redone from scratch); True once done."""
    try:
        if fresh:
            write_atomic(out / MANIFEST, json.dumps(manifest_info(sweep, out),
                                                    indent=1) + "\n")
        started = True
        for i in todo:
            chunk_path(out, i).unlink(missing_ok=True)
            record_path(out, i).unlink(missing_ok=True)
    except OSError as exc:
        raise InvalidInputError("out", str(out), "a writable folder "
                                f"({exc.strerror or exc})") from None
    return started


def _written(out: Path, sweep: Sweep) -> dict[str, Any]:
    """Over every row written so far: the rows, those converged and the iteration
    quantiles (nothing when no row is written)."""
    frame = load_results(out, sweep)
    if not len(frame):
        return {}
    q = frame["iterations"].quantile([0.5, 0.9]).to_numpy()
    return {"written": len(frame), "converged": int((frame["status"] == "converged").sum()),
            "iterations": {"50%": float(q[0]), "90%": float(q[1]),
                           "max": float(frame["iterations"].max())}}


def _run_on(client: Any, sweep: Sweep, todo: list[int], out: Path, threads: int | None,
            progress: bool, total: int, skipped: int) -> tuple[list[int], str]:
    """Run the chunks ``todo`` on ``client``; returns the chunks written and, when one failed,
    a one-line message (the others are cancelled; those written are kept). A full or
    read-only disk is invalid input for ``--out``."""
    from dask.distributed import as_completed

    ran: list[int] = []
    remote = client.scatter(sweep, broadcast=True)
    futures = [client.submit(_run_chunk, remote, i, str(out), threads, pure=False,
                             key=f"endoik-chunk-{sweep.digest}-{i}") for i in todo]
    with Progress(total, enabled=progress, unit="chunk", desc="sweep", initial=skipped) as bar:
        for fut in as_completed(futures):
            try:
                index, kind, text = fut.result()
            except Exception as exc:  # a worker that died, a lost connection
                index, kind = -1, "worker"
                text = f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}"
            if kind:
                client.cancel(futures)
                where = f"chunk {index}" if index >= 0 else "a chunk"
                if kind == "disk":
                    raise InvalidInputError("out", str(out), "a writable folder with free "
                                            f"space ({where}: {text}; the chunks written are "
                                            "kept: rerun the same command to finish)")
                return ran, (f"{where} failed on a worker ({text}); the {len(ran)} chunks "
                             "written now are kept: rerun the same command to finish")
            ran.append(int(index))
            bar.update(1)
    return ran, ""


