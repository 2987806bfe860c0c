"""The ``endoik`` command line: it parses, calls the library, and prints.

Exit status: 0 converged (or the command succeeded), 1 a solve did not converge, 2 invalid
input (the message names the option, or the file, table and key), 3 an unexpected internal
error. ``--debug`` adds the traceback of any error and keeps its exit status. Every output
path is checked before any work, against every input and every other output; outputs are
written atomically, and a command that fails leaves none of them behind. Numbers are read by
one parser (:func:`endoik.expressions.parse_number`) in every option, file and expression.
JSON output is strict: NaN and infinity are written as ``null``.
"""

from __future__ import annotations

import contextlib
import json
import re
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import click

from endoik.io.config import BASIS_KINDS

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_INVALID, EXIT_INTERNAL = 0, 1, 2, 3

# Options that take several numbers: ``--target 2 3 4`` is read as ``--target 2,3,4``.
_VARIADIC = ("--target", "--c0", "--q0", "--lengths", "--measured", "--start", "--wheel-scale",
             "--joint-offsets")
_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^[-+]?(pi|\d*\.?\d*\*?pi)$")

# Library parameter names -> the option that sets them. Any other name (a file, table and
# key such as "sweep.toml: [solver] tol") is printed as it is, never as an invented option.
_OPTION = {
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
    "model.task": "--task",
    "seed": "--seed", "samples": "--samples",
}


def _gather(args: Sequence[str]) -> list[str]:
    """Join the numbers after a variadic option into one comma-separated value."""
    out: list[str] = []
    i = 0
    args = list(args)
    while i < len(args):
        tok = args[i]
        out.append(tok)
        i += 1
        if tok in _VARIADIC:
            nums = []
            while i < len(args) and _NUMBER.match(args[i]):
                nums.append(args[i])
                i += 1
            if nums:
                out.append(",".join(nums))
    return out


class _Numbers(click.ParamType):
    """Numbers separated by spaces or commas; ``pi`` expressions such as ``2*pi`` allowed."""

    name = "NUMBERS"

    def convert(self, value: Any, param: Any, ctx: Any) -> list[float]:
        if isinstance(value, list):
            return value
        from endoik.io.config import parse_number

        parts = [p for p in re.split(r"[,\s]+", str(value).strip()) if p]
        if not parts:
            self.fail("expected one or more numbers", param, ctx)
        try:
            return [parse_number("value", p) for p in parts]
        except ValueError as exc:
            self.fail(f"expected numbers separated by spaces or commas, got {value!r}"
                      f"{_why(exc)}", param, ctx)


class _Horizon(click.ParamType):
    """A positive number or a constant expression such as ``2*pi``."""

    name = "T"

    def convert(self, value: Any, param: Any, ctx: Any) -> float:
        from endoik.io.config import parse_number

        try:
            return parse_number("T", value)
        except ValueError as exc:
            self.fail(f"expected a number or an expression such as 2*pi, got {value!r}"
                      f"{_why(exc)}", param, ctx)


def _why(exc: Exception) -> str:
    """`` (the reason)`` of a refused number text, when there is one."""
    cause = exc.__cause__
    if cause is None and getattr(exc, "expected", None):
        return f" (expected {exc.expected})"  # type: ignore[attr-defined]
    return f" ({cause})" if cause is not None and str(cause) else ""


NUMBERS = _Numbers()
HORIZON = _Horizon()


class _Real(click.ParamType):
    """A number of an option, read by :func:`endoik.expressions.parse_number` (ASCII digits, no
    underscores or hexadecimal, finite), in an optional interval: the same syntax as in
    files and expressions, in place of Python's ``float``, which takes ``٠.١`` and ``1_0``."""

    name = "float"

    def __init__(self, low: float | None = None, high: float | None = None) -> None:
        self.low, self.high = low, high

    def convert(self, value: Any, param: Any, ctx: Any) -> float:
        from endoik.io.config import parse_number

        try:
            out = parse_number("value", value)
        except ValueError as exc:
            self.fail(f"expected a number such as 0.5, 1e-3 or 2*pi, got {value!r}"
                      f"{_why(exc)}", param, ctx)
        if (self.low is not None and out < self.low) or (self.high is not None
                                                         and out > self.high):
            self.fail(f"expected a number in [{self.low}, {self.high}], got {value!r}",
                      param, ctx)
        return out


class _Integer(click.ParamType):
    """An integer of an option: ASCII digits with an optional sign and at most 30 digits,
    in ``[low, high]`` (Python's ``int`` takes ``２００`` and ``1_000``)."""

    name = "integer"
    _TEXT = re.compile(r"[+-]?[0-9]{1,30}")

    def __init__(self, low: int | None = None, high: int | None = None) -> None:
        self.low, self.high = low, high

    def convert(self, value: Any, param: Any, ctx: Any) -> int:
        if isinstance(value, int) and not isinstance(value, bool):
            out = value
        elif isinstance(value, str) and self._TEXT.fullmatch(value.strip()):
            out = int(value.strip())
        else:
            self.fail(f"expected an integer written in ASCII digits (at most 30), got "
                      f"{value!r}", param, ctx)
        if (self.low is not None and out < self.low) or (self.high is not None
                                                         and out > self.high):
            top = "inf" if self.high is None else self.high
            self.fail(f"expected an integer in [{self.low}, {top}], got {value!r}", param, ctx)
        return out


def _strict_numbers(group: click.Group) -> None:
    """Give every option of every command that click reads as ``float`` or ``int`` (ranges
    included) the strict types above, keeping its range: one place, so options added later
    are covered too."""
    for command in group.commands.values():
        if isinstance(command, click.Group):
            _strict_numbers(command)
        for param in command.params:
            kind = param.type
            if isinstance(kind, click.FloatRange):
                param.type = _Real(kind.min, kind.max)
            elif isinstance(kind, click.IntRange):
                param.type = _Integer(kind.min, kind.max)
            elif isinstance(kind, click.types.FloatParamType):
                param.type = _Real()
            elif isinstance(kind, click.types.IntParamType):
                param.type = _Integer()


def _once(group: click.Group) -> None:
    """Refuse an option that takes one value given twice (``--json a --json b``), which click
    resolves silently to the last: each command's arguments are read once more, before
    click reads them, to find the repetition. One place, for options added later too."""
    for command in group.commands.values():
        if isinstance(command, click.Group):
            _once(command)
            continue
        parse = command.parse_args

        def parse_args(ctx: click.Context, args: list[str], command: click.Command = command,
                       parse: Callable[..., Any] = parse) -> list[str]:
            try:
                _, _, order = command.make_parser(ctx).parse_args(args=list(args))
            except click.ClickException:
                return parse(ctx, args)  # click's own message, from its own parse
            seen: set[str] = set()
            for param in order:
                single = isinstance(param, click.Option) and not param.multiple and \
                    not param.is_flag and not param.count
                if single and param.name in seen:
                    raise click.UsageError(f"{param.opts[-1]}: expected once, given twice "
                                           "(only one value is used)", ctx)
                seen.add(str(param.name))
            return parse(ctx, args)

        command.parse_args = parse_args  # type: ignore[method-assign]


def _paths(value: Any) -> list[str]:
    """The path or paths of an option value (None and "" skipped)."""
    values = value if isinstance(value, (list, tuple)) else [value]
    return [str(x) for x in values if x is not None and str(x) != ""]


