"""Warm start of the command line: a problem solved before rebuilt from the cache, without SymPy.

A problem's kernels come from the kernel cache (:mod:`endoik.kernels.codegen`), but building the
problem itself still took the model's factory or file (SymPy's expressions), the basis
functions (SymPy's ``lambdify``) and SymPy's import: most of a warm ``endoik solve``
that solves in milliseconds. Everything of that a solve reads is a handful of numbers: the
model's sizes, parameter values, task and structure digest (the key of its kernels), and the
text of the NumPy function SymPy printed for the basis. :func:`remember` keeps them, after a
problem was built the usual way, in a signed record of the kernel cache
(:func:`endoik.kernels.codegen.write_record`), keyed by everything they depend on: the problem's
options, the text of every file of this package, the model file's bytes (for the shipped
robots, their URDF file's), and the versions of Python, NumPy, SymPy and Numba.
:func:`recall` builds the same :class:`~endoik.Problem` from such a record: its model is a
:class:`RecordedModel`, whose expressions are built the usual way on first use; its basis
evaluates the very function SymPy printed (:class:`endoik.problem.basis_record.Printed`).

A record is written only when the problem rebuilt from it equals the problem built the usual
way, bit for bit: the basis tables, the metric, the parameters, the start, the grid and the
task. Catalogue models and TOML model files are kept; anything else (a model built by a
Python file, constraints, a weighted metric) is built the usual way every time. The trust
model is the kernel cache's own: a record is read only from a cache folder this user owns,
and only if it is signed with this user's key; the basis text it holds is run as the kernel
modules of the same folder are.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from endoik.errors import ModelError
from endoik.kernels import codegen
from endoik.kernels.cache import package_digest
from endoik.problem.basis import Basis, Lambdified
from endoik.problem.basis_record import Printed
from endoik.problem.model import Model

__all__ = ["RecordedModel", "recall", "remember"]

#: Most numbers of basis tables a record is checked on (larger problems build as usual).
MAX_CHECKED = 2_000_000


class RecordedModel(Model):
    """A :class:`~endoik.Model` known by its record (see :mod:`endoik.io.warm`): its sizes,
    parameter values and structure digest at once, its expressions (``q, u, x, G, k``,
    ``params``, ``points``, ``limits`` and all derived from them) built by ``build`` on first
    use, and checked against the record then.

    Parameters
    ----------
    record : Mapping
        The model's record: name, description, task, sizes, parameter values, structure
        digest.
    build : callable
        Builds the model the usual way, for its expressions.
    """

    def __init__(self, record: Mapping[str, Any], build: Callable[[], Model]) -> None:
        set_ = object.__setattr__
        set_(self, "name", str(record["name"]))
        set_(self, "description", str(record["description"]))
        set_(self, "task", _task(record["task"]))
        set_(self, "structure_digest", str(record["structure_digest"]))
        set_(self, "_record_sizes", tuple(int(record[k]) for k in ("n", "m", "p", "r")))
        set_(self, "_record_params", np.array(record["param_values"], dtype=np.float64))
        set_(self, "_record_named", {str(k): float(v) for k, v in record["named_params"]})
        set_(self, "_build", build)
        set_(self, "_built", None)

    @property
    def n(self) -> int:
        return int(self._record_sizes[0])

    @property
    def m(self) -> int:
        return int(self._record_sizes[1])

    @property
    def p(self) -> int:
        return int(self._record_sizes[2])

    @property
    def r(self) -> int:
        return int(self._record_sizes[3])

    @property
    def param_values(self) -> np.ndarray:
        return self._record_params.copy()

    @property
    def named_params(self) -> dict[str, float]:
        return dict(self._record_named)

    def built(self) -> Model:
        """The model itself, built the usual way (once) and checked against the record: its
        structure digest, sizes, task and parameter values."""
        model = self.__dict__["_built"]
        if model is None:
            model = self.__dict__["_build"]()
            same = (model.structure_digest == self.structure_digest
                    and (model.n, model.m, model.p, model.r) == self._record_sizes
                    and model.task == self.task
                    and np.array_equal(model.param_values, self._record_params)
                    and list(model.named_params.items()) == list(self._record_named.items()))
            if not same:
                raise ModelError(f"model {self.name!r}: the kernel cache's record of it does "
                                 "not match the model built afresh; remove the cache folder "
                                 f"{codegen.cache_dir()}")
            for key, val in vars(model).items():
                if key not in ("structure_digest", "name", "description", "task"):
                    object.__setattr__(self, key, val)
            object.__setattr__(self, "_built", model)
        return model

    def __getattr__(self, name: str) -> Any:
        # only for what the record does not hold: the expressions and what derives from them
        if name.startswith("__") or name in ("_build", "_built", "_record_sizes",
                                             "_record_params", "_record_named"):
            raise AttributeError(name)
        self.built()
        try:
            return object.__getattribute__(self, name)
        except AttributeError:  # k and points of a model given by kinematics, built now
            return Model.__getattr__(self, name)

    def __reduce__(self) -> tuple[Any, ...]:
        return (_unpickled, (self.built(),))  # pickled as the model itself


def _task(desc: Any) -> Any:
    """The task of a record (None, or :meth:`endoik.problem.tasks.Task.describe`'s dictionary)."""
    if desc is None:
        return None
    from endoik.problem.tasks import Component, Task

    comps = [Component(str(kind), int(raw), str(name), float(weight))
             for kind, raw, name, weight in desc["components"]]
    task = Task(comps, int(desc["r"]), str(desc["name"]))
    if task.describe() != desc:
        raise ValueError("not a task's description")
    return task


def _unpickled(model: Model) -> Model:
    """A recorded model unpickled: the model it was built as."""
    return model


def _key(options: Mapping[str, Any], base: Path | None = None) -> dict[str, Any] | None:
    """Everything a recorded problem depends on, or None when it cannot be recorded (a model
    built by a Python file, constraints, options that are not plain JSON). A TOML model file
    (relative to ``base``, as :func:`endoik.io.config.build_problem` reads it) enters by the
    SHA-256 of its bytes, the shipped robots by that of their URDF files."""
    from endoik.io.modelspec import spec_path
    from endoik.models import CATALOGUE
    from endoik.models.robots import example_robot_data

    spec = options.get("model")
    if not isinstance(spec, str) or options.get("constraints"):
        return None
    paths: dict[str, Callable[[], Path]]
    if spec.endswith(".toml"):
        paths = {"model file": lambda: spec_path(spec, base)[0]}
    elif spec in CATALOGUE:
        paths = {rel: functools.partial(example_robot_data, rel)
                 for rel in CATALOGUE[spec].files}
    else:
        return None
    try:
        text = json.dumps(dict(options), sort_keys=True, allow_nan=False)
    except (TypeError, ValueError):
        return None
    files = {}
    for name, path in paths.items():
        try:
            files[name] = hashlib.sha256(path().read_bytes()).hexdigest()
        except (ModelError, OSError):
            return None
    return {"options": json.loads(text), "sources": package_digest(), "files": files,
            "specialise": os.environ.get("ENDOIK_SPECIALISE", "0") != "0",
            "versions": codegen.record_versions(numba_too=True)}


def _describe(problem: Any) -> dict[str, Any] | None:
    """The record of ``problem``, or None when it cannot be recorded (a task other than its
    model's, constraints, a weighted metric, a basis whose evaluation is not a printed NumPy
    function, a robot's model, whose defaults the record does not hold)."""
    model, basis = problem.model, problem.basis
    if ((problem.task is not None and problem.task != model.task) or problem.constraints
            or problem.R is not None or problem.W is not None or problem.whitening is not None
            or type(model) is not Model or model.robot is not None):
        return None
    rec_basis: dict[str, Any] | None = None
    if basis is not None:
        if problem.tab1.size * 3 > MAX_CHECKED:
            return None
        rec_basis = {"kind": basis.kind, "T": basis.T, "size": basis.size,
                     "order": basis.order, "texts": list(basis.function_texts),
                     "source": None}
        if basis.kind != "piecewise":
            if type(basis._numeric) not in (Lambdified, Printed):
                return None
            rec_basis["source"] = basis._numeric.source
    return {"model": {"name": model.name, "description": model.description,
                      "n": model.n, "m": model.m, "p": model.p, "r": model.r,
                      "param_values": model.param_values.tolist(),
                      "named_params": [[k, v] for k, v in model.named_params.items()],
                      "structure_digest": model.structure_digest,
                      "task": None if model.task is None else model.task.describe()},
            "basis": rec_basis,
            "problem": {"q0": problem.q0.tolist(), "steps": problem.steps,
                        "metric": problem.metric}}


def _rebuild(data: Mapping[str, Any], build: Callable[[], Any]) -> Any:
    """The problem of the record ``data``; ``build()`` gives the problem built the usual way,
    for its model's expressions and its basis functions when they are first read."""
    from endoik.problem.problem import Problem

    model = RecordedModel(data["model"], lambda: build().model)
    spec = data["basis"]
    if spec is None:
        return Problem(model)
    numeric = Printed(spec["source"]) if spec["source"] is not None else None
    texts = tuple(str(t) for t in spec["texts"])
    functions: Any = (_Functions(len(texts), lambda: tuple(build().basis.functions))
                      if texts else ())
    basis = Basis(str(spec["kind"]), float(spec["T"]), int(spec["size"]), functions,
                  int(spec["order"]), numeric)
    object.__setattr__(basis, "function_texts", texts)
    pr = data["problem"]
    return Problem(model, basis, q0=np.array(pr["q0"], dtype=np.float64),
                   steps=int(pr["steps"]), metric=str(pr["metric"]))


class _Functions(Sequence[Any]):
    """The functions of a recorded basis: as many as the record lists, their SymPy
    expressions those of the basis built the usual way, on first read."""

    def __init__(self, count: int, build: Callable[[], tuple[Any, ...]]) -> None:
        self._count = count
        self._build = build

    def __len__(self) -> int:
        return self._count

    def __getitem__(self, i: Any) -> Any:
        return self._build()[i]

    def __iter__(self) -> Iterator[Any]:
        return iter(self._build())

    def __reduce__(self) -> tuple[Any, ...]:
        return (tuple, (tuple(self._build()),))  # pickled as the expressions themselves


def _same(a: Any, b: Any) -> bool:
    """Whether two problems hold the same numbers, bit for bit."""
    fields = ("q0", "prm", "M", "Minv", "tab1", "tab2", "tab4")
    return (a.steps == b.steps and a.s == b.s and a.metric == b.metric and a.ht == b.ht
            and a.task == b.task and a.model.task == b.model.task
            and a._sizes == b._sizes and a.T == b.T
            and a.whitening is None and b.whitening is None
            and all(np.array_equal(getattr(a, f), getattr(b, f)) for f in fields))


def remember(options: Mapping[str, Any], problem: Any, base: Path | None = None) -> bool:
    """Record ``problem``, built from ``options`` (and ``base``) by
    :func:`endoik.io.config.build_problem`, for :func:`recall`: True when written (see the
    module's docstring for when it is).

    Parameters
    ----------
    options : Mapping
        The problem options.
    problem : Problem
        The problem built from them.
    base : Path, optional
        The folder that relative file names are taken relative to.

    Returns
    -------
    bool
        Whether the record was written.
    """
    key = _key(options, base)
    data = None if key is None else _describe(problem)
    if key is None or data is None:
        return False
    data = json.loads(json.dumps(data, allow_nan=False))  # as it will be read back
    try:
        again = _rebuild(data, lambda: problem)
    except (ValueError, TypeError, KeyError, ModelError):
        return False
    if not _same(problem, again):
        return False
    return codegen.write_record(codegen.record_stem("problem", key), {"key": key, **data})


def recall(options: Mapping[str, Any], build: Callable[[], Any],
           base: Path | None = None) -> Any | None:
    """The problem of ``options`` (and ``base``) rebuilt from its record, or None when there
    is none that verifies; ``build()`` builds it the usual way, should the expressions be
    needed.

    Parameters
    ----------
    options : Mapping
        The problem options.
    build : callable
        Builds the problem the usual way.
    base : Path, optional
        The folder that relative file names are taken relative to.

    Returns
    -------
    Problem or None
        The problem, or None.
    """
    key = _key(options, base)
    if key is None:
        return None
    data = codegen.read_record(codegen.record_stem("problem", key))
    if not isinstance(data, dict) or data.get("key") != key:
        return None
    try:
        return _rebuild(data, functools.cache(build))
    except (ValueError, TypeError, KeyError, ModelError):
        return None
