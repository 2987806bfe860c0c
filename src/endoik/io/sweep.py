"""Sweeps: many solves over a grid or a seeded random sample, on Dask, into a Parquet folder.

A sweep file is TOML, read as data (``tomllib``; numbers may be written as constant
expressions such as ``"2*pi"``, read by :func:`endoik.expressions.parse_number`, never by
``eval``)::

    [problem]                       # as in a problem file (see endoik.io.config.build_problem):
    model = "chained-form"          # model, basis, basis_size, T, steps, q0, metric, params,
    steps = 200                     # lengths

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
the length of ``c0`` depends on it), ``kappa`` and ``h`` too (0.5 and 0.1).

A ``model = "file.py:factory"`` spec **imports and runs that Python file**, in this process
and on every Dask worker: name only files you trust. TOML model files are data.

Everything is checked before a cluster starts (every problem is built, every solver setting
checked as :func:`endoik.solve` checks it, the output folder tested), so a refused sweep
leaves nothing behind. Rows are split into chunks; each chunk runs
:func:`endoik.solve_many` (one call for each distinct problem, ``kappa`` and ``h``) on a Dask
worker and is written atomically to ``OUT/chunk-NNNNN.parquet`` with a record
``OUT/_chunk-NNNNN.json`` (its row count and SHA-256). ``OUT/_sweep.json`` holds the sweep's
digest, which covers the sweep file's tables and the contents of the model file it names, so
a changed sweep or an edited model is refused rather than mixed in. A rerun skips the chunks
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
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import math
import os
import re
import stat
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from endoik import _validate as v
from endoik._io import FolderLock, Progress, check_output, jsonable, read_regular, write_atomic
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError
from endoik.io.config import (
    BUILD_KEYS,
    build_problem,
    check_solver,
    model_sources,
    parse_number,
    parse_target,
    relabel,
)
from endoik.problem.problem import Problem
from endoik.solve.solver import solve_many

__all__ = ["Sweep", "SweepSummary", "load_results", "load_sweep", "run_sweep", "solve_chunk",
           "sweep_from_dict"]

KINDS = ("grid", "random")
PROBLEM_KEYS = tuple(k for k in BUILD_KEYS)
SOLVER_KEYS = ("tol", "max_iter", "inverse", "step", "h_max", "grow", "shrink", "h_min",
               "rcond", "div_bound", "verify", "max_refinements")
SWEEP_KEYS = ("kind", "chunk", "seed", "samples", "target", "c0", "kappa", "h", "basis_size",
              "params")
MANIFEST = "_sweep.json"
#: How long to wait for a Dask scheduler given by address before refusing it.
SCHEDULER_TIMEOUT = "10s"
_DEFAULTS = {"kappa": 0.5, "h": 0.1}
_FORMAT = 3
#: The files of a sweep folder: chunks, their records, the manifest, and the hidden
#: temporary files of a writer that was killed (``.NAME.<pid>...tmp...``).
_CHUNK = re.compile(r"chunk-(\d{5,})\.parquet")
_RECORD = re.compile(r"_chunk-(\d{5,})\.json")
_TEMPORARY = re.compile(r"\.(?:_?chunk-\d{5,}|_sweep)\..*tmp.*")
#: Most bytes of a sweep file, a manifest or a chunk record.
FILE_LIMIT = 16 << 20
#: Most bytes of one chunk file.
CHUNK_LIMIT = 4 << 30


def _where(source: str, table: str, key: str) -> str:
    return f"{source}: [{table}] {key}"


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep: the problem options, the solver settings and every row's inputs.

    ``targets`` (P, r), ``c0s`` (P, s) (padded with NaN where a row's problem has fewer
    coefficients), ``kappas`` (P,), ``hs`` (P,); ``variants`` holds the problem options of
    each distinct problem and ``variant`` (P,) the index of each row's; ``chunk`` rows per
    chunk.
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
    variants: tuple[dict[str, Any], ...] = ()
    variant: NDArray[np.int64] | None = None
    varied: tuple[str, ...] = ()

    @property
    def rows(self) -> int:
        return int(self.targets.shape[0])

    @property
    def chunks(self) -> int:
        return -(-self.rows // self.chunk)

    def chunk_rows(self, index: int) -> range:
        """Row indices of chunk ``index``."""
        return range(index * self.chunk, min(self.rows, (index + 1) * self.chunk))

    def options(self, variant: int = 0) -> dict[str, Any]:
        """The problem options of problem ``variant``."""
        return dict(self.problem_options) | (self.variants[variant] if self.variants else {})

    def problem(self, variant: int = 0) -> Problem:
        """The :class:`~endoik.Problem` of ``variant`` (the only one unless the sweep varies
        ``basis_size`` or ``params``)."""
        return _build_problem(self.options(variant))

    def row_variants(self) -> NDArray[np.int64]:
        return self.variant if self.variant is not None else np.zeros(self.rows, np.int64)

    def solve_serial(self) -> pd.DataFrame:
        """All rows solved in this process, chunk by chunk: the reference for a Dask run."""
        return pd.concat([solve_chunk(self, i) for i in range(self.chunks)], ignore_index=True)


@dataclass(frozen=True)
class SweepSummary:
    """What :func:`run_sweep` did: chunks in all, skipped (already written) and run now, and
    over every row written so far the converged count and the iteration quantiles."""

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
def _number(name: str, value: Any) -> float:
    return parse_number(name, value)


def _vector(name: str, value: Any) -> list[float]:
    if not isinstance(value, list | tuple) or not value:
        raise InvalidInputError(name, value, "a non-empty list of numbers")
    return [_number(name, x) for x in value]


def _integer(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise InvalidTypeError(name, value, "an integer")
    return value


def _table(data: Mapping[str, Any], key: str, allowed: Iterable[str], source: str) -> dict:
    table = data.get(key, {})
    if not isinstance(table, dict):
        raise InvalidInputError(f"{source}: [{key}]", table, f"a table [{key}]")
    allowed = tuple(allowed)
    out: dict[str, Any] = {}
    spelled: dict[str, str] = {}
    for k, val in table.items():
        norm = k.replace("-", "_")
        if norm not in allowed:
            raise ChoiceError(f"{source}: [{key}] key", k, allowed)
        if norm in out:
            raise InvalidInputError(f"{source}: [{key}] {k}", val, f"one setting of {norm} "
                                    f"(it is also set as {spelled[norm]!r})")
        out[norm] = val
        spelled[norm] = k
    return out


def _alternatives(name: str, spec: Any, one: Any, kind: str, *, vector: bool = False,
                  uniform: bool = True) -> tuple[str, Any]:
    """``("fixed", v)``, ``("values", [v...])`` or ``("uniform", (low, high))``."""
    if not isinstance(spec, dict):
        return "fixed", one(name, spec)
    keys = set(spec)
    if keys == {"values"}:
        vals = spec["values"]
        if not isinstance(vals, list) or not vals:
            raise InvalidInputError(f"{name}.values", vals, "a non-empty list")
        if len(vals) > v.MAX_ROWS:
            raise InvalidInputError(f"{name}.values", f"{len(vals)} values",
                                    f"at most {v.MAX_ROWS} values")
        return "values", [one(f"{name}.values[{i}]", x) for i, x in enumerate(vals)]
    if keys == {"axes"} and vector:
        axes = spec["axes"]
        if not isinstance(axes, list) or not axes:
            raise InvalidInputError(f"{name}.axes", axes, "a list of lists of numbers")
        grid = [_vector(f"{name}.axes[{i}]", a) for i, a in enumerate(axes)]
        count = math.prod(len(g) for g in grid)
        if count > v.MAX_ROWS:
            raise InvalidInputError(f"{name}.axes", f"{count} points",
                                    f"at most {v.MAX_ROWS} grid points")
        return "values", [list(p) for p in itertools.product(*grid)]
    if keys == {"low", "high"} and uniform:
        if kind != "random":
            raise InvalidInputError(name, spec, "values or axes in a grid sweep (low/high "
                                    "needs kind = 'random')")
        lo, hi = one(f"{name}.low", spec["low"]), one(f"{name}.high", spec["high"])
        if np.shape(lo) != np.shape(hi):
            raise InvalidInputError(name, spec, "low and high of the same length")
        if np.any(np.asarray(lo) > np.asarray(hi)):
            raise InvalidInputError(name, spec, "low <= high")
        return "uniform", (lo, hi)
    allowed = "a value, { values = [...] }" + (", { axes = [...] }" if vector else "") + \
        (" or { low = ..., high = ... }" if uniform else "")
    raise InvalidInputError(name, spec, allowed)


def _kind_of_file(data: Mapping[str, Any]) -> str:
    if set(data) == {"model"}:
        return ("a model file (one [model] table); name it in a sweep file's [problem] "
                "table, model = \"FILE.toml\"")
    if not any(isinstance(val, Mapping) for val in data.values()):
        return "a problem file (top-level keys); run it with endoik solve --problem FILE"
    return "not a sweep file"


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file (format in the module docstring)."""
    try:
        text = read_regular(path, FILE_LIMIT)
    except OSError as exc:
        raise InvalidInputError("sweep", str(path), f"a readable sweep file, a regular file of "
                                f"at most {FILE_LIMIT >> 20} MiB ({exc.strerror or exc})") \
            from None
    try:
        data = tomllib.loads(text.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InvalidInputError("sweep", str(path), f"a TOML sweep file ({exc})") from None
    except RecursionError:
        raise InvalidInputError("sweep", str(path), "a TOML sweep file (it nests tables or "
                                "arrays too deeply to be read)") from None
    return sweep_from_dict(data, source=str(path), base=Path(path).parent)


def _variant_specs(sw: Mapping[str, Any], source: str, kind: str
                   ) -> dict[str, tuple[str, Any]]:
    """``basis_size`` and ``params.NAME`` alternatives of the ``[sweep]`` table."""
    specs: dict[str, tuple[str, Any]] = {}
    if "basis_size" in sw:
        specs["basis_size"] = _alternatives(_where(source, "sweep", "basis_size"),
                                            sw["basis_size"], _integer, kind, uniform=False)
    params = sw.get("params", {})
    if not isinstance(params, Mapping):
        raise InvalidInputError(_where(source, "sweep", "params"), params,
                                "a table of parameter names, e.g. { l1 = { values = [...] } }")
    for name, spec in params.items():
        specs[f"params.{name}"] = _alternatives(_where(source, "sweep", f"params.{name}"),
                                                spec, _number, kind)
    return specs


def _check_rows(source: str, rows: int, width: int) -> None:
    if rows > v.MAX_ROWS:
        raise InvalidInputError(_where(source, "sweep", "samples/values"), f"{rows} rows",
                                f"at most {v.MAX_ROWS} rows (split the sweep)")
    v.check_memory(_where(source, "sweep", "samples/values"), 8.0 * rows * (width + 8) * 4,
                   f"a sweep of {rows} rows")


def sweep_from_dict(data: Mapping[str, Any], *, source: str = "sweep",
                    base: Path | None = None) -> Sweep:
    """A :class:`Sweep` from the parsed tables ``problem``, ``solver`` and ``sweep``; every
    problem is built and every solver setting checked here, before any solve."""
    extra = sorted(set(data) - {"problem", "solver", "sweep"})
    if extra or not data:
        raise InvalidInputError(source, f"tables {sorted(data)}",
                                "a sweep file with the tables [problem], [solver] and [sweep]; "
                                f"this is {_kind_of_file(data)}")
    popts = _table(data, "problem", PROBLEM_KEYS, source)
    if "model" not in popts:
        raise InvalidInputError(_where(source, "problem", "model"), None,
                                "a model name, file.toml or file.py:factory")
    if popts.get("constraints") is not None:
        raise InvalidInputError(_where(source, "problem", "constraints"), "a [constraints] "
                                "table", "no constraints in a sweep (its rows are solved by "
                                "endoik.solve_many, which takes problems without constraints; "
                                "solve a constrained problem with endoik solve --problem)")
    solver = _table(data, "solver", SOLVER_KEYS, source)
    sw = _table(data, "sweep", SWEEP_KEYS, source)
    kind = sw.get("kind", "grid")
    if kind not in KINDS:
        raise ChoiceError(_where(source, "sweep", "kind"), kind, KINDS)
    for key in ("seed", "samples"):
        if kind == "grid" and key in sw:
            raise InvalidInputError(_where(source, "sweep", key), sw[key], "no seed or samples "
                                    "in a grid sweep (its rows are the grid's points; set "
                                    "kind = 'random' for a sample)")
    swept = sw.get("params", {})
    fixed = popts.get("params")
    if isinstance(swept, Mapping) and isinstance(fixed, Mapping):
        both = sorted(set(swept) & set(fixed))
        if both:
            raise InvalidInputError(_where(source, "sweep", f"params.{both[0]}"), swept[both[0]],
                                    f"a parameter set in one table only (params.{both[0]} is "
                                    "also set in [problem] params)")
    chunk = sw.get("chunk", 64)
    if not isinstance(chunk, int) or isinstance(chunk, bool) or not 1 <= chunk <= v.MAX_ROWS:
        raise InvalidInputError(_where(source, "sweep", "chunk"), chunk,
                                f"an integer in [1, {v.MAX_ROWS}]")
    if "target" not in sw:
        raise InvalidInputError(_where(source, "sweep", "target"), None,
                                "targets: a value, values, axes or low/high")
    try:
        solver = check_solver(solver)
    except InvalidInputError as exc:
        raise relabel(exc, _where(source, "solver", exc.parameter)) from None
    variant_specs = _variant_specs(sw, source, kind)
    specs: dict[str, tuple[str, Any]] = {
        "target": _alternatives(_where(source, "sweep", "target"), sw["target"], _vector,
                                kind, vector=True),
        "c0": _alternatives(_where(source, "sweep", "c0"), sw["c0"], _vector, kind,
                            vector=True) if "c0" in sw else ("default", None),
        "kappa": _alternatives(_where(source, "sweep", "kappa"),
                               sw.get("kappa", _DEFAULTS["kappa"]), _number, kind),
        "h": _alternatives(_where(source, "sweep", "h"), sw.get("h", _DEFAULTS["h"]),
                           _number, kind),
    }
    if "basis_size" in variant_specs and variant_specs["basis_size"][0] != "fixed" and \
            "c0" in sw:
        raise InvalidInputError(_where(source, "sweep", "c0"), sw["c0"],
                                "no c0 when basis_size varies (the length of c0 depends on "
                                "it; each problem starts from its default)")
    names = [*variant_specs, *specs]
    all_specs = {**variant_specs, **specs}
    if kind == "grid":
        axes = [val if how == "values" else [val] for how, val in all_specs.values()]
        count = math.prod(len(a) for a in axes)
        _check_rows(source, count, 16)
        columns: list[Iterable[Any]] = \
            list(zip(*itertools.product(*axes), strict=True)) if count else [[] for _ in axes]
        cols: dict[str, list[Any]] = {n: list(c) for n, c in zip(names, columns, strict=True)}
        rows = count
    else:
        seed = sw.get("seed")
        if not isinstance(seed, int) or isinstance(seed, bool):
            raise InvalidInputError(_where(source, "sweep", "seed"), seed,
                                    "an integer (random sweeps are seeded)")
        samples = sw.get("samples")
        if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
            raise InvalidInputError(_where(source, "sweep", "samples"), samples,
                                    "a positive integer")
        rows = samples
        _check_rows(source, rows, 16)
        rng = np.random.default_rng(seed)
        cols = {}
        for name, (how, val) in all_specs.items():
            if how in ("fixed", "default"):
                cols[name] = [val] * rows
            elif how == "values":
                cols[name] = [val[i] for i in rng.integers(0, len(val), rows)]
            else:
                lo, hi = (np.atleast_1d(np.asarray(x, dtype=np.float64)) for x in val)
                drawn = rng.uniform(lo, hi, (rows, lo.size))
                cols[name] = [list(d) if isinstance(val[0], list) else float(d[0])
                              for d in drawn]
    # the distinct problems, each built (and so checked) now
    variant_keys = [k for k in variant_specs]
    combos = list(zip(*(cols[k] for k in variant_keys), strict=True)) if variant_keys else \
        [()] * rows
    index: dict[tuple, int] = {}
    variant = np.empty(rows, dtype=np.int64)
    for i, combo in enumerate(combos):
        variant[i] = index.setdefault(tuple(combo), len(index))
    variants: list[dict[str, Any]] = []
    problems: list[Problem] = []
    for combo in index:
        over: dict[str, Any] = {}
        given = popts.get("params")
        params = dict(given or {}) if given is None or isinstance(given, Mapping) else None
        for key, val in zip(variant_keys, combo, strict=True):
            if key == "basis_size":
                over["basis_size"] = int(val)
            else:
                if params is None:
                    raise InvalidInputError(_where(source, "problem", "params"),
                                            popts.get("params"), "a table of numbers")
                params[key.split(".", 1)[1]] = float(val)
        if params is not None and any(k.startswith("params.") for k in variant_keys):
            over["params"] = params
        opts = dict(popts) | over
        try:
            problems.append(_build_problem(opts | {"base": str(base)} if base else opts))
        except InvalidInputError as exc:
            in_sweep = exc.parameter in over or (exc.parameter.startswith("params")
                                                 and "params" in over)
            raise relabel(exc, _where(source, "sweep" if in_sweep else "problem",
                                      exc.parameter)) from None
        variants.append(over)
    r = problems[0].r
    s_max = max(p.s for p in problems)
    targets = np.array(cols["target"], dtype=np.float64).reshape(rows, -1)
    task = problems[0].task
    if task is not None and task.is_pose and targets.shape[1] in (6, 16) and \
            targets.shape[1] != r:
        # poses as x y z roll pitch yaw or a 4x4 matrix row-major, each made the flat target
        where = _where(source, "sweep", "target")
        targets = np.array([parse_target(problems[0], row.tolist(), where) for row in targets])
    if targets.shape[1] != r:
        expected = f"points of {r} numbers"
        if task is not None and task.is_pose:
            expected = (f"poses: 6 numbers x y z roll pitch yaw (URDF's fixed-axis rpy), "
                        f"16 (a 4x4 pose row-major) or the flat target of {r} (p, R "
                        "row-major)")
        raise InvalidInputError(_where(source, "sweep", "target"), f"points of "
                                f"{targets.shape[1]} numbers", expected)
    c0s = np.full((rows, s_max), np.nan)
    if specs["c0"][0] == "default":
        for j, pr in enumerate(problems):
            c0s[np.ix_(variant == j, np.arange(pr.s))] = pr.default_start()
    else:
        given = np.array(cols["c0"], dtype=np.float64).reshape(rows, -1)
        if given.shape[1] != problems[0].s or s_max != problems[0].s:
            raise InvalidInputError(_where(source, "sweep", "c0"), f"starts of "
                                    f"{given.shape[1]} numbers",
                                    f"starts of {problems[0].s} numbers (s = m b + p)")
        c0s[:] = given
    kappas = np.array(cols["kappa"], dtype=np.float64)
    hs = np.array(cols["h"], dtype=np.float64)
    for key, values in (("kappa", kappas), ("h", hs)):
        if key == "kappa" and solver.get("inverse", "sri") != "sri" and "kappa" not in sw:
            continue  # the default kappa belongs to the SRI inverse only
        for val in np.unique(values):
            try:
                check_solver(solver | {key: float(val)})
            except InvalidInputError as exc:
                raise relabel(exc, _where(source, "sweep", exc.parameter)) from None
    digest_files = {str(p): _file_digest(p) for p in model_sources(popts["model"], base)}
    canon = json.dumps({"problem": popts, "solver": solver, "chunk": chunk,
                        "variants": variants, "model_files": digest_files,
                        "rows": [targets.tolist(), np.nan_to_num(c0s, nan=1e308).tolist(),
                                 kappas.tolist(), hs.tolist(), variant.tolist()]},
                       sort_keys=True, default=str)
    digest = hashlib.sha256(canon.encode()).hexdigest()[:16]
    if base is not None:
        popts = popts | {"base": str(base)}
    varied = tuple(k for k in variant_keys if variant_specs[k][0] != "fixed")
    return Sweep(popts, solver, np.ascontiguousarray(targets), np.ascontiguousarray(c0s),
                 kappas, hs, chunk, digest, source, tuple(variants), variant, varied)


def _file_digest(path: Path) -> str:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return "unreadable"


_PROBLEMS: dict[str, Problem] = {}


def _build_problem(opts: Mapping[str, Any]) -> Problem:
    """A Problem from ``[problem]`` options, built once per process (Dask workers reuse it)."""
    key = json.dumps(dict(opts), sort_keys=True, default=str)
    if key in _PROBLEMS:
        return _PROBLEMS[key]
    opts = dict(opts)
    base = Path(opts.pop("base")) if "base" in opts else None
    pr = build_problem(opts, base=base)
    _PROBLEMS[key] = pr
    return pr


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
    distinct problem, ``kappa`` and ``h``) and return one table row per sweep row.
    ``problem`` may be given for a sweep of one problem (it is then used as is)."""
    rows = np.arange(sweep.chunk_rows(index).start, sweep.chunk_rows(index).stop)
    variant = sweep.row_variants()[rows]
    P, s_max = rows.size, sweep.c0s.shape[1]
    status = np.empty(P, dtype=object)
    its = np.zeros(P, dtype=np.int64)
    evals = np.zeros(P, dtype=np.int64)
    err = np.zeros(P)
    C = np.full((P, s_max), np.nan)
    keys = np.c_[variant, sweep.kappas[rows], sweep.hs[rows]]
    for var, kap, h in dict.fromkeys(map(tuple, keys.tolist())):
        j = int(var)
        pr = problem if problem is not None and len(sweep.variants) <= 1 else sweep.problem(j)
        sel = np.flatnonzero((variant == j) & (keys[:, 1] == kap) & (keys[:, 2] == h))
        res = solve_many(pr, sweep.targets[rows[sel]], sweep.c0s[rows[sel], : pr.s],
                         **_solver_kwargs(sweep.solver, kap, h))
        status[sel] = np.asarray(res.status).astype(str)
        its[sel] = res.iterations
        evals[sel] = getattr(res, "evaluations", res.iterations)
        err[sel] = res.final_error
        C[np.ix_(sel, np.arange(pr.s))] = res.c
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
             "final_error": err}
    cols |= {f"c_{j}": C[:, j] for j in range(s_max)}
    return pd.DataFrame(cols)


def _chunk_path(out_dir: Path, index: int) -> Path:
    return out_dir / f"chunk-{index:05d}.parquet"


def _record_path(out_dir: Path, index: int) -> Path:
    return out_dir / f"_chunk-{index:05d}.json"


def _sha256(path: Path) -> str:
    """SHA-256 of a chunk file, read only if it is a regular file (OSError otherwise)."""
    return hashlib.sha256(read_regular(path, CHUNK_LIMIT)).hexdigest()


def _read_json(path: Path) -> Any:
    """A record of the folder (manifest or chunk record): a regular file of bounded size
    holding JSON; OSError or ValueError otherwise (a record nested too deeply included)."""
    try:
        return json.loads(read_regular(path, FILE_LIMIT))
    except RecursionError:
        raise ValueError(f"{path.name} nests too deeply") from None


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
    path = _chunk_path(out, index)
    _write_parquet_atomic(frame, path)
    record = {"digest": sweep.digest, "chunk": index, "rows": len(frame),
              "sha256": _sha256(path)}
    write_atomic(_record_path(out, index), json.dumps(record) + "\n")
    return index


def chunk_ok(sweep: Sweep, out_dir: str | Path, index: int) -> bool:
    """Whether chunk ``index`` in ``out_dir`` is complete: its file and its record exist, and
    the record's digest, row count and SHA-256 match this sweep and the file."""
    out = Path(out_dir)
    path, rec = _chunk_path(out, index), _record_path(out, index)
    try:
        record = _read_json(rec)
        return (isinstance(record, dict) and record.get("digest") == sweep.digest
                and record.get("rows") == len(sweep.chunk_rows(index))
                and record.get("sha256") == _sha256(path))
    except (OSError, ValueError):
        return False


