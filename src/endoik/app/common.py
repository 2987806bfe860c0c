"""What every command shares: exit statuses, the guard that turns errors into messages naming
the option, the clash check of output paths, and the ``--debug`` option.

Exit status: 0 converged (or the command succeeded), 1 a solve did not converge, 2 invalid
input (the message names the option, or the file, table and key), 3 an unexpected internal
error. ``--debug`` adds the traceback of any error and keeps its exit status.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import click

__all__ = ["EXIT_INTERNAL", "EXIT_INVALID", "EXIT_NOT_CONVERGED", "EXIT_OK", "OPTION",
           "debug_option", "fail", "guard", "label", "no_clashes", "optional", "paths",
           "writable_folder", "write_json"]

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_INVALID, EXIT_INTERNAL = 0, 1, 2, 3

#: Library parameter names -> the option that sets them. Any other name (a file, table and
#: key such as "sweep.toml: [solver] tol") is printed as it is, never as an invented option.
OPTION = {
    "model": "MODEL", "target": "--target", "c0": "--c0", "q0": "--q0",
    "lengths": "--lengths", "params": "--param", "basis": "--basis",
    "basis_size": "--basis-size", "T": "-T/--horizon", "steps": "--steps", "metric": "--metric",
    "kappa": "--kappa", "h": "--h", "tol": "--tol", "max_iter": "--max-iter",
    "inverse": "--inverse", "step": "--step", "frames": "--frames", "restarts": "--restarts",
    "problem": "--problem", "json": "--json", "plot": "--plot", "animate": "--animate",
    "export": "--export", "html": "--html", "ball": "--ball", "eps": "--eps", "eta": "--eta",
    "out": "--out", "scheduler": "--scheduler", "workers": "--workers", "sweep": "SWEEP.toml",
    "constraint": "--constraint", "constraints": "--constraint", "objective": "--objective",
    "export_rate": "--export-rate", "model.urdf": "--urdf", "model.dh": "--dh",
    "model.tip": "--tip", "model.base_link": "--base-link", "model.platform": "--platform",
    "model.task": "--task", "margin": "--margin", "Collision.margin": "--margin",
    "seed": "--seed", "samples": "--samples", "measured": "--measured", "start": "--start",
}

_DEBUG_HELP = "Also show the traceback of any error (the exit status stays the same)."


def paths(value: Any) -> list[str]:
    """The path or paths of an option value (None and "" skipped).

    Parameters
    ----------
    value : str, path, list, tuple or None
        One path or several.

    Returns
    -------
    list of str
        The paths given.
    """
    values = value if isinstance(value, (list, tuple)) else [value]
    return [str(x) for x in values if x is not None and str(x) != ""]


def no_clashes(inputs: dict[str, Any], outputs: dict[str, Any], folders: Sequence[str] = (),
               model: tuple[Any, Path | None] | None = None) -> None:
    """Refuse, before any work, an output path that is an input or another output.

    See :func:`endoik._io.check_clashes`.

    Parameters
    ----------
    inputs, outputs : dict
        Option name -> the path or paths it gives.
    folders : sequence of str
        The outputs that are folders (nothing else may lie inside them).
    model : tuple or None
        ``(spec, base)`` of a model spec whose TOML or Python file is an input too.

    Raises
    ------
    endoik.errors.InvalidInputError
        An output at an input's path, at another output's, or inside an output folder.
    """
    from endoik._io import check_clashes
    from endoik.io.config import model_sources

    inputs = dict(inputs)
    if model is not None and isinstance(model[0], str):
        inputs["MODEL"] = [str(p) for p in model_sources(model[0], model[1])]
    elif model is not None and isinstance(model[0], dict):  # --urdf FILE or --dh FILE
        inputs.update({f"--{k}": model[0][k] for k in ("urdf", "dh") if model[0].get(k)})
    check_clashes({k: paths(val) for k, val in inputs.items()},
                  {k: paths(val) for k, val in outputs.items()}, folders)


def label(parameter: str, sources: dict[str, str]) -> str:
    """The option (or file key) that set the library parameter ``parameter``.

    Parameters
    ----------
    parameter : str
        The parameter an :class:`~endoik.errors.InvalidInputError` names.
    sources : dict
        Parameter -> where it was given (``"option"``, or ``"in FILE"``).

    Returns
    -------
    str
        The option, or the parameter with the file it came from.
    """
    if ": " in parameter:  # a file, table and key: printed as it is
        return parameter
    key = parameter.split(".", 1)[0] if parameter.startswith(("params.", "target.")) \
        else parameter.split("[", 1)[0]
    src = sources.get(key) or sources.get(key.split(".", 1)[0])
    if src and src != "option":
        return f"{parameter} ({src})"
    if key == "params" and parameter != "params":
        return f"--param {parameter.split('.', 1)[1]}"
    return OPTION.get(parameter, parameter)


def fail(message: str, code: int = EXIT_INVALID) -> None:
    """Print ``Error: message`` on stderr and exit with ``code``.

    Parameters
    ----------
    message : str
        What was wrong.
    code : int
        The exit status (invalid input unless told).
    """
    click.echo(f"Error: {message}", err=True)
    sys.exit(code)


@contextlib.contextmanager
def guard(ctx: click.Context, sources: dict[str, str] | None = None) -> Iterator[None]:
    """Turn library errors into a message naming the option, and exit status 2.

    An unexpected error exits with status 3; with ``--debug`` the traceback is printed too.

    Parameters
    ----------
    ctx : click.Context
        The command's context (its root holds whether ``--debug`` was given).
    sources : dict or None
        Parameter -> where it was given, for :func:`label`.

    Returns
    -------
    contextlib.AbstractContextManager
        The guard; the guarded block runs inside it.
    """
    from endoik.errors import EndoikError, InvalidInputError

    debug = bool(ctx.find_root().meta.get("endoik.debug"))
    try:
        yield
    except (click.exceptions.Exit, click.ClickException, SystemExit, KeyboardInterrupt,
            BrokenPipeError):
        raise
    except EndoikError as exc:
        if debug:
            _traceback()
        if isinstance(exc, InvalidInputError):
            text = str(exc)
            prefix = f"{exc.parameter}: "
            body = text[len(prefix):] if text.startswith(prefix) else text
            fail(f"{label(exc.parameter, sources or {})}: {body}")
        fail(str(exc))
    except Exception as exc:
        if debug:
            _traceback()
        fail(f"internal error ({type(exc).__name__}: {exc}); rerun with --debug for the "
             f"traceback", EXIT_INTERNAL)


def _traceback() -> None:
    """With ``--debug``: the traceback of the error being handled, on stderr (the exit status
    stays the error's own)."""
    import traceback

    click.echo(traceback.format_exc().rstrip(), err=True)


def debug_option(f: Callable[..., Any], text: str = _DEBUG_HELP) -> Callable[..., Any]:
    """Add the eager ``--debug`` flag to a command (or group).

    Parameters
    ----------
    f : callable
        The command function.
    text : str
        The flag's help text.

    Returns
    -------
    callable
        ``f`` with the option.
    """
    def set_debug(ctx: click.Context, _param: Any, value: bool) -> bool:
        if value:
            ctx.find_root().meta["endoik.debug"] = True
        return value

    return click.option("--debug", is_flag=True, expose_value=False, callback=set_debug,
                        is_eager=True, help=text)(f)


def writable_folder(value: str) -> str:
    """An option callback: ``value`` can be written as a folder (checked before any work).

    Parameters
    ----------
    value : str
        The folder.

    Returns
    -------
    str
        ``value``.

    Raises
    ------
    click.BadParameter
        The folder cannot be written.
    """
    from endoik._io import check_output
    from endoik.errors import InvalidInputError

    try:
        check_output("out", value, folder=True)
    except InvalidInputError as exc:
        raise click.BadParameter(exc.expected + f", got {value!r}") from None
    return value


def optional(module: str, attr: str) -> Any:
    """``module.attr`` of endoik, or an invalid-input exit saying it is not available.

    Parameters
    ----------
    module, attr : str
        The module under ``endoik`` and the name in it.

    Returns
    -------
    object
        The attribute.
    """
    import importlib

    try:
        mod = importlib.import_module(f"endoik.{module}")
    except ImportError:
        mod = None
    func = getattr(mod, attr, None)
    if func is None:
        fail(f"endoik.{module}.{attr} is not available in this installation")
    return func


def write_json(path: str, data: Any) -> None:
    """Write ``data`` as strict JSON (NaN and infinity as null), atomically.

    Parameters
    ----------
    path : str
        The file (the ``--json`` option).
    data : object
        What to write.

    Raises
    ------
    endoik.errors.InvalidInputError
        The file cannot be written.
    """
    from endoik._io import check_output
    from endoik._io import write_json as write
    from endoik.errors import InvalidInputError

    check_output("json", path)
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        write(path, data)
    except OSError as exc:
        raise InvalidInputError("json", path, f"a writable file ({exc.strerror})") from None