def _no_clashes(inputs: dict[str, Any], outputs: dict[str, Any], folders: Sequence[str] = (),
                model: tuple[Any, Path | None] | None = None) -> None:
    """Refuse, before any work, an output path that is an input or another output
    (:func:`endoik._io.check_clashes`); ``model`` is ``(spec, base)`` of a model spec whose
    TOML or Python file is an input too."""
    from endoik._io import check_clashes
    from endoik.io.config import model_sources

    inputs = dict(inputs)
    if model is not None and isinstance(model[0], str):
        inputs["MODEL"] = [str(p) for p in model_sources(model[0], model[1])]
    elif model is not None and isinstance(model[0], dict):  # --urdf FILE or --dh FILE
        inputs.update({f"--{k}": model[0][k] for k in ("urdf", "dh") if model[0].get(k)})
    check_clashes({k: _paths(val) for k, val in inputs.items()},
                  {k: _paths(val) for k, val in outputs.items()}, folders)


# --- error handling ---------------------------------------------------------------------------
def _label(parameter: str, sources: dict[str, str]) -> str:
    """The option (or file key) that set the library parameter ``parameter``."""
    if ": " in parameter:  # a file, table and key: printed as it is
        return parameter
    key = parameter.split(".", 1)[0] if parameter.startswith(("params.", "target.")) \
        else parameter.split("[", 1)[0]
    src = sources.get(key)
    if src and src != "option":
        return f"{parameter} ({src})"
    if key == "params" and parameter != "params":
        return f"--param {parameter.split('.', 1)[1]}"
    return _OPTION.get(parameter, parameter)


def _fail(message: str, code: int = EXIT_INVALID) -> None:
    click.echo(f"Error: {message}", err=True)
    sys.exit(code)


@contextlib.contextmanager
def _guard(ctx: click.Context, sources: dict[str, str] | None = None) -> Iterator[None]:
    """Turn library errors into a message naming the option, and exit status 2."""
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
            _fail(f"{_label(exc.parameter, sources or {})}: {body}")
        _fail(str(exc))
    except Exception as exc:
        if debug:
            _traceback()
        _fail(f"internal error ({type(exc).__name__}: {exc}); rerun with --debug for the "
              f"traceback", EXIT_INTERNAL)


def _traceback() -> None:
    """With ``--debug``: the traceback of the error being handled, on stderr (the exit status
    stays the error's own)."""
    import traceback

    click.echo(traceback.format_exc().rstrip(), err=True)


def _debug_option(f: Callable[..., Any]) -> Callable[..., Any]:
    def set_debug(ctx: click.Context, _param: Any, value: bool) -> bool:
        if value:
            ctx.find_root().meta["endoik.debug"] = True
        return value

    return click.option("--debug", is_flag=True, expose_value=False, callback=set_debug,
                        is_eager=True, help="Also show the traceback of any error (the exit "
                        "status stays the same).")(f)


# --- the group --------------------------------------------------------------------------------
@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100},
             epilog="""\b
Examples:
  endoik models
  endoik solve chained-form --target 2 3 4
  endoik solve planar-arm --lengths 1 1 1 --target 1.5 1 --plot figs
  endoik solve --help""")
@click.version_option(package_name="endoik", prog_name="endoik")
@_debug_option
def cli() -> None:
    """endoik: inverse kinematics of mobile manipulators in the endogenous configuration space.

    Solve K(c) = y_d for a built-in model, a TOML model file or a Python factory with the
    singularity-robust Jacobian inverse, and draw the result. Exit status: 0 converged,
    1 not converged, 2 invalid input, 3 internal error.
    """


# --- models -----------------------------------------------------------------------------------
@cli.command("models", epilog="""\b
Examples:
  endoik models
  endoik models --json
  endoik models unicycle-2r --toml > my-robot.toml""")
@click.argument("name", required=False)
@click.option("--json", "as_json", is_flag=True, help="Print the catalogue as JSON.")
@click.option("--toml", "as_toml", is_flag=True,
              help="Print the TOML model file of NAME (a starting point for your own model).")
@click.option("--urdf", type=click.Path(dir_okay=False),
              help="List a URDF's joints, their limits and the links a --tip may be.")
@click.option("--tip", metavar="LINK", help="With --urdf: the chain from --base-link to LINK.")
@click.option("--base-link", metavar="LINK", help="With --urdf: the link the arm starts at.")
@_debug_option
@click.pass_context
def models_cmd(ctx: click.Context, name: str | None, as_json: bool, as_toml: bool,
               urdf: str | None, tip: str | None, base_link: str | None) -> None:
    """List the built-in models: name, n, m, p, r and a description.

    n is the platform posture dimension, m the number of controls, p the number of arm
    joints, r the task dimension. With NAME, show that model's symbols and equations. With
    --urdf, what a URDF offers `endoik solve --urdf`: its joints and limits, the links a tip
    may be and, with --tip, the chain.
    """
    if urdf is not None or tip is not None or base_link is not None:
        _models_urdf(ctx, name, as_toml, as_json, urdf, tip, base_link)
        return
    with _guard(ctx):
        from endoik.models import CATALOGUE, get

        if as_toml and name is None:
            _fail("--toml: needs a model NAME, e.g. endoik models unicycle-2r --toml")
        if name is not None:
            model = get(name)
            if as_toml:
                from endoik.io.config import model_to_toml

                click.echo(model_to_toml(model), nl=False)
                return
            info = _model_info(model, CATALOGUE[name].summary)
            if as_json:
                click.echo(json.dumps(info, indent=1))
                return
            for key in ("name", "kind", "description"):
                click.echo(f"{key:12s} {info[key]}")
            click.echo(f"{'dimensions':12s} n={info['n']} m={info['m']} p={info['p']} "
                       f"r={info['r']}")
            for key in ("q", "u", "x"):
                click.echo(f"{key:12s} {', '.join(info[key]) or '-'}")
            click.echo(f"{'params':12s} {info['params'] or '-'}")
            if info["G"]:
                click.echo(f"{'G':12s} {info['G']}")
            click.echo(f"{'k':12s} {info['k']}")
            return
        rows = []
        for key, entry in CATALOGUE.items():
            info = _model_info(get(key), entry.summary)
            info["kind"] = entry.kind
            rows.append(info)
        if as_json:
            click.echo(json.dumps(rows, indent=1))
            return
        width = max(len(r["name"]) for r in rows)
        click.echo(f"{'name':{width}s}   n   m   p   r  description")
        for r in rows:
            click.echo(f"{r['name']:{width}s} {r['n']:3d} {r['m']:3d} {r['p']:3d} {r['r']:3d}  "
                       f"{r['description']}")


def _models_urdf(ctx: click.Context, name: str | None, as_toml: bool, as_json: bool,
                 urdf: str | None, tip: str | None, base_link: str | None) -> None:
    """``endoik models --urdf FILE [--tip LINK] [--base-link LINK] [--json]``."""
    if urdf is None:
        raise click.UsageError("--tip, --base-link: only with --urdf FILE")
    if name is not None or as_toml:
        raise click.UsageError("--urdf: not with a model NAME or --toml")
    with _guard(ctx):
        from endoik.models.robotspec import urdf_summary

        info = urdf_summary(urdf, tip=tip, base_link=base_link)
        if as_json:
            click.echo(json.dumps(info, indent=1))
            return

        def limits(val: Any) -> str:
            return "-" if val is None else f"[{val[0]:g}, {val[1]:g}]"

        click.echo(f"{'robot':12s} {info['robot']} ({info['file']})")
        click.echo(f"{'root link':12s} {info['root']}")
        click.echo("joints:")
        width = max([len(j["name"]) for j in info["joints"]] + [4])
        click.echo(f"  {'name':{width}s}  {'type':10s} {'limits':22s} {'velocity':9s} "
                   "parent -> child")
        for j in info["joints"]:
            vel = "-" if j["velocity"] is None else f"{j['velocity']:g}"
            mimic = f" (mimics {j['mimic']})" if j["mimic"] else ""
            click.echo(f"  {j['name']:{width}s}  {j['type']:10s} {limits(j['limits']):22s} "
                       f"{vel:9s} {j['parent']} -> {j['child']}{mimic}")
        start = base_link or info["root"]
        click.echo(f"tips (links --tip may be, from {start}; moving joints above each):")
        click.echo("  " + ", ".join(f"{t['link']} ({t['joints']})" for t in info["tips"]))
        if "chain" in info:
            ch = info["chain"]
            click.echo(f"chain {ch['base']} -> {ch['tip']}: "
                       + ", ".join(f"{j['name']} ({j['kind']}, {limits(j['limits'])})"
                                   for j in ch["joints"]))
            click.echo(f"{'solve':12s} endoik solve --urdf {urdf} --tip {ch['tip']}"
                       + (f" --base-link {base_link}" if base_link else "")
                       + " --target X Y Z ROLL PITCH YAW")