def _manifest_info(sweep: Sweep, out: Path) -> dict[str, Any]:
    """The manifest: the sweep's digest and sizes, and the chunk files now in ``out``."""
    files = sorted(p.name for p in out.glob("chunk-*.parquet"))
    return {"format": _FORMAT, "digest": sweep.digest, "rows": sweep.rows,
            "chunks": sweep.chunks, "chunk": sweep.chunk, "source": sweep.source,
            "files": files}


def _foreign(sweep: Sweep, out: Path) -> None:
    """Refuse a folder holding anything but this sweep's files: a stranger's file would be
    read by ``pandas.read_parquet(OUT)`` with the chunks (or make it fail)."""
    for entry in sorted(os.scandir(out), key=lambda e: e.name):
        name = entry.name
        match = _CHUNK.fullmatch(name) or _RECORD.fullmatch(name)
        if _TEMPORARY.fullmatch(name) and entry.is_file(follow_symlinks=False):
            continue
        if match is None and name != MANIFEST:
            raise InvalidInputError("out", str(out), "a folder holding only this sweep's files "
                                    f"(it holds {name!r}; choose an empty folder or another "
                                    "one)")
        if not stat.S_ISREG(entry.stat(follow_symlinks=False).st_mode):
            raise InvalidInputError("out", str(out), f"a folder whose {name} is a regular file "
                                    "(it is a link, a folder or a device; remove it)")


