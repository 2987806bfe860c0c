"""The plan of a sweep: its problems, solver settings and every row's inputs, all checked.

A sweep file (format in :mod:`endoik.io.sweep`) is read into a :class:`Sweep` by
:func:`load_sweep`: every problem is built and every solver setting checked as
:func:`endoik.solve` checks it, before any solve; the rows of a grid are its points, those
of a random sweep a seeded sample.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from endoik import _validate as v
from endoik._io import read_regular
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError
from endoik.expressions import parse_number
from endoik.io.config import BUILD_KEYS, build_problem, scene_sources
from endoik.io.modelspec import model_sources
from endoik.io.numbers import parse_target, relabel
from endoik.io.solverkeys import check_solver
from endoik.io.sweep_folder import FILE_LIMIT
from endoik.problem.problem import Problem

__all__ = ["KINDS", "PROBLEM_KEYS", "SOLVER_KEYS", "SWEEP_KEYS", "Sweep", "load_sweep",
           "sweep_from_dict", "sweep_problem"]


KINDS = ("grid", "random")


PROBLEM_KEYS = tuple(k for k in BUILD_KEYS)


SOLVER_KEYS = ("tol", "max_iter", "inverse", "step", "h_max", "grow", "shrink", "h_min",
               "rcond", "div_bound", "verify", "max_refinements")


SWEEP_KEYS = ("kind", "chunk", "seed", "samples", "target", "c0", "kappa", "h", "basis_size",
              "params")


_DEFAULTS = {"kappa": 0.5, "h": 0.1}


def _where(source: str, table: str, key: str) -> str:
    return f"{source}: [{table}] {key}"


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep: the problem options, the solver settings and every row's inputs.

    ``targets`` (P, r), ``c0s`` (P, s) (padded with NaN where a row's problem has fewer
    coefficients), ``kappas`` (P,), ``hs`` (P,); ``variants`` holds the problem options of
    each distinct problem and ``variant`` (P,) the index of each row's; ``chunk`` rows per
    chunk.

    Parameters
    ----------
    problem_options : dict
        The ``[problem]`` options (with ``base``, the folder of relative file names).
    solver : dict
        The checked solver settings.
    targets, c0s, kappas, hs : ndarray
        Every row's target, start, ``kappa`` and ``h``.
    chunk : int
        Rows per chunk.
    digest : str
        The sweep's digest (its tables and the contents of its model file).
    source : str
        The sweep file.
    variants : tuple of dict
        The options each distinct problem overrides.
    variant : ndarray, optional
        Each row's problem.
    varied : tuple of str
        The problem options that vary (``basis_size``, ``params.NAME``).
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
        return sweep_problem(self.options(variant))

    def row_variants(self) -> NDArray[np.int64]:
        return self.variant if self.variant is not None else np.zeros(self.rows, np.int64)

    def solve_serial(self) -> pd.DataFrame:
        """All rows solved in this process, chunk by chunk: the reference for a Dask run."""
        from endoik.io.sweep import solve_chunk

        return pd.concat([solve_chunk(self, i) for i in range(self.chunks)], ignore_index=True)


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
    """Read and check a sweep file (format in the module docstring).

    Parameters
    ----------
    path : str or Path
        The sweep file.

    Returns
    -------
    Sweep
        The checked sweep.

    Raises
    ------
    InvalidInputError
        A file that cannot be read or is not a TOML sweep file, or what
        :func:`sweep_from_dict` refuses.
    """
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
    """A :class:`Sweep` from the parsed tables ``problem``, ``solver`` and ``sweep``.

    Every problem is built and every solver setting checked here, before any solve.

    Parameters
    ----------
    data : Mapping
        The tables of a sweep file (format in :mod:`endoik.io.sweep`), as ``tomllib`` reads
        them.
    source : str
        What the tables came from (the sweep file's name), for the error messages.
    base : Path, optional
        The folder that relative model file names are taken relative to.

    Returns
    -------
    Sweep
        The checked sweep, every row's inputs and its digest.

    Raises
    ------
    InvalidInputError
        A table or key that a sweep does not take, a value out of range, a problem that cannot
        be built or solver settings :func:`endoik.solve` refuses; the error names the table
        and the key.
    """
    head = _heading(data, source)
    sw = head.sweep
    try:
        solver = check_solver(head.solver)
    except InvalidInputError as exc:
        raise relabel(exc, _where(source, "solver", exc.parameter)) from None
    variant_specs, specs = _row_specs(sw, source, head.kind)
    cols, rows = _columns({**variant_specs, **specs}, head, source)
    variant, variants, problems = _problems(cols, variant_specs, head.problem, rows,
                                            (source, base))
    if problems[0].model.robot is not None:
        solver, cols = _robot_defaults(solver, head, cols, rows)
    targets = _targets(cols["target"], problems[0], rows, source)
    c0s = _starts(specs["c0"][0] == "default", cols, problems, variant, source)
    kappas = np.array(cols["kappa"], dtype=np.float64)
    hs = np.array(cols["h"], dtype=np.float64)
    _check_steps(solver, sw, {"kappa": kappas, "h": hs}, source)
    popts = head.problem
    digest_files = {str(p): _file_digest(p) for p in _sources(popts, base)}
    canon = json.dumps({"problem": popts, "solver": solver, "chunk": head.chunk,
                        "variants": variants, "model_files": digest_files,
                        "rows": [targets.tolist(), np.nan_to_num(c0s, nan=1e308).tolist(),
                                 kappas.tolist(), hs.tolist(), variant.tolist()]},
                       sort_keys=True, default=str)
    digest = hashlib.sha256(canon.encode()).hexdigest()[:16]
    if base is not None:
        popts = popts | {"base": str(base)}
    varied = tuple(k for k in variant_specs if variant_specs[k][0] != "fixed")
    return Sweep(popts, solver, np.ascontiguousarray(targets), np.ascontiguousarray(c0s),
                 kappas, hs, head.chunk, digest, source, tuple(variants), variant, varied)


@dataclass(frozen=True)
class _Heading:
    """The checked tables of a sweep file: the ``[problem]`` options, the ``[solver]``
    settings (not yet checked by :func:`check_solver`), the ``[sweep]`` table, its kind and
    its rows per chunk."""

    problem: dict[str, Any]
    solver: dict[str, Any]
    sweep: dict[str, Any]
    kind: str
    chunk: int


def _heading(data: Mapping[str, Any], source: str) -> _Heading:
    """The tables of a sweep file, each key checked against those its table takes."""
    extra = sorted(set(data) - {"problem", "solver", "sweep"})
    if extra or not data:
        raise InvalidInputError(source, f"tables {sorted(data)}",
                                "a sweep file with the tables [problem], [solver] and [sweep]; "
                                f"this is {_kind_of_file(data)}")
    popts = _table(data, "problem", PROBLEM_KEYS, source)
    if "model" not in popts:
        raise InvalidInputError(_where(source, "problem", "model"), None,
                                "a model name, file.toml or file.py:factory")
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
    return _Heading(popts, solver, sw, kind, chunk)


_Specs = dict[str, tuple[str, Any]]


def _row_specs(sw: Mapping[str, Any], source: str, kind: str) -> tuple[_Specs, _Specs]:
    """The alternatives of the problem's variants (``basis_size``, ``params.NAME``) and of
    each row's inputs (``target``, ``c0``, ``kappa``, ``h``)."""
    variant_specs = _variant_specs(sw, source, kind)
    specs: _Specs = {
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
    return variant_specs, specs


def _columns(all_specs: _Specs, head: _Heading, source: str) -> tuple[dict[str, list[Any]], int]:
    """Every row's value of each input, by name, and the number of rows: the points of the
    grid, or a sample drawn with the sweep's seed (in the order of ``all_specs``)."""
    names = list(all_specs)
    if head.kind == "grid":
        axes = [val if how == "values" else [val] for how, val in all_specs.values()]
        count = math.prod(len(a) for a in axes)
        _check_rows(source, count, 16)
        columns: list[Iterable[Any]] = \
            list(zip(*itertools.product(*axes), strict=True)) if count else [[] for _ in axes]
        return {n: list(c) for n, c in zip(names, columns, strict=True)}, count
    sw = head.sweep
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
    cols: dict[str, list[Any]] = {}
    for name, (how, val) in all_specs.items():
        if how in ("fixed", "default"):
            cols[name] = [val] * rows
        elif how == "values":
            cols[name] = [val[i] for i in rng.integers(0, len(val), rows)]
        else:
            lo, hi = (np.atleast_1d(np.asarray(x, dtype=np.float64)) for x in val)
            drawn = rng.uniform(lo, hi, (rows, lo.size))
            cols[name] = [list(d) if isinstance(val[0], list) else float(d[0]) for d in drawn]
    return cols, rows


def _problems(cols: Mapping[str, list[Any]], variant_specs: _Specs, popts: Mapping[str, Any],
              rows: int, where: tuple[str, Path | None]
              ) -> tuple[NDArray[np.int64], list[dict[str, Any]], list[Problem]]:
    """The distinct problems of the rows, each built (and so checked) now: every row's
    problem index, the options each problem overrides and the problems."""
    source, base = where
    variant_keys = list(variant_specs)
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
            pr = sweep_problem(opts | {"base": str(base)} if base else opts)
        except InvalidInputError as exc:
            in_sweep = exc.parameter in over or (exc.parameter.startswith("params")
                                                 and "params" in over)
            raise relabel(exc, _where(source, "sweep" if in_sweep else "problem",
                                      exc.parameter)) from None
        problems.append(pr)
        variants.append(over)
    return variant, variants, problems


def _targets(values: list[Any], problem: Problem, rows: int, source: str
             ) -> NDArray[np.float64]:
    """The rows' flat targets (rows, r): poses given as ``x y z roll pitch yaw`` or as a 4x4
    matrix row-major made the flat target of ``problem``'s task."""
    r = problem.r
    targets = np.array(values, dtype=np.float64).reshape(rows, -1)
    task = problem.task
    if task is not None and task.is_pose and targets.shape[1] in (6, 16) and \
            targets.shape[1] != r:
        where = _where(source, "sweep", "target")
        targets = np.array([parse_target(problem, row.tolist(), where) for row in targets])
    if targets.shape[1] != r:
        expected = f"points of {r} numbers"
        if task is not None and task.is_pose:
            expected = (f"poses: 6 numbers x y z roll pitch yaw (URDF's fixed-axis rpy), "
                        f"16 (a 4x4 pose row-major) or the flat target of {r} (p, R "
                        "row-major)")
        raise InvalidInputError(_where(source, "sweep", "target"), f"points of "
                                f"{targets.shape[1]} numbers", expected)
    return targets


def _starts(default: bool, cols: Mapping[str, list[Any]], problems: list[Problem],
            variant: NDArray[np.int64], source: str) -> NDArray[np.float64]:
    """The rows' starts (rows, s_max), padded with NaN where a row's problem has fewer
    coefficients: each problem's default start, or the ``c0`` given."""
    rows = variant.size
    s_max = max(p.s for p in problems)
    c0s = np.full((rows, s_max), np.nan)
    if default:
        for j, pr in enumerate(problems):
            c0s[np.ix_(variant == j, np.arange(pr.s))] = pr.default_start()
        return c0s
    given = np.array(cols["c0"], dtype=np.float64).reshape(rows, -1)
    if given.shape[1] != problems[0].s or s_max != problems[0].s:
        raise InvalidInputError(_where(source, "sweep", "c0"), f"starts of "
                                f"{given.shape[1]} numbers",
                                f"starts of {problems[0].s} numbers (s = m b + p)")
    c0s[:] = given
    return c0s


def _robot_defaults(solver: dict[str, Any], head: _Heading, cols: dict[str, list[Any]],
                    rows: int) -> tuple[dict[str, Any], dict[str, list[Any]]]:
    """A robot's rows solved as :func:`endoik.solve` solves its problem: ``ROBOT_KAPPA`` unless
    ``[sweep] kappa`` or ``[solver] inverse`` is given, the adaptive step unless ``step`` is."""
    from endoik.solver.options import ROBOT_KAPPA

    if "kappa" not in head.sweep and "inverse" not in head.solver:
        cols = {**cols, "kappa": [ROBOT_KAPPA] * rows}
    return (solver if "step" in head.solver else {**solver, "step": "adaptive"}), cols


def _check_steps(solver: Mapping[str, Any], sw: Mapping[str, Any],
                 values: Mapping[str, NDArray[np.float64]], source: str) -> None:
    """Check every distinct ``kappa`` and ``h`` of the rows with the solver settings (the
    default kappa only for the SRI inverse, whose parameter it is)."""
    for key, vals in values.items():
        if key == "kappa" and solver.get("inverse", "sri") != "sri" and "kappa" not in sw:
            continue  # the default kappa belongs to the SRI inverse only
        for val in np.unique(vals):
            try:
                check_solver(dict(solver) | {key: float(val)})
            except InvalidInputError as exc:
                raise relabel(exc, _where(source, "sweep", exc.parameter)) from None


def _sources(popts: Mapping[str, Any], base: Path | None) -> list[Path]:
    """The files a sweep's problem options read: the model's and the collision scenes'."""
    return [*model_sources(popts["model"], base),
            *scene_sources(popts.get("constraints"), base)]


def _file_digest(path: Path) -> str:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return "unreadable"


_PROBLEMS: dict[str, Problem] = {}


def sweep_problem(opts: Mapping[str, Any]) -> Problem:
    """A Problem from ``[problem]`` options, built once per process (Dask workers reuse it).

    Parameters
    ----------
    opts : Mapping
        Problem options, with ``base`` for the folder of relative file names.

    Returns
    -------
    Problem
        The problem (the same object for the same options).
    """
    opts = dict(opts)
    base = Path(opts.pop("base")) if "base" in opts else None
    # the files the options read are part of the key: an edited model or scene is a new problem
    files = {str(p): _file_digest(p) for p in _sources(opts, base)}
    key = json.dumps([opts, str(base), files], sort_keys=True, default=str)
    if key in _PROBLEMS:
        return _PROBLEMS[key]
    pr = build_problem(opts, base=base)
    _PROBLEMS[key] = pr
    return pr