def _model_info(model: Any, summary: str) -> dict[str, Any]:
    from endoik.models import CATALOGUE

    name = next((k for k, e in CATALOGUE.items() if e.summary == summary), model.name)
    return {
        "name": name, "kind": CATALOGUE[name].kind if name in CATALOGUE else "model",
        "description": summary, "n": model.n, "m": model.m, "p": model.p, "r": model.r,
        "q": [str(s) for s in model.q], "u": [str(s) for s in model.u],
        "x": [str(s) for s in model.x],
        "params": {str(s): v for s, v in model.params.items()},
        "G": [[str(e) for e in model.G.row(i)] for i in range(model.n)],
        "k": [str(e) for e in model.k],
    }


# --- solve ------------------------------------------------------------------------------------
def _param_pairs(_ctx: Any, _param: Any, values: tuple[str, ...]) -> dict[str, str] | None:
    out: dict[str, str] = {}
    for item in values:
        key, sep, val = item.partition("=")
        if not sep or not key.strip() or not val.strip():
            raise click.BadParameter(f"expected NAME=VALUE, got {item!r}")
        if key.strip() in out:
            raise click.BadParameter(f"expected each parameter once, got {key.strip()!r} "
                                     "twice")
        out[key.strip()] = val.strip()
    return out or None


_SOLVE_EPILOG = """\b
Model:
  MODEL is a built-in model in kebab case (see `endoik models`), a TOML model
  file (robot.toml), or a Python factory returning an endoik.Model
  (path/to/file.py:factory; this imports, hence runs, that file). It may
  instead come from --problem.
\b
Defaults:
  basis   chained-form: the paper's {1, sin t} on T = 2*pi (--basis paper);
          robots (tiago, ur5-car, --urdf, --dh): rest with 4 functions,
          sin(k pi t/T), controls zero at 0 and T, the motion timed to the
          robot's speed limits (without -T), the robot's joint limits on, the
          arm driven from its home (mid-range);
          other platforms: fourier with 3 functions, {1, sin wt, cos wt},
          w = 2*pi/T, on T = 1; a stationary arm (planar-arm) takes no basis,
          horizon, q0, steps or metric.
          --basis-size is the number of basis functions per control, b: odd
          (2K+1) for fourier, degree+1 for legendre, the pieces of
          piecewise (default 4), 2 for paper, the sines of rest and
          rest-smooth (1 - cos 2 pi k t/T, rates zero at 0 and T too).
  c0      every coefficient and joint 0.1 (the paper's lambda0), s numbers.
  q0      the origin; steps 200; metric coefficients (M = I, the paper's);
          kappa 0.5; tol 1e-6; max-iter 10000; inverse sri; step adaptive
          (h alone, e.g. --h 0.1, is the paper's fixed step).
\b
Problem file (--problem problem.toml): any option as a top-level key, with
  dashes or underscores (max_iter = 500); options on the command line win.
  model = "chained-form"
  target = [2, 3, 4]
  kappa = 0.5
\b
Pose targets (a pose task: tiago, ur5-car, from_urdf(..., task="pose")):
  --target takes 16 numbers, a 4x4 homogeneous pose row-major, or 6 numbers
  x y z roll pitch yaw (metres, radians; URDF's fixed-axis rpy, R = Rz(yaw)
  Ry(pitch) Rx(roll)); a problem file takes target = [[...], ...] (4 rows)
  or target = { xyz = [1.2, 0.6, 0.8], rpy = [0, 0, 0] }. A matrix that is
  not a rigid transform is refused (exit 2). --json adds "pose" (the pose
  at T) and "target_pose", both 4x4.
\b
Output: --json, --plot and --animate are checked before the solve and written
  atomically; on an error none of them is left behind. The JSON is strict:
  NaN and infinity are written as null.
\b
Examples:
  endoik solve chained-form --target 2 3 4
  endoik solve chained-form --target 2 3 4 --json out.json --plot figs
  endoik solve planar-arm --lengths 1 1 1 --target 1.5 1 --animate arm.gif
  endoik solve unicycle-2r --target 1 1.5 --basis legendre --basis-size 3 -T 2
  endoik solve robot.toml --target 1 1.5
  endoik solve my_robot.py:build --target 1 1.5 --param l1=0.8
  endoik solve tiago --target 1.2 0.6 0.8 0 0 0 --json pose.json
  endoik solve --urdf panda.urdf --tip panda_hand_tcp --target 0.5 0.2 0.5 3.14159 0 0
  endoik solve --dh arm.toml --platform none --task position --target 0.8 0.2 0.3
  endoik solve tiago --target 1.2 0.6 0.8 0 0 0 --export plan.bag --export-rate 50
  endoik solve --problem problem.toml --kappa 0.2
  endoik solve --problem pose.json   (the rerun block of a saved result)"""


def _robot_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """``--urdf``/``--dh`` and the options of a robot given by its own file."""
    from endoik.models.robotspec import PLATFORMS

    for opt in reversed([
        click.option("--urdf", type=click.Path(dir_okay=False), help="A robot's URDF file "
                     "as the model's arm (with --tip; `endoik models --urdf FILE` lists its "
                     "links)."),
        click.option("--tip", metavar="LINK", help="The URDF link that is the end effector."),
        click.option("--base-link", metavar="LINK", help="The URDF link the arm starts at "
                     "[the root of the tip's tree]."),
        click.option("--dh", type=click.Path(dir_okay=False), help="A DH table (TOML; "
                     "format in the README) as the model's arm."),
        click.option("--platform", type=click.Choice(list(PLATFORMS)), help="The platform "
                     "that carries a --urdf/--dh arm; none: a stationary arm [unicycle]."),
        click.option("--task", "robot_task", type=click.Choice(["pose", "position",
                                                                "position+yaw"]),
                     help="What of a --urdf/--dh arm's end effector is compared with the "
                     "target [pose].")]):
        f = opt(f)
    return f