def _check_out(sweep: Sweep, out: Path) -> bool:
    """Check ``out`` before any work: a writable folder, empty or holding this sweep and
    nothing else. Returns whether the manifest must be (re)written."""
    check_output("out", out, folder=True)
    if not out.exists():
        return True
    try:
        _foreign(sweep, out)
    except OSError as exc:
        raise InvalidInputError("out", str(out), f"a readable folder ({exc.strerror or exc})"
                                ) from None
    chunks = sorted(out.glob("chunk-*.parquet"))
    path = out / MANIFEST
    if not path.exists():
        if chunks:
            raise InvalidInputError("out", str(out), "an empty folder or one holding this same "
                                    f"sweep (it holds {len(chunks)} chunk files but no "
                                    f"{MANIFEST}; choose another folder)")
        return True
    try:
        old = _read_json(path)
        digest = old.get("digest") if isinstance(old, dict) else None
    except (OSError, ValueError) as exc:
        if chunks:
            raise InvalidInputError("out", str(out), f"a folder whose {MANIFEST} can be read "
                                    f"({exc}); remove the folder or choose another") from None
        return True
    if digest == sweep.digest:
        for name in sorted(p.name for p in out.iterdir()):
            match = _CHUNK.fullmatch(name) or _RECORD.fullmatch(name)
            if match is not None and int(match.group(1)) >= sweep.chunks:
                raise InvalidInputError("out", str(out), f"a folder holding only this "
                                        f"sweep's chunks 0 to {sweep.chunks - 1} (it holds "
                                        f"{name!r}, of no chunk of this sweep; remove it or "
                                        "choose another folder)")
        return False
    if chunks:
        raise InvalidInputError("out", str(out), "an empty folder or one holding this same "
                                f"sweep (it holds {len(chunks)} chunks of a different sweep, "
                                f"digest {digest}, not {sweep.digest}: the sweep file or its "
                                "model changed; choose another folder)")
    return True  # a manifest without results: replace it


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
        return Client(scheduler, timeout=SCHEDULER_TIMEOUT), None, None, scheduler
    except Exception as exc:  # a service that is not Dask answers with anything
        text = " ".join(str(exc).split())[:200]
        raise InvalidInputError("scheduler", scheduler, f"a reachable Dask scheduler "
                                f"({type(exc).__name__}: {text})") from None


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
    """
    sweep = path if isinstance(path, Sweep) else load_sweep(path)
    out = Path(out_dir)
    wanted = list(range(sweep.chunks)) if chunks is None else sorted(set(chunks))
    for i in wanted:
        if isinstance(i, bool) or not isinstance(i, int | np.integer) or \
                not 0 <= i < sweep.chunks:
            raise InvalidInputError("chunks", i, f"chunk indices in [0, {sweep.chunks})")
    _check_out(sweep, out)  # before the folder is made or locked: a refusal leaves it as it was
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
            fresh = _check_out(sweep, out)  # again, now that no other sweep can write here
            skipped = [i for i in wanted if chunk_ok(sweep, out, i)]
            todo = [i for i in wanted if i not in skipped]
            label = scheduler or f"local cluster ({workers} processes)"
            if todo:
                client, cluster, threads, label = _connect(scheduler, workers)
            try:
                if fresh:
                    write_atomic(out / MANIFEST, json.dumps(_manifest_info(sweep, out),
                                                            indent=1) + "\n")
                started = True
                for i in todo:  # a chunk that does not verify is redone from scratch
                    _chunk_path(out, i).unlink(missing_ok=True)
                    _record_path(out, i).unlink(missing_ok=True)
            except OSError as exc:
                raise InvalidInputError("out", str(out), "a writable folder "
                                        f"({exc.strerror or exc})") from None
            if client is not None:  # connected (by _connect) exactly when there is work
                ran, error = _run_on(client, sweep, todo, out, threads, progress,
                                     len(wanted), len(skipped))
            _finish(sweep, out)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        if made and not started:
            with contextlib.suppress(OSError):
                out.rmdir()  # made for this run, refused before anything was written
    files = [_chunk_path(out, i) for i in range(sweep.chunks) if _chunk_path(out, i).exists()]
    frame = load_results(out, sweep)
    stats: dict[str, Any] = {}
    if len(frame):
        q = frame["iterations"].quantile([0.5, 0.9]).to_numpy()
        stats = {"written": len(frame), "converged": int((frame["status"] == "converged").sum()),
                 "iterations": {"50%": float(q[0]), "90%": float(q[1]),
                                "max": float(frame["iterations"].max())}}
    return SweepSummary(out, sweep.rows, sweep.chunks, skipped, sorted(ran), files, label,
                        error=error, **stats)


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


def _finish(sweep: Sweep, out: Path) -> None:
    """Remove chunk files whose record does not verify (a writer killed between the chunk and
    its record) and write the manifest listing exactly the chunks left, which are the
    files ``pandas.read_parquet(OUT)`` reads."""
    for path in sorted(out.glob("chunk-*.parquet")):
        match = _CHUNK.fullmatch(path.name)
        if match is None or not chunk_ok(sweep, out, int(match.group(1))):
            with contextlib.suppress(OSError):
                path.unlink()
    try:
        write_atomic(out / MANIFEST, json.dumps(_manifest_info(sweep, out), indent=1) + "\n")
    except OSError as exc:
        raise InvalidInputError("out", str(out), f"a writable folder ({exc.strerror or exc})"
                                ) from None


def load_results(out_dir: str | Path, sweep: Sweep | None = None) -> pd.DataFrame:
    """All complete chunks in ``out_dir``, one row per sweep row, ordered by row.

    A chunk counts when its record verifies (row count and SHA-256; against ``sweep`` when
    given, else against the folder's ``_sweep.json``); the indices of chunks left out are in
    ``frame.attrs["missing_chunks"]``. ``pandas.read_parquet(out_dir)`` reads the same files
    without these checks.
    """
    out = Path(out_dir)
    digest = sweep.digest if sweep is not None else None
    if digest is None:
        try:
            info = _read_json(out / MANIFEST)
            digest = info.get("digest") if isinstance(info, dict) else None
        except (OSError, ValueError):
            digest = None
    frames, missing = [], []
    for path in sorted(out.glob("chunk-*.parquet")):
        match = _CHUNK.fullmatch(path.name)
        index = int(match.group(1)) if match else -1
        try:
            record = _read_json(_record_path(out, index))
            ok = (isinstance(record, dict) and record.get("digest") == digest
                  and record.get("sha256") == _sha256(path)
                  and (sweep is None or record.get("rows") == len(sweep.chunk_rows(index))))
        except (OSError, ValueError, IndexError):
            ok = False
        if ok:
            frames.append(pd.read_parquet(path))
        else:
            missing.append(index)
    if not frames:
        frame = pd.DataFrame()
    else:
        frame = pd.concat(frames, ignore_index=True)
        frame = frame.sort_values("row", kind="stable").reset_index(drop=True)
    frame.attrs["missing_chunks"] = missing
    return frame

