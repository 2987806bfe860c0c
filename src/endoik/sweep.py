"""Sweeps: many solves of one problem over a grid or a seeded random sample, on Dask.

A sweep file is TOML, read as data (``tomllib``; numbers may be written as constant
expressions such as ``"2*pi"``, read by :func:`endoik.modelfile.parse_number`, never by
``eval``)::

    [problem]                       # as in a problem file: model, basis, basis_size, T, steps,
    model = "chained-form"          # q0, metric, params, lengths
    steps = 200

    [solver]                        # fixed settings of iteration (17): tol, max_iter,
    tol = 1e-6                      # inverse, step, h_max, grow, shrink, h_min
    max_iter = 2000

    [sweep]
    kind = "grid"                   # "grid" (cartesian product) or "random" (seeded sample)
    chunk = 64                      # rows per chunk (one Parquet file each)
    # seed = 0, samples = 1000      # random only
    target = { values = [[1, 1, 1], [-1, 1, -1], [2, 3, 4]] }
    c0 = [0.1, 0.1, 0.1, 0.1]       # a plain value: the same for every row
    kappa = { values = [0.1, 0.5] }
    h = 0.1

Each of ``target``, ``c0``, ``kappa``, ``h`` is a plain value (fixed), ``{ values = [...] }``
(alternatives: a grid axis, or drawn uniformly among them), ``{ axes = [[...], ...] }`` (a
vector's components on a cartesian grid) or ``{ low = ..., high = ... }`` (uniform; random
only). ``c0`` may be left out (the default start), ``kappa`` and ``h`` too (0.5 and 0.1).

Rows are split into chunks; each chunk runs :func:`endoik.solve_many` (one call per distinct
``(kappa, h)``) on a Dask worker and is written at once, atomically, to
``OUT/chunk-NNNNN.parquet``. A rerun skips the chunks already there; ``OUT/sweep.json`` holds
a digest of the sweep, so a changed sweep file is refused rather than mixed in.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from .errors import ChoiceError, InvalidInputError
from .problem import Problem
from .solver import solve_many

__all__ = ["Sweep", "SweepSummary", "load_results", "load_sweep", "run_sweep", "solve_chunk"]

KINDS = ("grid", "random")
PROBLEM_KEYS = ("model", "basis", "basis_size", "T", "steps", "q0", "metric", "params",
                "lengths")
SOLVER_KEYS = ("tol", "max_iter", "inverse", "step", "h_max", "grow", "shrink", "h_min",
               "rcond", "div_bound")
SWEEP_KEYS = ("kind", "chunk", "seed", "samples", "target", "c0", "kappa", "h")
_DEFAULTS = {"kappa": 0.5, "h": 0.1}


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep: the problem options, the solver settings and every row's inputs.

    ``targets`` (P, r), ``c0s`` (P, s), ``kappas`` (P,), ``hs`` (P,); ``chunk`` rows per chunk.
    """

    problem_options: dict[str, Any]
    solver: dict[str, Any]
    targets: NDArray[np.float64]
    c0s: NDArray[np.float64]
    kappas: NDArray[np.float64]
    hs: NDArray[np.float64]
    chunk: int
    digest: str
    source: str = ""

    @property
    def rows(self) -> int:
        return int(self.targets.shape[0])

    @property
    def chunks(self) -> int:
        return -(-self.rows // self.chunk)

    def chunk_rows(self, index: int) -> range:
        """Row indices of chunk ``index``."""
        return range(index * self.chunk, min(self.rows, (index + 1) * self.chunk))

    def problem(self) -> Problem:
        """The :class:`~endoik.Problem` named by the ``[problem]`` table."""
        return _build_problem(self.problem_options)

    def solve_serial(self) -> pd.DataFrame:
        """All rows solved in this process, chunk by chunk: the reference for a Dask run."""
        pr = self.problem()
        return pd.concat([solve_chunk(self, i, pr) for i in range(self.chunks)],
                         ignore_index=True)


@dataclass(frozen=True)
class SweepSummary:
    """What :func:`run_sweep` did: chunks in all, skipped (already written) and run now."""

    out_dir: Path
    rows: int
    chunks: int
    skipped: list[int] = field(default_factory=list)
    ran: list[int] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    scheduler: str = ""

    @property
    def complete(self) -> bool:
        return len(self.skipped) + len(self.ran) == self.chunks

    def to_dict(self) -> dict[str, Any]:
        return {"out_dir": str(self.out_dir), "rows": self.rows, "chunks": self.chunks,
                "skipped": self.skipped, "ran": self.ran, "complete": self.complete,
                "files": [str(f) for f in self.files], "scheduler": self.scheduler}

    def __str__(self) -> str:
        return (f"sweep: {self.rows} rows in {self.chunks} chunks -> {self.out_dir}; "
                f"{len(self.ran)} run now, {len(self.skipped)} already written"
                + ("" if self.complete else " (incomplete)"))


# --- parsing ------------------------------------------------------------------------------
def _number(name: str, value: Any) -> float:
    from .modelfile import parse_number

    return parse_number(name, value)


def _vector(name: str, value: Any) -> list[float]:
    if not isinstance(value, list | tuple) or not value:
        raise InvalidInputError(name, value, "a non-empty list of numbers")
    return [_number(f"{name}[{i}]", x) for i, x in enumerate(value)]


def _table(data: Mapping[str, Any], key: str, allowed: Iterable[str], where: str) -> dict:
    table = data.get(key, {})
    if not isinstance(table, dict):
        raise InvalidInputError(key, table, f"a table [{key}] in {where}")
    allowed = tuple(allowed)
    out: dict[str, Any] = {}
    for k, v in table.items():
        norm = k.replace("-", "_")
        if norm not in allowed:
            raise InvalidInputError(f"{key}.{k}", v, "keys among " + ", ".join(allowed))
        out[norm] = v
    return out


def _alternatives(name: str, spec: Any, vector: bool, kind: str) -> tuple[str, Any]:
    """``("fixed", v)``, ``("values", [v...])`` or ``("uniform", (low, high))``."""
    one = _vector if vector else _number
    if not isinstance(spec, dict):
        return "fixed", one(name, spec)
    keys = set(spec)
    if keys == {"values"}:
        vals = spec["values"]
        if not isinstance(vals, list) or not vals:
            raise InvalidInputError(f"{name}.values", vals, "a non-empty list")
        return "values", [one(f"{name}.values[{i}]", x) for i, x in enumerate(vals)]
    if keys == {"axes"} and vector:
        axes = spec["axes"]
        if not isinstance(axes, list) or not axes:
            raise InvalidInputError(f"{name}.axes", axes, "a list of lists of numbers")
        grid = [_vector(f"{name}.axes[{i}]", a) for i, a in enumerate(axes)]
        return "values", [list(p) for p in itertools.product(*grid)]
    if keys == {"low", "high"}:
        if kind != "random":
            raise InvalidInputError(name, spec, "values or axes in a grid sweep (low/high "
                                    "needs kind = 'random')")
        return "uniform", (one(f"{name}.low", spec["low"]), one(f"{name}.high", spec["high"]))
    raise InvalidInputError(name, spec, "a value, { values = [...] }, { axes = [...] } or "
                            "{ low = ..., high = ... }")


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file (format in the module docstring)."""
    try:
        text = Path(path).read_bytes()
    except OSError as exc:
        raise InvalidInputError("sweep", str(path), f"a readable sweep file ({exc.strerror})") \
            from exc
    try:
        data = tomllib.loads(text.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InvalidInputError("sweep", str(path), f"a TOML sweep file ({exc})") from exc
    return sweep_from_dict(data, source=str(path), base=Path(path).parent)


def sweep_from_dict(data: Mapping[str, Any], *, source: str = "sweep",
                    base: Path | None = None) -> Sweep:
    """A :class:`Sweep` from the parsed tables ``problem``, ``solver`` and ``sweep``."""
    extra = set(data) - {"problem", "solver", "sweep"}
    if extra:
        raise InvalidInputError("sweep", sorted(extra), "tables among problem, solver, sweep")
    popts = _table(data, "problem", PROBLEM_KEYS, source)
    if "model" not in popts:
        raise InvalidInputError("problem.model", None, "a model name, file.toml or file.py:f")
    if base is not None:
        popts["base"] = str(base)
    solver = _table(data, "solver", SOLVER_KEYS, source)
    sw = _table(data, "sweep", SWEEP_KEYS, source)
    kind = sw.get("kind", "grid")
    if kind not in KINDS:
        raise ChoiceError("sweep.kind", kind, KINDS)
    chunk = sw.get("chunk", 64)
    if not isinstance(chunk, int) or isinstance(chunk, bool) or chunk < 1:
        raise InvalidInputError("sweep.chunk", chunk, "a positive integer")
    if "target" not in sw:
        raise InvalidInputError("sweep.target", None, "targets: a value, values, axes or "
                                "low/high")
    pr = _build_problem(popts)
    specs = {
        "target": _alternatives("sweep.target", sw["target"], True, kind),
        "c0": _alternatives("sweep.c0", sw["c0"], True, kind) if "c0" in sw
        else ("fixed", list(pr.default_start())),
        "kappa": _alternatives("sweep.kappa", sw.get("kappa", _DEFAULTS["kappa"]), False, kind),
        "h": _alternatives("sweep.h", sw.get("h", _DEFAULTS["h"]), False, kind),
    }
    if kind == "grid":
        axes = [v if how == "values" else [v] for how, v in specs.values()]
        rows = list(itertools.product(*axes))
        targets = np.array([r[0] for r in rows], dtype=np.float64)
        c0s = np.array([r[1] for r in rows], dtype=np.float64)
        kappas = np.array([r[2] for r in rows], dtype=np.float64)
        hs = np.array([r[3] for r in rows], dtype=np.float64)
    else:
        seed = sw.get("seed")
        if not isinstance(seed, int) or isinstance(seed, bool):
            raise InvalidInputError("sweep.seed", seed, "an integer (random sweeps are seeded)")
        P = sw.get("samples")
        if not isinstance(P, int) or isinstance(P, bool) or P < 1:
            raise InvalidInputError("sweep.samples", P, "a positive integer")
        rng = np.random.default_rng(seed)
        cols = {}
        for name, (how, v) in specs.items():
            if how == "fixed":
                cols[name] = np.tile(np.asarray(v, dtype=np.float64), (P, 1))
            elif how == "values":
                vals = np.asarray(v, dtype=np.float64)
                cols[name] = vals[rng.integers(0, len(vals), P)].reshape(P, -1)
            else:
                lo, hi = (np.atleast_1d(np.asarray(x, dtype=np.float64)) for x in v)
                if lo.shape != hi.shape:
                    raise InvalidInputError(f"sweep.{name}", {"low": v[0], "high": v[1]},
                                            "low and high of the same length")
                cols[name] = rng.uniform(lo, hi, (P, lo.size))
        targets, c0s = cols["target"], cols["c0"]
        kappas, hs = cols["kappa"][:, 0], cols["h"][:, 0]
    if targets.ndim != 2 or targets.shape[1] != pr.r:
        raise InvalidInputError("sweep.target", targets.shape, f"points of {pr.r} numbers")
    if c0s.ndim != 2 or c0s.shape[1] != pr.s:
        raise InvalidInputError("sweep.c0", c0s.shape, f"starts of {pr.s} numbers")
    canon = json.dumps({"problem": {k: v for k, v in popts.items() if k != "base"},
                        "solver": solver, "chunk": chunk,
                        "rows": [targets.tolist(), c0s.tolist(), kappas.tolist(), hs.tolist()]},
                       sort_keys=True, default=str)
    digest = hashlib.sha256(canon.encode()).hexdigest()[:16]
    return Sweep(popts, solver, np.ascontiguousarray(targets), np.ascontiguousarray(c0s),
                 kappas, hs, chunk, digest, source)


_PROBLEMS: dict[str, Problem] = {}


def _build_problem(opts: Mapping[str, Any]) -> Problem:
    """A Problem from ``[problem]`` options, built once per process (Dask workers reuse it)."""
    from .modelfile import platform_basis, resolve_model

    key = json.dumps(dict(opts), sort_keys=True, default=str)
    if key in _PROBLEMS:
        return _PROBLEMS[key]
    base = Path(opts["base"]) if "base" in opts else None
    lengths = _vector("problem.lengths", opts["lengths"]) if "lengths" in opts else None
    model = resolve_model(opts["model"], lengths=lengths, params=opts.get("params"), base=base)
    T = _number("problem.T", opts["T"]) if "T" in opts and model.n else None
    basis = platform_basis(model, opts.get("basis"), opts.get("basis_size"), T)
    q0 = _vector("problem.q0", opts["q0"]) if "q0" in opts else None
    pr = Problem(model, basis, q0=q0, steps=opts.get("steps", 200),
                 metric=opts.get("metric", "coefficients"))
    _PROBLEMS[key] = pr
    return pr


# --- running ------------------------------------------------------------------------------
def solve_chunk(sweep: Sweep, index: int, problem: Problem | None = None) -> pd.DataFrame:
    """Solve the rows of chunk ``index`` with :func:`~endoik.solve_many` (one call for each
    distinct ``(kappa, h)``) and return one table row per sweep row."""
    pr = sweep.problem() if problem is None else problem
    rows = np.arange(sweep.chunk_rows(index).start, sweep.chunk_rows(index).stop)
    P, s, r = rows.size, pr.s, pr.r
    status = np.empty(P, dtype=object)
    its = np.zeros(P, dtype=np.int64)
    evals = np.zeros(P, dtype=np.int64)
    err = np.zeros(P)
    C = np.zeros((P, s))
    pairs = np.c_[sweep.kappas[rows], sweep.hs[rows]]
    for kap, h in dict.fromkeys(map(tuple, pairs.tolist())):
        sel = np.flatnonzero((pairs[:, 0] == kap) & (pairs[:, 1] == h))
        kw = dict(sweep.solver)
        if kw.get("inverse", "sri") == "sri":
            kw["kappa"] = kap
        res = solve_many(pr, sweep.targets[rows[sel]], sweep.c0s[rows[sel]], h=h, **kw)
        status[sel] = res.status
        its[sel] = res.iterations
        evals[sel] = res.evaluations
        err[sel] = res.final_error
        C[sel] = res.c
    cols: dict[str, Any] = {"row": rows.astype(np.int64), "chunk": np.full(P, index)}
    cols |= {f"target_{j}": sweep.targets[rows, j] for j in range(r)}
    cols |= {f"c0_{j}": sweep.c0s[rows, j] for j in range(s)}
    cols |= {"kappa": sweep.kappas[rows], "h": sweep.hs[rows], "status": status.astype(str),
             "iterations": its, "evaluations": evals, "final_error": err}
    cols |= {f"c_{j}": C[:, j] for j in range(s)}
    return pd.DataFrame(cols)


def _chunk_path(out_dir: Path, index: int) -> Path:
    return out_dir / f"chunk-{index:05d}.parquet"


def _write_parquet_atomic(frame: pd.DataFrame, path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        pq.write_table(pa.Table.from_pandas(frame, preserve_index=False), tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _run_chunk(sweep: Sweep, index: int, out_dir: str, threads: int | None) -> int:
    """Dask task: solve chunk ``index`` and write it atomically; returns the index."""
    if threads is not None:
        import numba

        numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    frame = solve_chunk(sweep, index, _build_problem(sweep.problem_options))
    _write_parquet_atomic(frame, _chunk_path(Path(out_dir), index))
    return index


def _manifest(sweep: Sweep, out_dir: Path) -> None:
    path = out_dir / "sweep.json"
    info = {"digest": sweep.digest, "rows": sweep.rows, "chunks": sweep.chunks,
            "chunk": sweep.chunk, "source": sweep.source}
    if path.exists():
        old = json.loads(path.read_text())
        if old.get("digest") != sweep.digest:
            raise InvalidInputError("out_dir", str(out_dir), "an empty folder or one holding "
                                    "this same sweep (it holds chunks of a different sweep, "
                                    f"digest {old.get('digest')})")
        return
    tmp = path.with_name(f".sweep.json.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(info, indent=1))
    os.replace(tmp, path)


def run_sweep(path: str | Path | Sweep, out_dir: str | Path, *, scheduler: str | None = None,
              progress: bool = False, workers: int = 2,
              chunks: Iterable[int] | None = None) -> SweepSummary:
    """Run a sweep file on Dask and write each finished chunk to ``out_dir`` as Parquet.

    ``scheduler`` is the address of a running Dask scheduler (``tcp://host:8786``); None
    starts a local cluster of ``workers`` processes (one thread each) for this call.
    Chunks already in ``out_dir`` are skipped, so rerunning an interrupted sweep finishes it;
    ``chunks`` restricts the run to some chunk indices. ``progress`` shows a bar of chunks.
    """
    from dask.distributed import Client, LocalCluster, as_completed

    sweep = path if isinstance(path, Sweep) else load_sweep(path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _manifest(sweep, out)
    wanted = list(range(sweep.chunks)) if chunks is None else sorted(set(chunks))
    for i in wanted:
        if not 0 <= i < sweep.chunks:
            raise InvalidInputError("chunks", i, f"chunk indices in [0, {sweep.chunks})")
    skipped = [i for i in wanted if _chunk_path(out, i).exists()]
    todo = [i for i in wanted if i not in skipped]
    ran: list[int] = []
    label = scheduler or f"local cluster ({workers} processes)"
    if todo:
        cluster = None
        if scheduler is None:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0")
            client = Client(cluster)
            threads: int | None = max(1, (os.cpu_count() or 1) // workers)
        else:
            client = Client(scheduler)
            threads = None
        try:
            remote = client.scatter(sweep, broadcast=True)
            futures = [client.submit(_run_chunk, remote, i, str(out), threads, pure=False,
                                     key=f"endoik-chunk-{sweep.digest}-{i}") for i in todo]
            bar = None
            if progress:
                from tqdm import tqdm

                bar = tqdm(total=len(wanted), initial=len(skipped), unit="chunk",
                           desc="sweep")
            for fut in as_completed(futures):
                ran.append(int(fut.result()))
                if bar is not None:
                    bar.update(1)
            if bar is not None:
                bar.close()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    files = [_chunk_path(out, i) for i in range(sweep.chunks) if _chunk_path(out, i).exists()]
    return SweepSummary(out, sweep.rows, sweep.chunks, skipped, sorted(ran), files, label)


def load_results(out_dir: str | Path) -> pd.DataFrame:
    """All chunks written so far in ``out_dir``, one row per sweep row, ordered by row."""
    files = sorted(Path(out_dir).glob("chunk-*.parquet"))
    if not files:
        return pd.DataFrame()
    frame = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
    return frame.sort_values("row", kind="stable").reset_index(drop=True)