def _robot_spec(options: dict[str, Any], model: str | None) -> dict[str, Any] | None:
    """The model spec ``{urdf|dh, tip, base_link, platform, task}`` of ``--urdf``/``--dh``
    (file names made absolute, so that the rerun block names the same files), or None; the
    robot options are removed from ``options``."""
    given = {k: options.pop(k) for k in ("urdf", "dh", "tip", "base_link", "platform",
                                         "robot_task")}
    files = [k for k in ("urdf", "dh") if given[k] is not None]
    if not files:
        extra = [k for k, val in given.items() if val is not None]
        if extra:
            flag = "--task" if extra[0] == "robot_task" else "--" + extra[0].replace("_", "-")
            raise click.UsageError(f"{flag}: only with --urdf FILE or --dh FILE")
        return None
    if len(files) == 2:
        raise click.UsageError("--urdf, --dh: give one of them")
    if model is not None:
        raise click.UsageError(f"MODEL: give either MODEL ({model}) or --{files[0]}, not both")
    if files[0] == "dh" and (given["tip"] or given["base_link"]):
        raise click.UsageError("--tip, --base-link: only with --urdf (a DH table ends at its "
                               "tool)")
    if files[0] == "urdf" and not given["tip"]:
        raise click.UsageError("--tip: missing; name the URDF link that is the end effector "
                               f"(`endoik models --urdf {given['urdf']}` lists them)")
    spec: dict[str, Any] = {files[0]: str(Path(given[files[0]]).absolute())}
    for key, name in (("tip", "tip"), ("base_link", "base_link"), ("platform", "platform"),
                      ("robot_task", "task")):
        if given[key] is not None:
            spec[name] = given[key]
    return spec


@cli.command("solve", epilog=_SOLVE_EPILOG)
@click.argument("model", required=False)
@_robot_options
@click.option("--problem", "problem_file", type=click.Path(dir_okay=False),
              help="A problem file (TOML) with any of these options, or a result saved with "
              "--json (its rerun block); the command line wins.")
@click.option("--target", type=NUMBERS,
              help="Task-space target y_d: r numbers, e.g. 2 3 4. A pose task (tiago, "
              "ur5-car) takes 16 numbers (a 4x4 pose, row-major) or 6: x y z roll pitch yaw "
              "(URDF's fixed-axis rpy, radians).")
@click.option("--c0", type=NUMBERS, help="Start c0 = (lambda, x): s numbers [0.1 each].")
@click.option("--q0", type=NUMBERS, help="Initial platform posture: n numbers [0 each].")
@click.option("--lengths", type=NUMBERS, help="Link lengths of planar-arm [1 1 1].")
@click.option("--param", "params", multiple=True, callback=_param_pairs, metavar="NAME=VALUE",
              help="Set a model parameter (repeatable), e.g. --param l1=0.8.")
@click.option("--basis", type=click.Choice(list(BASIS_KINDS)),
              help="Control basis kind [see Defaults].")
@click.option("--basis-size", type=click.IntRange(min=1),
              help="Basis functions per control, b [see Defaults].")
@click.option("-T", "--horizon", "T", type=HORIZON, help="Horizon T, e.g. 2*pi [see Defaults].")
@click.option("--steps", type=click.IntRange(min=1), help="RK4 time steps on [0, T] [200].")
@click.option("--metric", type=click.Choice(["coefficients", "L2"]),
              help="Inner product of c: M = I, or the L2 form (3) [coefficients].")
@click.option("--kappa", type=float, help="Regularisation kappa of the SRI inverse (13) [0.5].")
@click.option("--h", type=float, help="Step size h of iteration (17) [0.1]; alone, the "
              "paper's fixed step.")
@click.option("--tol", type=float, help="Stop when ||e|| <= tol [1e-6].")
@click.option("--max-iter", type=int, help="Iteration limit [10000].")
@click.option("--restarts", type=click.IntRange(min=0, max=10_000),
              help="Where the start does not converge, up to this many more starts within "
              "the joint limits (deterministic); the best is returned [0].")
@click.option("--inverse", type=click.Choice(["sri", "pinv", "transpose"]),
              help="Jacobian inverse [sri].")
@click.option("--step", type=click.Choice(["fixed", "adaptive"]),
              help="Fixed step h (the paper's), or adaptive [adaptive; fixed when only "
              "--h is given].")
@click.option("--constraint", "constraints", multiple=True, metavar="TEXT",
              help="A constraint along the motion (repeatable), e.g. 'control-bounds "
              "lower=-1 upper=1', 'joint-limits lower=-1,-1 upper=1,1', 'state-bounds "
              "state=phi lower=-0.5 upper=0.5', 'obstacle center=1,0 radius=0.3 on=platform'.")
@click.option("--objective", type=click.Choice(["min-norm", "none"]),
              help="Among the solutions, the one of least ||c - c_ref||_M [none].")
@click.option("--scene", "scene_path", type=click.Path(dir_okay=False),
              help="Plan around the bodies of this scene file (TOML, docs/constraints.md): "
              "the robot's collision geometry keeps --margin from them and from itself.")
@click.option("--margin", type=float, help="Least distance kept by --scene, in m [0.02].")
@click.option("--json", "json_path", type=click.Path(dir_okay=False),
              help="Write the result (settings, c, controls, trajectory, errors) as JSON.")
@click.option("--plot", "plot_dir", type=click.Path(file_okay=False),
              help="Write the figures (PNG) into this folder.")
@click.option("--animate", "gif_path", type=click.Path(dir_okay=False),
              help="Write an animation of the motion over [0, T] (GIF).")
@click.option("--frames", type=click.IntRange(min=2, max=1000), default=40, show_default=True,
              help="Frames of the animation.")
@click.option("--export", "export_paths", multiple=True, type=click.Path(),
              help="Write the motion for a robot (repeatable): traj.csv or traj.parquet (a "
              "table with named columns and units), plan.bag (a ROS 2 bag: Twist on cmd_vel, "
              "Odometry, a JointTrajectory, JointStates), traj.ros.json (the bag's messages "
              "as JSON).")
@click.option("--export-rate", "export_rate", type=float, metavar="HZ",
              help="Sample the exports at HZ, the motion integrated again [the RK4 grid].")
@click.option("--html", "html_path", type=click.Path(dir_okay=False),
              help="Write an interactive view of the motion: one HTML page that opens offline.")
@click.option("--quiet", "-q", is_flag=True,
              help="Print nothing on success (only why, when it did not converge).")
@_debug_option
@click.pass_context
def solve_cmd(ctx: click.Context, model: str | None, problem_file: str | None, quiet: bool,
              json_path: str | None, plot_dir: str | None, gif_path: str | None, frames: int,
              **options: Any) -> None:
    """Solve the inverse kinematics K(c) = y_d and print a summary.

    Runs the singularity-robust Jacobian inverse kinematics algorithm, iteration (17):
    c <- c - h J^SRI(c) (K(c) - y_d). Exit status 0 when it converged, 1 when it did not
    (the summary says why), 2 on invalid input.
    """
    sources: dict[str, str] = {}
    with _guard(ctx, sources):
        from endoik._io import check_output

        export_paths, html_path = options.pop("export_paths"), options.pop("html_path")
        export_rate = options.pop("export_rate")
        opts: dict[str, Any] = {}
        base: Path | None = None
        if problem_file is not None:
            from endoik.io.config import load_problem_file

            for key, val in load_problem_file(problem_file).items():
                opts[key] = val
                sources[key] = f"in {problem_file}"
            base = Path(problem_file).parent
        robot = _robot_spec(options, model)
        cli_values: dict[str, Any] = dict(options, model=model if robot is None else robot)
        cli_values["constraints"] = list(cli_values["constraints"]) or None
        for key, val in cli_values.items():
            if val is not None:
                opts[key] = val
                sources[key] = "option"
        scene_path, margin = opts.pop("scene_path", None), opts.pop("margin", None)
        sources.pop("scene_path", None), sources.pop("margin", None)
        if scene_path is not None or margin is not None:  # collision avoidance (--scene)
            from endoik.errors import InvalidInputError
            from endoik.geometry import Collision

            if scene_path is None:
                raise InvalidInputError("margin", margin, "--scene FILE with it")
            collision = Collision(scene_path, margin=0.02 if margin is None else margin)
            opts["constraints"] = [*(opts.get("constraints") or []), collision]
            sources["constraints"] = "option"
        # every output path is checked before any work, against the inputs and each other
        _no_clashes({"--problem": problem_file, "--scene": scene_path},
                    {"--json": json_path, "--plot": plot_dir, "--animate": gif_path,
                     "--export": list(export_paths), "--html": html_path}, ["--plot"],
                    model=(opts.get("model"), base if sources.get("model") != "option"
                           else None))
        if json_path is not None:
            check_output("json", json_path)
        if plot_dir is not None:
            check_output("plot", plot_dir, folder=True)
        if gif_path is not None:
            check_output("animate", gif_path, suffix=".gif")
        _check_exports(export_paths, html_path, export_rate)
        result, _problem, spec = _solve(opts, sources, base, quiet)
        if not quiet:
            _summary(result, spec)
        elif not result.converged:
            click.echo(result.message, err=True)
        _outputs(result, opts, json_path, plot_dir, gif_path, frames, quiet,
                 export_paths=export_paths, html_path=html_path, export_rate=export_rate)
    sys.exit(EXIT_OK if result.converged else EXIT_NOT_CONVERGED)


