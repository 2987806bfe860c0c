"""Configuration: problem files and the one problem builder, with the names of its parts.

A *problem file* holds the options of ``endoik solve`` as top-level keys (see
:data:`PROBLEM_KEYS`). :func:`build_problem` turns the problem options (``model``,
``lengths``, ``params``, ``basis``, ``basis_size``, ``T``, ``steps``, ``q0``, ``metric``) into
a :class:`~endoik.Problem`; the command line and sweeps both use it, so a key means the same
everywhere. ``basis_size`` is always the number of basis functions per control, ``b``.

The parts live in their own modules, and every name is importable from here as well: model
files (:mod:`endoik.io.modelfile`: :func:`load_model`, :func:`model_to_toml`, the TOML
grammar), model specs (:mod:`endoik.io.modelspec`: :func:`resolve_model`; a
``file.py:factory`` spec **runs the Python file**), bases by name (:mod:`endoik.io.bases`),
solver keys (:mod:`endoik.io.solverkeys`: :func:`check_solver`) and numbers and targets
(:mod:`endoik.io.numbers`: :func:`parse_target`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from endoik import _validate as v
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError
from endoik.io.bases import (
    BASIS_KINDS,
    DEFAULT_BASIS,
    basis_name,
    basis_size,
    choose_basis,
    default_basis,
    make_basis,
    platform_basis,
)
from endoik.io.modelfile import file_kind, load_model, model_from_dict, model_to_toml, read_toml
from endoik.io.modelspec import model_sources, resolve_model, resolve_spec
from endoik.io.numbers import POSE_FORMS, numbers, parse_number, parse_target, relabel
from endoik.io.solverkeys import INVERSES, MAX_ITER, SOLVER_KEYS, STEPS, check_solver, choices

__all__ = [
    "BASIS_KINDS",
    "BUILD_KEYS",
    "DEFAULT_BASIS",
    "INVERSES",
    "MAX_ITER",
    "POSE_FORMS",
    "PROBLEM_KEYS",
    "SOLVER_KEYS",
    "STEPS",
    "basis_name",
    "build_problem",
    "check_solver",
    "default_basis",
    "load_model",
    "load_problem_file",
    "make_basis",
    "model_from_dict",
    "model_sources",
    "model_to_toml",
    "numbers",
    "parse_number",
    "parse_target",
    "platform_basis",
    "relabel",
    "resolve_model",
    "scene_sources",
]

#: Keys of a problem file, with the kind of value each takes.
PROBLEM_KEYS: dict[str, str] = {
    "model": "a model spec: catalogue name, file.toml or file.py:factory",
    "lengths": "a list of link lengths (planar-arm)",
    "params": "a table of model parameter values, e.g. { l1 = 1.0 }",
    "target": "a list of r numbers; for a pose task a 4x4 pose ([[...], ...], 4 rows), 16 "
              "numbers (row-major), 6 numbers x y z roll pitch yaw, or { xyz = [...], "
              "rpy = [...] }",
    "c0": "a list of s numbers",
    "q0": "a list of n numbers",
    "basis": "one of " + ", ".join(BASIS_KINDS),
    "basis_size": "an integer: basis functions per control",
    "T": "a positive number (or text such as '2*pi')",
    "steps": "an integer",
    "metric": "'coefficients' or 'L2'",
    "kappa": "a positive number",
    "h": "a positive number",
    "tol": "a positive number",
    "max_iter": "an integer",
    "inverse": choices(INVERSES),
    "step": choices(STEPS),
    "restarts": "an integer: more starts within the joint limits where the first does not "
                "converge",
    "constraints": "a table of constraints along the motion: control_bounds, joint_limits, "
                   "state_bounds, obstacles, collision (see docs/constraints.md)",
    "objective": "'min-norm' or a table { kind = 'min-norm', ref = [...], weight = ... }",
}
#: Keys that describe the problem (what :func:`build_problem` reads).
BUILD_KEYS = ("model", "lengths", "params", "basis", "basis_size", "T", "steps", "q0", "metric",
              "constraints")


# --- one problem builder ----------------------------------------------------------------------
def build_problem(options: Mapping[str, Any], *, base: Path | None = None) -> Any:
    """The :class:`~endoik.Problem` described by ``options`` (keys of :data:`BUILD_KEYS`).

    ``model`` (required) is a model spec, ``lengths`` and ``params`` adjust it, ``basis``,
    ``basis_size`` (functions per control) and ``T`` override the catalogue entry's default
    basis (:func:`default_basis`), ``steps``, ``q0`` and ``metric`` go to the Problem. Keys
    that mean nothing for a stationary arm (``basis``, ``basis_size``, ``T``, ``q0``,
    ``steps``, ``metric``) are refused for one. Numbers may be constant texts such as
    ``"2*pi"``. Errors name the key; relative file names are taken relative to ``base``.
    The memory the problem's tables need is checked before they are made.

    Parameters
    ----------
    options : Mapping
        Problem options, keys of :data:`BUILD_KEYS`.
    base : Path, optional
        The folder that relative file names are taken relative to.

    Returns
    -------
    Problem
        The problem, with its constraints.

    Raises
    ------
    ChoiceError
        A key that is not a key of :data:`BUILD_KEYS`, or an unknown model or basis name.
    InvalidInputError
        A missing model, a value out of range, a key that means nothing for a stationary arm,
        tables too large for the memory.
    """
    from endoik.problem.problem import Problem

    extra = sorted(set(options) - set(BUILD_KEYS))
    if extra:
        raise ChoiceError("problem key", extra[0], BUILD_KEYS)
    if options.get("model") is None:
        raise InvalidInputError("model", None, "a model name, file.toml or file.py:factory")
    model, entry = resolve_spec(options["model"], options.get("lengths"), options.get("params"),
                            base)
    given = {k: options[k] for k in ("basis", "basis_size", "T", "q0", "steps", "metric")
             if options.get(k) is not None}
    cons, places = _constraints(options.get("constraints"), model, base)
    if model.n == 0:
        for key, val in given.items():
            raise InvalidInputError(key, val, f"nothing: {model.name} is a stationary arm "
                                    "(n = 0) without a platform, so it has no basis, horizon, "
                                    "start posture, RK4 steps or metric to choose")
        return _bound(lambda cs: Problem(model, constraints=cs), cons, places)
    auto = given.get("T") == "auto"
    T = None if "T" not in given or auto else parse_number("T", given["T"])
    steps = v.integer("steps", given.get("steps", 200), low=1, high=v.MAX_STEPS)
    q0 = None if "q0" not in given else v.vector("q0", numbers("q0", given["q0"]), model.n)
    metric = given.get("metric", "coefficients")
    rest = given.get("basis", "rest")
    if getattr(model, "robot", None) is not None and rest in ("rest", "rest-smooth"):
        # a robot's defaults (see Problem): controls at rest at 0 and T, its limits on, and,
        # without a horizon (or with T = "auto"), the motion timed to its speed limits
        from endoik.problem.robot import DEFAULT_HORIZON, DEFAULT_REST_ORDER

        b = basis_size(given.get("basis_size", DEFAULT_REST_ORDER), rest)
        v.check_problem_memory(steps=steps, b=b, model=model, names="steps and basis_size")
        basis = make_basis(rest, b, DEFAULT_HORIZON if T is None else T)
        return _bound(lambda cs: Problem(model, basis, q0=q0, steps=steps, metric=metric,
                                         constraints=cs, T="auto" if T is None else None),
                      cons, places)
    if auto:
        raise InvalidInputError("T", "auto", f"a number: {model.name!r} is not a robot with "
                                "speed limits to time its motion to, or its basis is not a "
                                "rest basis")
    kind, b, T = choose_basis(model, entry, given.get("basis"), given.get("basis_size"), T)
    v.check_problem_memory(steps=steps, b=b, model=model, names="steps and basis_size")
    basis = make_basis(kind, b, T)
    return _bound(lambda cs: Problem(model, basis, q0=q0, steps=steps, metric=metric,
                                     constraints=cs), cons, places)


def _constraints(value: Any, model: Any, base: Path | None = None
                 ) -> tuple[list[Any], list[str | None]]:
    """Constraints from a problem file's ``[constraints]`` table or the command line's texts
    (a collision's scene file relative to ``base``), and the place each was given at (its
    table, ``constraints.obstacles[1]``, or its text, from a file's list or the command
    line), for the messages of :func:`_bound`."""
    from endoik import constraints as cn

    if value is None:
        return [], []
    _register(value)
    if isinstance(value, Mapping):
        found = cn.constraints_from_dict(_scene_files(value, base), source="constraints")
    elif isinstance(value, (list, tuple)):
        found = [_constraint_text(t, model) if isinstance(t, str) else t for t in value]
    else:
        raise InvalidTypeError("constraints", value, "a table of constraints or a list of "
                               "constraint texts")
    given = list(value) if isinstance(value, (list, tuple)) else [None] * len(found)
    for con, text in zip(found, given, strict=False):
        if _constrains_nothing(con):
            raise InvalidInputError("constraints", text if isinstance(text, str) else
                                    con.describe(), "a constraint with a finite bound (lower= "
                                    "or upper=); as given it constrains nothing")
    places: list[str | None] = list(_places(value)) if isinstance(value, Mapping) else \
        [f"the constraint {t!r}" if isinstance(t, str) else None for t in value]
    if len(places) != len(found):  # a kind whose table gives several: no places
        places = [None] * len(found)
    cons: list[Any] = []
    where: list[str | None] = []
    for con, place in zip(found, places, strict=True):
        resolved = cn.resolve([con], model)
        cons += resolved
        where += [place] * len(resolved)
    return cons, where


def _places(table: Mapping[str, Any]) -> list[str]:
    """The place of each constraint of a ``[constraints]`` table (read already, so every key
    is a registered kind's), in the order
    :func:`~endoik.constraints.constraints_from_dict` builds them."""
    from endoik.constraints.registry import parser_for

    out: list[str] = []
    for key, val in table.items():
        parser = parser_for(str(key))
        assert parser is not None  # constraints_from_dict refused any other key
        out += parser.places(val, f"constraints.{key}")
    return out


def _bound(make: Any, cons: list[Any], places: list[str | None]) -> Any:
    """``make(cons)``, the problem; an error of a constraint's field that only binding finds
    (a length that is the model's) names the field at the constraint's place
    (``constraints.obstacles[1].center``), not as the class's keyword (``Obstacle.center``)."""
    try:
        return make(cons)
    except InvalidInputError as exc:
        placed = _placed(exc, make, cons, places)
        if placed is exc:
            raise
        raise placed from None


def _placed(exc: InvalidInputError, make: Any, cons: list[Any],
            places: list[str | None]) -> InvalidInputError:
    """``exc`` relabelled at the place of the one constraint of the class it names whose
    binding raises it, or ``exc`` itself where no single one does."""
    from endoik.constraints import bind

    cls, dot, field = exc.parameter.partition(".")
    if not dot:
        return exc
    suspects = [i for i, con in enumerate(cons)
                if type(con).__name__ == cls and places[i] is not None]
    if not suspects:
        return exc
    try:  # which of them raises it: each bound alone to the problem without them
        bare = make([con for i, con in enumerate(cons) if i not in suspects])
    except InvalidInputError:
        return exc  # the problem fails without them too (a default constraint of a robot)

    def fails(con: Any) -> bool:
        try:
            bind(bare, [con])
        except InvalidInputError as err:
            return str(err) == str(exc)
        return False

    suspects = [i for i in suspects if fails(cons[i])]
    if len(suspects) != 1:
        return exc
    place = str(places[suspects[0]])
    return relabel(exc, f"{field} of {place}" if place.startswith("the ") else
                   f"{place}.{field}")


def _heads(value: Any) -> list[str]:
    """The kinds a ``[constraints]`` table or a list of constraint texts names."""
    if isinstance(value, Mapping):
        return [str(k) for k in value]
    if isinstance(value, (list, tuple)):
        return [t.split()[0] for t in value if isinstance(t, str) and t.split()]
    return []


def _register(value: Any) -> None:
    """Register the collision kind where ``value`` names a kind not registered (the collision
    kind, or an unknown one, which the error then lists among the kinds): reading other
    constraints does not import :mod:`endoik.geometry`."""
    from endoik.constraints.registry import parser_for

    if any(parser_for(h) is None for h in _heads(value)):
        from endoik.geometry import collision_kind  # noqa: F401  (registers it)


def scene_sources(constraints: Any, base: Path | None = None) -> list[Path]:
    """The scene files a problem's collision constraints read (a table's relative names taken
    relative to ``base``, as the table is read; a text's as given): what a sweep's digest
    holds beside its model's files.

    Parameters
    ----------
    constraints : Mapping, list of str or None
        A problem file's ``[constraints]`` table or constraint texts (``scene=FILE``).
    base : Path, optional
        The folder of the problem or sweep file.

    Returns
    -------
    list of Path
        The scene files named, in the order given.

    Examples
    --------
    >>> scene_sources({"collision": {"scene": "shelf.toml"}}, Path("/robots"))
    [PosixPath('/robots/shelf.toml')]
    """
    from endoik.constraints.registry import parser_for

    _register(constraints)
    named: list[str] = []
    if isinstance(constraints, Mapping):
        for key, entries in _scene_files(constraints, base).items():
            parser = parser_for(str(key))
            if parser is not None and parser.key == "collision":
                for entry in entries if isinstance(entries, (list, tuple)) else [entries]:
                    if isinstance(entry, Mapping) and isinstance(entry.get("scene"), str):
                        named.append(entry["scene"])
    elif isinstance(constraints, (list, tuple)):
        named = [p.partition("=")[2] for t in constraints if isinstance(t, str)
                 for p in t.split()[1:] if p.startswith("scene=")]
    return [Path(n) for n in named]


def _scene_files(table: Mapping[str, Any], base: Path | None) -> Mapping[str, Any]:
    """``table`` with each collision's scene file name taken relative to ``base``."""
    from endoik.constraints.registry import parser_for

    if base is None:
        return table

    def moved(entry: Any) -> Any:
        scene = entry.get("scene") if isinstance(entry, Mapping) else None
        if not isinstance(scene, str) or Path(scene).is_absolute():
            return entry
        return {**entry, "scene": str(base / scene)}

    out = dict(table)
    for key, entries in table.items():
        parser = parser_for(str(key))
        if parser is not None and parser.key == "collision":
            out[key] = [moved(e) for e in entries] if isinstance(entries, (list, tuple)) \
                else moved(entries)
    return out


def _constraint_text(text: str, model: Any) -> Any:
    """A command-line constraint: ``joint-limits`` without ``lower=``/``upper=`` (or
    ``joint-limits model``) is the model's own limits (those of ``joints=`` if given); any
    other text as :func:`endoik.constraints.constraint_from_text` reads it."""
    from endoik import constraints as cn

    head, *pairs = text.split()
    if head not in ("joint-limits", "joint_limits"):
        return cn.constraint_from_text(text)
    keys = {p.partition("=")[0] for p in pairs if "=" in p}
    words = [p for p in pairs if "=" not in p]
    if keys & {"lower", "upper"} or (words and words != ["model"]):
        return cn.constraint_from_text(text)
    limits = dict(model.limits)
    joints = [j.strip() for p in pairs if p.startswith("joints=")
              for j in p.partition("=")[2].split(",") if j.strip()]
    if not limits:
        raise InvalidInputError("constraint", text, f"lower= and upper=: {model.name!r} "
                                "carries no joint limits of its own")
    missing = [j for j in joints if j not in limits]
    if missing:
        raise InvalidInputError("constraint", text, f"joints with limits in {model.name!r}: "
                                + ", ".join(limits) + f" ({missing[0]!r} has none)")
    names = joints or list(limits)
    return cn.JointLimits([limits[j][0] for j in names], [limits[j][1] for j in names],
                          joints=names)


def _constrains_nothing(con: Any) -> bool:
    """Whether a bound constraint has every bound infinite (it would hold for any motion)."""
    import numpy as np

    if getattr(con, "kind", None) not in ("joint_limits", "control_bounds", "state_bounds"):
        return False
    bounds = [getattr(con, "lower", None), getattr(con, "upper", None)]
    if any(b is None for b in bounds):  # no bound given: the library chooses (model limits)
        return False
    return bool(all(np.all(np.isinf(np.asarray(b, dtype=np.float64))) for b in bounds))


# --- problem files ----------------------------------------------------------------------------
def _read_json_problem(path: str | Path) -> dict[str, Any]:
    """A problem as JSON: the ``rerun`` block of a result (``endoik solve --json``) or an
    object of problem keys; null values are left out (an infinite bound was written so)."""
    p = Path(path)
    if not p.is_file():
        raise InvalidInputError("problem", str(p), "an existing TOML or JSON file")
    try:
        data = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InvalidInputError("problem", str(p), f"a readable JSON file ({exc})") from None
    if isinstance(data, Mapping) and isinstance(data.get("rerun"), Mapping):
        data = data["rerun"]
    if not isinstance(data, Mapping):
        raise InvalidInputError("problem", str(p), "a JSON object of problem keys, or a "
                                "result with a rerun block")
    return {k: val for k, val in data.items() if val is not None}


def load_problem_file(path: str | Path) -> dict[str, Any]:
    """The options of a problem file (TOML, keys of :data:`PROBLEM_KEYS`) as a dictionary.

    Keys may be written with dashes or underscores (``max-iter`` or ``max_iter``); unknown
    keys are refused, naming the file, the key and the valid ones. A relative model file name
    is resolved against the problem file's folder (see ``build_problem(base=...)``).

    Parameters
    ----------
    path : str or Path
        A TOML problem file, or a JSON one (a result's ``rerun`` block or an object of keys).

    Returns
    -------
    dict
        The options by key, with underscores.

    Raises
    ------
    InvalidInputError
        The file cannot be read, holds tables of another kind of file, or sets a key twice.
    ChoiceError
        A key that is not a key of :data:`PROBLEM_KEYS`.
    """
    from endoik.models.robotspec import is_robot_spec

    data = _read_json_problem(path) if str(path).lower().endswith(".json") else \
        read_toml(path, "problem")
    out: dict[str, Any] = {}
    tables = [k for k, val in data.items() if isinstance(val, Mapping)
              and k not in ("params", "constraints", "objective", "target")
              and not (k == "model" and is_robot_spec(val))]
    if tables:
        raise InvalidInputError("problem", str(path), f"a problem file of top-level keys; it "
                                f"holds the table [{tables[0]}], so it looks like "
                                f"{file_kind(data)}")
    spelled: dict[str, str] = {}
    for key, val in data.items():
        norm = key.replace("-", "_")
        if norm not in PROBLEM_KEYS:
            raise ChoiceError(f"{path}: key", key, sorted(PROBLEM_KEYS))
        if norm in out:
            raise InvalidInputError(f"{path}: {key}", val, f"one setting of {norm} (it is "
                                    f"also set as {spelled[norm]!r})")
        out[norm] = val
        spelled[norm] = key
    return out

