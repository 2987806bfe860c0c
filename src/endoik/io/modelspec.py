"""Model specs: a model named by a catalogue name, a TOML model file or a Python factory.

A *model spec* names a model: a catalogue name (``chained-form``), a TOML model file
(``robot.toml``, read by :mod:`endoik.io.modelfile`) or a Python factory
(``path/to/file.py:factory``). A factory spec **runs the Python file** (it is imported, as
``python file.py`` would run it): name only files you trust. A robot's own table (``{urdf =
FILE, tip = LINK, ...}``) is a spec too, read by :func:`endoik.models.robotspec.robot_from_spec`.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from endoik.errors import ChoiceError, EndoikError, InvalidInputError, InvalidTypeError, ModelError
from endoik.expressions import parse_number
from endoik.io.modelfile import load_model
from endoik.io.numbers import numbers, relabel
from endoik.models import CATALOGUE, CatalogueEntry
from endoik.problem.model import Model

__all__ = ["model_sources", "resolve_model", "resolve_spec", "spec_path"]


def spec_path(spec: str, base: Path | None) -> tuple[Path, str]:
    """``(file, factory)`` of a file spec (factory empty for TOML), relative to ``base``.

    Parameters
    ----------
    spec : str
        A file spec, ``file.toml`` or ``file.py:factory``.
    base : Path or None
        The folder a relative file name is taken relative to.

    Returns
    -------
    tuple
        ``(file, factory)``, the factory's name empty for a TOML file.
    """
    file, func = (spec.rpartition(":")[0], spec.rpartition(":")[2]) if ".py:" in spec \
        else (spec, "")
    path = Path(file)
    if base is not None and not path.is_absolute():
        path = base / path
    return path, func


def _load_factory(spec: str, path: Path, func: str) -> Model:
    """Import ``path`` (this runs its code) and call ``func()``."""
    if not path.is_file():
        raise InvalidInputError("model", spec, f"file.py:factory with an existing file "
                                f"({path} not found)")
    if not func.isidentifier():
        raise InvalidInputError("model", spec, "file.py:factory with a function name after ':'")
    name = f"_endoik_user_{hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:16]}"
    loader = importlib.util.spec_from_file_location(name, path)
    if loader is None or loader.loader is None:
        raise InvalidInputError("model", spec, "a Python file that can be imported")
    module = importlib.util.module_from_spec(loader)
    sys.modules[name] = module
    try:
        loader.loader.exec_module(module)
    except Exception as exc:  # the user's file: a syntax error, a missing import, a raise
        sys.modules.pop(name, None)
        raise InvalidInputError("model", spec, f"a Python file that runs ({_raised(exc)})"
                                ) from exc
    factory = getattr(module, func, None)
    if not callable(factory):
        raise InvalidInputError("model", spec, f"a function {func!r} defined in {path}")
    try:
        model = factory()
    except EndoikError:
        raise
    except Exception as exc:  # the user's factory raised
        raise InvalidInputError("model", spec, f"{func}() to return an endoik.Model; it raised "
                                f"{_raised(exc)}") from exc
    if not isinstance(model, Model):
        raise InvalidInputError("model", spec, f"{func}() to return an endoik.Model, it returned "
                                f"{type(model).__name__}")
    return model


def _raised(exc: BaseException) -> str:
    """``Type: message`` of an exception raised by a user's code, on one line."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:300]}" if text else type(exc).__name__


def model_sources(spec: str, base: Path | None = None) -> list[Path]:
    """The files a model spec reads (the TOML file or the Python file), for digests.

    Parameters
    ----------
    spec : str
        A model spec.
    base : Path, optional
        The folder a relative file name is taken relative to.

    Returns
    -------
    list of Path
        The file the spec reads; empty for a catalogue name.
    """
    if not isinstance(spec, str) or spec in CATALOGUE:
        return []
    if spec.endswith(".toml") or ".py:" in spec:
        return [spec_path(spec, base)[0]]
    return []


def _check_spec(spec: Any) -> str:
    if isinstance(spec, Mapping):  # a robot's own file is resolved before (see resolve_spec)
        raise InvalidTypeError("model", "a [model] table", "a model spec (name, file.toml or "
                               "file.py:factory); a [model] table belongs in a model file, "
                               "given to endoik solve as MODEL")
    if not isinstance(spec, str) or not spec:
        raise InvalidTypeError("model", spec, "a model name, file.toml or file.py:factory")
    return spec