def _check_exports(export_paths: Sequence[str], html_path: str | None,
                   export_rate: float | None = None) -> None:
    """``--export``, ``--export-rate`` and ``--html``, checked before any work."""
    from endoik import _validate as v
    from endoik._io import check_output
    from endoik.errors import InvalidInputError
    from endoik.io.export import FORMATS, _is_bag, _suffix

    if export_rate is not None:
        v.real("export_rate", export_rate, low=0.0, low_open=True)
    for path in export_paths:
        kind = _suffix(Path(path))
        if kind not in FORMATS:
            raise InvalidInputError("export", path, "a file name ending in "
                                    + ", ".join(FORMATS))
        if kind == ".bag":  # a rosbag2 is a folder; only a bag is replaced
            check_output("export", path, folder=True)
            if Path(path).exists() and not _is_bag(Path(path)):
                raise InvalidInputError("export", path, "a new folder name or an existing "
                                        "rosbag2 folder (it holds something else)")
        else:
            check_output("export", path)
    if html_path is not None:
        if Path(html_path).suffix.lower() not in (".html", ".htm"):
            raise InvalidInputError("html", html_path, "a file name ending in .html")
        check_output("html", html_path)


def _numbers(key: str, value: Any) -> list[float] | None:
    from endoik.io.config import _numbers as numbers

    return None if value is None else numbers(key, value)


def _solve(opts: dict[str, Any], sources: dict[str, str], base: Path | None,
           quiet: bool) -> tuple[Any, Any, str]:
    from endoik import _validate as v
    from endoik._io import Progress
    from endoik.io import warm
    from endoik.io.config import BUILD_KEYS, POSE_FORMS, build_problem, check_solver, parse_target
    from endoik.solve.solver import solve

    spec = opts.get("model")
    if spec is None:
        raise click.UsageError("MODEL: missing; give a built-in name (see `endoik models`), "
                               "file.toml or file.py:factory, or 'model' in --problem")
    solver = {k: opts[k] for k in ("kappa", "h", "tol", "max_iter", "inverse", "step",
                                   "restarts") if opts.get(k) is not None}
    check_solver(solver)  # before the model is built and compiled
    with Progress(3, enabled=None if not quiet else False) as progress:
        progress.stage("building the model")
        build_opts = {k: opts[k] for k in BUILD_KEYS if opts.get(k) is not None}

        model_base = base if sources.get("model", "option") != "option" else None

        def build() -> Any:
            return build_problem(build_opts, base=model_base)

        # a problem solved before is rebuilt from the cache, without SymPy
        problem = warm.recall(build_opts, build, model_base)
        recalled = problem is not None
        if problem is None:
            problem = build()
        if opts.get("target") is None:
            task = problem.task
            if task is not None and task.is_pose:
                raise click.UsageError(f"--target: missing; give the pose of "
                                       f"{problem.model.name}'s end effector: {POSE_FORMS}; "
                                       "e.g. --target 1.2 0.6 0.8 0 0 0")
            raise click.UsageError(f"--target: missing; give {problem.dim} numbers (the "
                                   f"task-space point of {problem.model.name}), e.g. --target "
                                   + " ".join(["1"] * problem.dim))
        target = parse_target(problem, opts["target"])
        c0_in = _numbers("c0", opts.get("c0"))
        c0 = None if c0_in is None else v.vector("c0", c0_in, problem.s)
        progress.stage("compiling kernels (cached after the first run; a new model takes "
                       "up to a minute)")
        _ = problem.kernels
        if not recalled:
            warm.remember(build_opts, problem, model_base)
        progress.stage("solving")
        from endoik.solve.objectives import objective_from_dict

        objective = objective_from_dict(opts.get("objective"))
        result = solve(problem, target, c0, objective=objective, **solver)
    return result, problem, _spec_text(spec)


def _spec_text(spec: Any) -> str:
    """A model spec as the summary prints it (a robot's file by its name and tip)."""
    if isinstance(spec, dict) and ("urdf" in spec or "dh" in spec):
        kind = "urdf" if "urdf" in spec else "dh"
        tip = f" -> {spec['tip']}" if spec.get("tip") else ""
        return f"{Path(spec[kind]).name}{tip} on {spec.get('platform', 'unicycle')}"
    return str(spec)


def _summary(result: Any, spec: str) -> None:
    pr = result.problem
    basis = pr.basis.describe() if pr.basis is not None else None
    if basis is None:
        where = "stationary arm"
    elif basis["kind"] == "functions":
        where = f"basis {{{', '.join(basis['functions'])}}} on T = {pr.T:g}"
    else:
        where = (f"basis {basis['kind']} ({basis['size']} functions per control) on "
                 f"T = {pr.T:g}")
    st = result.settings
    inv = st.inverse.name
    inv_text = f"{inv}, kappa = {st.inverse.kappa:g}" if inv == "sri" else inv
    lines = [
        ("status", result.status),
        ("", result.message),
        ("model", f"{spec} (n={pr.n}, m={pr.m}, p={pr.p}, r={pr.r}, s={pr.s}), {where}, "
                  + (f"{pr.steps} RK4 steps, " if pr.n else "") + f"metric {pr.metric}"),
        ("solver", f"{inv_text}, h = {st.step.h0:g}, step {st.step.name}"),
        ("target", _fmt(result.target) if not _is_pose(pr) else
         _fmt_pose(pr.task.pose_of(result.target))),
        *([("pose at T", _fmt_pose(pr.pose(result.c)))] if _is_pose(pr) else []),
        ("iterations", str(result.iterations)),
        ("final error", f"{result.final_error:.3e}"
                        + (f" (discretisation estimate {result.discretisation_error:.1e})"
                           if pr.n else "")),
        ("time", f"{1e3 * result.time_s:.1f} ms solving (with Numba's compiles on a first "
                 f"use), {1e3 * result.compile_s:.0f} ms generating, compiling or loading "
                 "kernels"),
        ("c", _fmt(result.c)),
    ]
    for key, val in lines:
        click.echo(f"{key:12s} {val}")


def _fmt(a: Any) -> str:
    return "[" + ", ".join(f"{float(v):.6g}" for v in a) + "]"


def _is_pose(problem: Any) -> bool:
    """Whether the problem's task is a pose (targets and results are 4x4 poses)."""
    return problem.task is not None and problem.task.is_pose


def _fmt_pose(T: Any) -> str:
    """A 4x4 pose as ``xyz [...] rpy [...]`` (URDF's roll-pitch-yaw, radians)."""
    from endoik.problem.tasks import rpy_of

    return f"xyz {_fmt(T[:3, 3])} rpy {_fmt(rpy_of(T[:3, :3]))}"


def _rerun(opts: dict[str, Any], result: Any) -> dict[str, Any]:
    """The effective options, as a problem file would hold them (``basis_size`` is the
    number of functions per control, as everywhere)."""
    from endoik.io.config import basis_name

    pr = result.problem
    spec = opts.get("model")
    out: dict[str, Any] = {"model": dict(spec) if isinstance(spec, dict) else str(spec)}
    if opts.get("lengths") is not None:
        out["lengths"] = _numbers("lengths", opts["lengths"])
    if opts.get("params"):
        out["params"] = {k: float(v) for k, v in opts["params"].items()}
    out["target"] = pr.task.pose_of(result.target).tolist() if _is_pose(pr) else \
        result.target.tolist()
    out["c0"] = result.c0.tolist()
    if pr.n:
        out["q0"] = pr.q0.tolist()
        kind = basis_name(pr.basis)
        if kind is not None:
            out["basis"] = kind
            out["basis_size"] = int(pr.basis.size)
        timing = result.details.get("timing")
        out["T"] = "auto" if timing else pr.T  # a timed motion: planned again, timed again
        out["steps"] = pr.steps
        out["metric"] = pr.metric
    st = result.settings
    out["h"] = st.step.h0
    out["tol"] = st.tol
    out["max_iter"] = st.max_iter
    if opts.get("restarts"):
        out["restarts"] = int(opts["restarts"])
    out["inverse"] = st.inverse.name
    out["step"] = st.step.name
    if st.inverse.name == "sri":
        out["kappa"] = st.inverse.kappa
    if pr.constraints:
        out["constraints"] = _constraint_table(pr.constraints)
    if opts.get("objective") is not None:
        out["objective"] = opts["objective"]
    return out


def _constraint_table(constraints: Sequence[Any]) -> dict[str, list[dict[str, Any]]]:
    """The problem's constraints (the model's limits resolved) as a problem file's
    ``[constraints]`` table: ``{joint_limits = [{lower, upper, joints}], ...}``; an infinite
    bound is written as null (JSON), which reads back as no bound."""
    out: dict[str, list[dict[str, Any]]] = {}
    for con in constraints:
        desc = dict(con.describe())
        kind = desc.pop("kind")
        key = "obstacles" if kind in ("obstacle", "obstacles") else kind
        out.setdefault(key, []).append({k: (list(val) if isinstance(val, tuple) else val)
                                        for k, val in desc.items() if val is not None})
    return out


def _outputs(result: Any, opts: dict[str, Any], json_path: str | None, plot_dir: str | None,
             gif_path: str | None, frames: int, quiet: bool, *,
             export_paths: Sequence[str] = (), html_path: str | None = None,
             export_rate: float | None = None) -> None:
    """Write the requested outputs to temporary names, then rename them all at once; on any
    error nothing is left (not even a folder this command made)."""
    from endoik._io import Outputs, Progress, to_json
    from endoik.errors import InvalidInputError
    from endoik.io.export import result_record

    show = None if (plot_dir or gif_path) and not quiet else False
    with Progress(2, enabled=show) as progress, Outputs() as out:
        option, where = "json", json_path
        try:
            if json_path is not None:
                data = result_record(result)
                if _is_pose(result.problem):
                    data["target_pose"] = result.problem.task.pose_of(result.target).tolist()
                    data["pose"] = result.problem.pose(result.c).tolist()
                data["rerun"] = _rerun(opts, result)
                Path(out.stage(json_path)).write_text(to_json(data) + "\n")
            if plot_dir is not None:
                option, where = "plot", plot_dir
                progress.stage("drawing figures")
                write_figures(result, plot_dir, stage=out.stage)
            if gif_path is not None:
                option, where = "animate", gif_path
                progress.stage("animating")
                from endoik.viz.animation import animate

                animate(result, out.stage(gif_path), frames=frames)
            for path in export_paths:
                option, where = "export", path
                from endoik.io.export import export

                export(result, out.stage(path), export_rate)
            if html_path is not None:
                option, where = "html", html_path
                from endoik.viz.viewer import write_html

                write_html(result, out.stage(html_path))
            written = out.commit()
        except InvalidInputError as exc:
            if exc.parameter in ("path", "folder", "rate", "frames"):
                raise InvalidInputError(option, where, exc.expected) from None
            raise
        except OSError as exc:
            raise InvalidInputError(option, where, f"a writable path ({exc.strerror or exc})"
                                    ) from None
    if written and not quiet:
        click.echo(f"{'wrote':12s} {', '.join(written)}")


def _write_json(path: str, data: Any) -> None:
    """Write ``data`` as strict JSON (NaN and infinity as null), atomically."""
    from endoik._io import check_output, write_json
    from endoik.errors import InvalidInputError

    check_output("json", path)
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        write_json(path, data)
    except OSError as exc:
        raise InvalidInputError("json", path, f"a writable file ({exc.strerror})") from None


def write_figures(result: Any, folder: str | Path, *, dpi: int = 100,
                  stage: Callable[[Path], Path] | None = None) -> list[str]:
    """Write every figure that applies to ``result`` into ``folder``; returns the file names
    (see :func:`endoik.viz.plotting.write_figures`). With ``stage`` (see
    :class:`endoik._io.Outputs`) the figures are drawn in a temporary folder and each is
    staged to its place in ``folder``."""
    import shutil
    import tempfile

    from endoik.viz import plotting

    if stage is None:
        return plotting.write_figures(result, folder, dpi=dpi)
    out = Path(folder)
    scratch = Path(tempfile.mkdtemp(prefix=".endoik-figures-"))
    try:
        names = []
        for drawn in plotting.write_figures(result, scratch, dpi=dpi):
            target = out / Path(drawn).name
            shutil.move(drawn, stage(target))
            names.append(str(target))
        return names
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


# --- commands implemented in other modules ----------------------------------------------------
def _writable_folder(value: str) -> str:
    """An option callback: ``value`` can be written as a folder (checked before any work)."""
    from endoik._io import check_output
    from endoik.errors import InvalidInputError

    try:
        check_output("out", value, folder=True)
    except InvalidInputError as exc:
        raise click.BadParameter(exc.expected + f", got {value!r}") from None
    return value


def _optional(module: str, attr: str) -> Any:
    """``module.attr`` of endoik, or an invalid-input error saying it is not available."""
    import importlib

    try:
        mod = importlib.import_module(f"endoik.{module}")
    except ImportError:
        mod = None
    func = getattr(mod, attr, None)
    if func is None:
        _fail(f"endoik.{module}.{attr} is not available in this installation")
    return func


@cli.command("view", epilog="""\b
Examples:
  endoik solve unicycle-2r --target 1 1.5 --json result.json
  endoik view result.json
  endoik view result.json --out motion.html""")
@click.argument("result_file", metavar="RESULT.json", type=click.Path(dir_okay=False,
                                                                      exists=True))
@click.option("--out", "out_path", type=click.Path(dir_okay=False),
              help="The page to write [RESULT.html beside RESULT.json].")