def _with_params(model: Model, entry: CatalogueEntry | None, lengths: list[float] | None,
                 params: Mapping[str, Any]) -> Model:
    names = sorted(str(s) for s in model.params)
    values: dict[str, float] = {}
    for key, val in params.items():
        if key not in names:
            raise InvalidInputError("params", key, f"a parameter of {model.name}: "
                                    + (", ".join(names) if names else "it has none"))
        values[key] = parse_number(f"params.{key}", val)
    if entry is not None:
        # the factory checks its own arguments (l1 > 0, ...): build through it where it takes
        # the parameters by name, so that --param l1=-1 is refused as the factory refuses it
        accepted = inspect.signature(entry.factory).parameters
        kwargs: dict[str, Any] = {k: val for k, val in values.items() if k in accepted}
        if lengths is not None:
            kwargs["lengths"] = lengths
        if kwargs:
            try:
                model = entry.factory(**kwargs)
            except InvalidInputError as exc:
                raise relabel(exc, f"params.{exc.parameter}" if exc.parameter in values
                              else exc.parameter) from None
    try:
        return model.with_params(**values)
    except ModelError as exc:
        raise InvalidInputError("params", dict(values), str(exc)) from None


def resolve_spec(spec: Any, lengths: Any, params: Any, base: Path | None
             ) -> tuple[Model, CatalogueEntry | None]:
    """The model named by a model spec and its catalogue entry (None for a file or a robot's
    table); ``lengths`` and ``params`` adjust it, as :func:`resolve_model` says.

    Parameters
    ----------
    spec : str or Mapping
        A model spec, or a robot's table (``{urdf = FILE, tip = LINK, ...}``).
    lengths : sequence of float or None
        Link lengths (planar-arm only).
    params : Mapping or None
        Parameter values by name.
    base : Path or None
        The folder that relative file names are taken relative to.

    Returns
    -------
    tuple
        ``(model, entry)``.

    Raises
    ------
    ChoiceError
        A name that is neither in the catalogue nor a file spec.
    InvalidInputError
        ``lengths`` for another model than planar-arm, an unknown parameter, a value the
        factory refuses, a factory file that cannot be run.
    """
    from endoik.models.robotspec import is_robot_spec, robot_from_spec

    if is_robot_spec(spec):  # {urdf = FILE, tip = LINK, ...} or {dh = FILE, ...}
        if lengths is not None:
            raise InvalidInputError("lengths", lengths, "no --lengths except with planar-arm")
        model = robot_from_spec(spec, base)
        return (_with_params(model, None, None, params) if params else model), None
    spec = _check_spec(spec)
    lens = None if lengths is None else numbers("lengths", lengths)
    if params is not None and not isinstance(params, Mapping):
        raise InvalidTypeError("params", params, "a table of NAME = number")
    entry = CATALOGUE.get(spec)
    if spec.endswith(".toml"):
        model = load_model(spec_path(spec, base)[0])
    elif ".py:" in spec:
        model = _load_factory(spec, *spec_path(spec, base))
    elif entry is not None:
        if lens is not None and spec != "planar-arm":
            raise InvalidInputError("lengths", lens, "no --lengths except with planar-arm")
        model = entry.factory(**({"lengths": lens} if lens is not None else {}))
    else:
        raise ChoiceError("model", spec, [*sorted(CATALOGUE), "FILE.toml", "FILE.py:FACTORY"])
    if lens is not None and entry is None:
        raise InvalidInputError("lengths", lens, "no --lengths except with planar-arm")
    if params:
        model = _with_params(model, entry, lens, params)
    return model, entry


def resolve_model(spec: str, *, lengths: Sequence[float] | None = None,
                  params: Mapping[str, Any] | None = None, base: Path | None = None) -> Model:
    """The model named by ``spec``: a catalogue name, ``file.toml`` or ``file.py:factory``.

    ``lengths`` builds the planar arm with those links (planar-arm only); ``params`` sets
    parameter values, checked as the catalogue factory checks them (``l1 > 0``) and against
    the parameter symbols' assumptions (a positive symbol takes a positive value). Relative
    file names are taken relative to ``base`` (for example the folder of a problem file). A
    ``file.py:factory`` spec imports, hence runs, that file.

    Parameters
    ----------
    spec : str
        A catalogue name, ``file.toml`` or ``file.py:factory``.
    lengths : sequence of float, optional
        Link lengths (planar-arm only).
    params : Mapping, optional
        Parameter values by name (numbers or constant texts).
    base : Path, optional
        The folder that relative file names are taken relative to.

    Returns
    -------
    Model
        The model.

    Raises
    ------
    ChoiceError
        A name that is neither in the catalogue nor a file spec.
    InvalidInputError
        ``lengths`` for another model than planar-arm, an unknown parameter, a value the
        factory refuses, a factory file that cannot be run.
    """
    return resolve_spec(spec, lengths, params, base)[0]