@click.option("--quiet", "-q", is_flag=True, help="Print nothing.")
@_debug_option
@click.pass_context
def view_cmd(ctx: click.Context, result_file: str, out_path: str | None, quiet: bool) -> None:
    """Write the interactive view (one offline HTML page) of a saved result.

    RESULT.json is the file of `endoik solve --json`: the page shows the platform's path,
    posture and arm over time (slider and play button), the target, obstacles and the error
    history.
    """
    with _guard(ctx):
        from endoik.errors import InvalidInputError
        from endoik.viz.viewer import read_result, write_html

        out = out_path or str(Path(result_file).with_suffix(".html"))
        if Path(out).suffix.lower() not in (".html", ".htm"):
            _fail(f"--out: expected a file name ending in .html, got {out!r}")
        _no_clashes({"RESULT.json": result_file}, {"--out": out})
        try:
            sc = read_result(result_file)
        except InvalidInputError as exc:
            _fail(str(exc) if exc.parameter.startswith(result_file) else
                  f"{result_file}: expected {exc.expected}")
        try:
            write_html(sc, out)
        except InvalidInputError as exc:
            raise InvalidInputError("out", out, exc.expected) from None
        if not quiet:
            click.echo(f"{'wrote':12s} {out}")


@cli.command("reproduce", epilog="""\b
Examples:
  endoik reproduce --out out
  endoik reproduce --out out --quick --quiet""")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="out",
              show_default=True, callback=lambda _c, _p, val: _writable_folder(val),
              help="Folder for the report (report.md, report.json) and the figures.")
@click.option("--quick", is_flag=True, help="Small sample sizes (the report says which).")
@click.option("--seed", type=int, help="Seed of the random sampling.")
@click.option("--quiet", "-q", is_flag=True, help="No progress display and no summary.")
@_debug_option
@click.pass_context
def reproduce_cmd(ctx: click.Context, out_dir: str, quick: bool, seed: int | None,
                  quiet: bool) -> None:
    """Reproduce the paper's Section 5: every number and figure, into --out.

    Writes report.md (each number of the paper beside the computed one), report.json and the
    figures. Exit status 0 when it ran, whether or not every number agrees (the report says).
    """
    with _guard(ctx):
        run = _optional("io.reproduce", "run")
        kw: dict[str, Any] = {"progress": (not quiet) and sys.stderr.isatty(), "quick": quick}
        if seed is not None:
            kw["seed"] = seed
        t0 = time.perf_counter()
        report = run(out_dir, **kw)
        if not quiet:
            rows = report.get("rows", []) if isinstance(report, dict) else []
            compared = [r for r in rows if r.get("agrees") is not None]
            agree = sum(1 for r in compared if r["agrees"])
            click.echo(f"wrote {Path(out_dir) / 'report.md'} in {time.perf_counter() - t0:.1f} s"
                       + (f"; {agree} of {len(compared)} rows compared with the paper agree "
                          "(the report says why the others do not)" if compared else ""))


@cli.command("sweep", epilog="""\b
Output: OUT holds chunk-NNNNN.parquet files (readable as one table with
  pandas.read_parquet(OUT)), a record _chunk-NNNNN.json of each (row count and
  SHA-256) and _sweep.json (the sweep's digest, which covers the sweep file and
  the model file it names). A rerun skips the chunks whose record verifies.
  model = "file.py:factory" in [problem] imports, hence runs, that file.
\b
Examples:
  endoik sweep sweep.toml --out results
  endoik sweep sweep.toml --out results --workers 4
  endoik sweep sweep.toml --out results --scheduler tcp://10.0.0.5:8786""")
@click.argument("sweep_files", metavar="SWEEP.toml", nargs=-1,
                type=click.Path(dir_okay=False))
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True,
              help="Folder for the Parquet chunks (a rerun skips the chunks already there).")
@click.option("--scheduler", help="Address of a running Dask scheduler; default: a local "
              "cluster.")
@click.option("--workers", type=click.IntRange(min=1, max=256), default=2, show_default=True,
              help="Processes of the local cluster.")
@click.option("--quiet", "-q", is_flag=True, help="No progress display and no summary.")
@_debug_option
@click.pass_context
def sweep_cmd(ctx: click.Context, sweep_files: tuple[str, ...], out_dir: str,
              scheduler: str | None, workers: int, quiet: bool) -> None:
    """Run many solves (a grid or a seeded random sample) from a sweep file, on Dask.

    The sweep file format is described in the endoik.io.sweep module. Everything is checked
    before a cluster starts; a refused sweep leaves OUT as it was. Exit status 0 when every
    chunk is written.
    """
    if len(sweep_files) != 1:
        got = "none" if not sweep_files else f"{len(sweep_files)}: {', '.join(sweep_files)}"
        raise click.UsageError(f"SWEEP.toml: expected one sweep file, got {got}; run "
                               "endoik sweep once per file, each with its own --out")
    with _guard(ctx):
        run_sweep = _optional("io.sweep", "run_sweep")
        summary = run_sweep(sweep_files[0], out_dir, scheduler=scheduler, workers=workers,
                            progress=(not quiet) and sys.stderr.isatty())
        if not quiet:
            click.echo(str(summary))
        elif getattr(summary, "error", ""):
            click.echo(summary.error, err=True)
        if not getattr(summary, "complete", True):
            sys.exit(EXIT_NOT_CONVERGED)


# --- radius -----------------------------------------------------------------------------------
def _radius_estimates(problem: Any, spec: str, c0: Any, ball: float, *, h: float, kappa: float,
                      samples: int, seed: int) -> dict[str, Any]:
    """Sampled lambda* and omega (curvature) over the ball ``||c - c0|| <= ball`` of any
    problem, and the radii they give (conditional, as every radius)."""
    from endoik import _validate as v
    from endoik import convergence as cv
    from endoik.errors import InvalidInputError

    h = v.real("h", h, low=0.0, high=2.0, low_open=True, high_open=True)
    kappa = v.real("kappa", kappa, low=0.0, low_open=True)
    ball = v.real("ball", ball, low=0.0, high=v.MAX_MAGNITUDE, low_open=True)
    start = problem.default_start() if c0 is None else problem.config(c0, "c0")
    region = cv.Region.ball(start, ball)
    om = cv.estimate_omega(problem, region, method="curvature", samples=samples, seed=seed)
    lam = cv.estimate_lambda_star(problem, region, samples=samples, seed=seed)
    out: dict[str, Any] = {"model": spec, "s": problem.s, "r": problem.r, "h": h,
                           "kappa": kappa, "metric": problem.metric, "region": region.description,
                           "omega": om.to_dict(), "lambda_star": lam.to_dict()}
    if lam.value > 0 and om.value > 0:
        try:
            out["radius_19"] = cv.radius(h, kappa, om.value, lam.value)
        except InvalidInputError as exc:
            out["radius_19"] = None
            out["radius_19_note"] = str(exc)
        out["radius_tight"] = cv.radius_tight(h, kappa, om.value, lam.value)
    else:
        out["radius_19"] = out["radius_tight"] = None
        out["radius_note"] = (f"lambda_min(D) reaches {lam.value:.3g} in the ball: a singular "
                              "configuration, so no radius")
    out["condition"] = cv.CONDITION
    return out


_RADIUS_EPILOG = """\b
Every radius is conditional: ||e0|| < r implies convergence only if
lambda_min(D(c_k)) >= lambda* at every iterate c_k (and (18) holds along every
step). A start inside the region where lambda* was derived does not ensure it;
--target checks it on the ball the iteration can reach from c0.
\b
Constants:
  planar-arm and chained-form (the paper's Section 5): the paper's analytic omega
  and lambda* over its regions (--eps, --eta); --estimate adds sampled ones.
  Any other MODEL (catalogue name, model.toml, file.py:factory), or --c0/--ball:
  sampled lambda* and omega over the ball ||c - c0|| <= --ball (estimates, seeded).
\b
Examples:
  endoik radius chained-form
  endoik radius chained-form --h 0.1 --kappa 0.5 --eps 1e-3 --eta 1
  endoik radius planar-arm --lengths 1 1 1 --eps 1e-3 --json radius.json
  endoik radius chained-form --estimate --samples 100 --seed 1
  endoik radius unicycle-2r --c0 0.1 0.1 0.1 0.1 0.1 0.1 0.3 0.3 --ball 0.2
  endoik radius robot.toml --target 1 1.5 --samples 50"""


@cli.command("radius", epilog=_RADIUS_EPILOG)
@click.argument("model", metavar="MODEL")
@click.option("--h", type=float, default=0.1, show_default=True, help="Step size h of (17).")
@click.option("--kappa", type=float, default=0.5, show_default=True,
              help="Regularisation kappa of (13).")
@click.option("--eps", type=float, default=1e-3, show_default=True,
              help="Paper's models: |s3| >= eps (arm), l1^2 + l3^2 >= eps^2 (chained form).")
@click.option("--eta", type=float, default=1.0, show_default=True,
              help="Paper's chained form: l2^2 + l4^2 <= eta^2.")
@click.option("--lengths", type=NUMBERS, help="Link lengths of planar-arm [1 1 1].")
@click.option("--param", "params", multiple=True, callback=_param_pairs, metavar="NAME=VALUE",
              help="Set a model parameter (repeatable).")
@click.option("--basis", type=click.Choice(list(BASIS_KINDS)),
              help="Control basis kind, as for `endoik solve` [the model's default].")
@click.option("--basis-size", type=click.IntRange(min=1),
              help="Basis functions per control, as for `endoik solve`.")
@click.option("-T", "--horizon", "T", type=HORIZON, help="Horizon T, e.g. 2*pi.")
@click.option("--steps", type=click.IntRange(min=1), default=200, show_default=True,
              help="RK4 time steps on [0, T].")
@click.option("--metric", type=click.Choice(["coefficients", "L2"]), default="coefficients",
              show_default=True, help="Inner product of the configurations.")
@click.option("--c0", type=NUMBERS, help="Centre of the ball (the start) [0.1 each].")
@click.option("--ball", type=float, help="Radius of the ball about c0 for the sampled "
              "constants [0.5].")
@click.option("--target", type=NUMBERS, help="Check Theorem 4.1's conditions for this target "
              "on the ball the iteration can reach from c0 (endoik.convergence.certify).")
@click.option("--estimate", is_flag=True,
              help="Paper's models: also estimate omega, delta and lambda* over the region.")
@click.option("--samples", type=click.IntRange(min=1), default=200, show_default=True,
              help="Samples of the numeric estimates.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the numeric estimates.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False),
              help="Also write the numbers as JSON.")
@_debug_option
@click.pass_context
def radius_cmd(ctx: click.Context, model: str, h: float, kappa: float, eps: float, eta: float,
               lengths: list[float] | None, params: dict[str, str] | None, basis: str | None,
               basis_size: int | None, T: float | None, steps: int, metric: str,
               c0: list[float] | None, ball: float | None, target: list[float] | None,
               estimate: bool, samples: int, seed: int, json_path: str | None) -> None:
    """Radii of convergence, eq. (19) and tighter, conditional on lambda_min(D) >= lambda*.

    For the paper's two examples prints omega (18), lambda*, alpha (24), beta (25), the radius
    (19) and the tighter radii with the paper's analytic constants (metric M = I). For any
    model, sampled estimates of lambda* and omega over a ball about c0, labelled as estimates;
    with --target, whether the theorem's conditions hold on the ball the iteration can reach.
    Each radius holds only while lambda_min(D(c_k)) >= lambda* at every iterate.
    """
    with _guard(ctx):
        from endoik import convergence as cv

        _no_clashes({}, {"--json": json_path}, model=(model, None))
        if json_path is not None:
            from endoik._io import check_output

            check_output("json", json_path)
        general = (model not in cv.PAPER_MODELS or params or basis or basis_size is not None
                   or T is not None or metric != "coefficients" or c0 is not None
                   or ball is not None or target is not None)
        if not general:
            kw: dict[str, Any] = {"h": h, "kappa": kappa, "eps": eps, "eta": eta,
                                  "estimate": estimate, "samples": samples, "seed": seed}
            if lengths is not None:
                if model != "planar-arm":
                    _fail("--lengths: only with planar-arm")
                kw["lengths"] = lengths
            out = cv.radius_report(model, **kw)
        else:
            problem = _radius_problem(model, lengths, params, basis, basis_size, T, steps,
                                      metric)
            if target is not None:
                cert = cv.certify(problem, target, c0, h=h, kappa=kappa, samples=samples,
                                  seed=seed)
                out = {"model": model, **cert.to_dict()}
                out.pop("rounds")
            else:
                out = _radius_estimates(problem, model, c0, 0.5 if ball is None else ball,
                                        h=h, kappa=kappa, samples=samples, seed=seed)
        for line in _radius_lines(out):
            click.echo(line)
        if json_path is not None:
            _write_json(json_path, out)


def _radius_problem(spec: str, lengths: list[float] | None, params: dict[str, str] | None,
                    basis: str | None, basis_size: int | None, T: float | None, steps: int,
                    metric: str) -> Any:
    """The problem ``endoik radius`` estimates on: the model spec resolved as for ``solve``
    (:func:`endoik.io.config.build_problem`)."""
    from endoik.io.config import build_problem

    options = {"model": spec, "lengths": lengths, "params": params, "basis": basis,
               "basis_size": basis_size, "T": T}
    problem = build_problem({k: val for k, val in options.items() if val is not None})
    if problem.n and (steps != problem.steps or metric != problem.metric):
        options |= {"steps": steps, "metric": metric}
        problem = build_problem({k: val for k, val in options.items() if val is not None})
    return problem


def _radius_lines(out: dict[str, Any]) -> list[str]:
    """``key value`` lines; a sampled estimate is printed with its sample count and seed."""
    lines = []
    for key, val in out.items():
        if isinstance(val, dict) and val.get("kind") == "estimate":
            lines.append(f"{key:22s} {_estimate_text(val)}")
        elif isinstance(val, dict):
            lines.append(f"{key}:")
            for k2, v2 in val.items():
                text = _estimate_text(v2) if isinstance(v2, dict) and "value" in v2 else \
                    _short_value(v2)
                lines.append(f"  {k2:20s} {text}")
        else:
            lines.append(f"{key:22s} {_short_value(val)}")
    return lines


def _estimate_text(est: dict[str, Any]) -> str:
    return (f"{est['value']:.6g} (estimate: sampled {est.get('sense', 'extremum')} of "
            f"{est.get('samples')} samples, {est.get('refined')} refined, seed {est.get('seed')})")


def _short_value(val: Any) -> str:
    if isinstance(val, float):
        return f"{val:.6g}"
    if isinstance(val, dict):
        return ", ".join(f"{k} = {_short_value(v)}" for k, v in val.items())
    if isinstance(val, list | tuple):
        return "[" + ", ".join(_short_value(v) for v in val) + "]"
    return str(val)


from endoik.app.learn import learn_group  # noqa: E402 (registered once the group exists)

cli.add_command(learn_group)

# after every command is registered: strict numbers and each option at most once, everywhere
_strict_numbers(cli)
_once(cli)


def main(argv: Sequence[str] | None = None) -> None:
    """Entry point of the ``endoik`` console script."""
    from endoik import _startup

    _startup.settle()
    args = _gather(sys.argv[1:] if argv is None else argv)
    try:
        cli.main(args=args, prog_name="endoik")
    except BrokenPipeError:  # output piped into a command that stopped reading (head)
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(EXIT_OK)


if __name__ == "__main__":  # pragma: no cover
    main()
