"""The ``endoik`` command line: it parses, calls the library, and prints.

Exit status: 0 converged (or the command succeeded), 1 a solve did not converge, 2 invalid
input (the message names the option, or the file, table and key), 3 an unexpected internal
error. ``--debug`` adds the traceback of any error and keeps its exit status. Every output
path is checked before any work, against every input and every other output; outputs are
written atomically, and a command that fails leaves none of them behind. Numbers are read by
one parser (:func:`endoik.expressions.parse_number`) in every option, file and expression.
JSON output is strict: NaN and infinity are written as ``null``.

This module is the group: each command lives in its own module of :mod:`endoik.app`
(:mod:`~endoik.app.models`, :mod:`~endoik.app.solve`, :mod:`~endoik.app.view`,
:mod:`~endoik.app.reproduce`, :mod:`~endoik.app.sweep`, :mod:`~endoik.app.radius`,
:mod:`~endoik.app.learn`) and is registered here.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Sequence

import click

from endoik.app.common import EXIT_INTERNAL, EXIT_INVALID, EXIT_NOT_CONVERGED, EXIT_OK, debug_option
from endoik.app.learn import learn_group
from endoik.app.models import models_cmd
from endoik.app.params import once, strict_numbers
from endoik.app.radius import radius_cmd
from endoik.app.reproduce import reproduce_cmd
from endoik.app.solve import solve_cmd
from endoik.app.sweep import sweep_cmd
from endoik.app.view import view_cmd

__all__ = ["EXIT_INTERNAL", "EXIT_INVALID", "EXIT_NOT_CONVERGED", "EXIT_OK", "cli", "main"]

# Options that take several numbers: ``--target 2 3 4`` is read as ``--target 2,3,4``.
_VARIADIC = ("--target", "--c0", "--q0", "--lengths", "--measured", "--start", "--wheel-scale",
             "--joint-offsets")
# a number, or a non-finite one (gathered so that the option's own check names it)
_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^[-+]?(pi|\d*\.?\d*\*?pi)$"
                     r"|^[-+]?(nan|inf|infinity)$", re.IGNORECASE)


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


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100},
             epilog="""\b
Examples:
  endoik models
  endoik solve chained-form --target 2 3 4
  endoik solve planar-arm --lengths 1 1 1 --target 1.5 1 --plot figs
  endoik solve --help""")
@click.version_option(package_name="endoik", prog_name="endoik")
@debug_option
def cli() -> None:
    """endoik: inverse kinematics of mobile manipulators in the endogenous configuration space.

    Solve K(c) = y_d for a built-in model, a TOML model file or a Python factory with the
    singularity-robust Jacobian inverse, and draw the result. Exit status: 0 converged,
    1 not converged, 2 invalid input, 3 internal error.
    """


for _command in (models_cmd, solve_cmd, view_cmd, reproduce_cmd, sweep_cmd, radius_cmd,
                 learn_group):
    cli.add_command(_command)

# after every command is registered: strict numbers and each option at most once, everywhere
strict_numbers(cli)
once(cli)


def main(argv: Sequence[str] | None = None) -> None:
    """Entry point of the ``endoik`` console script.

    The start-up settings of a command (:func:`endoik._startup.settle`) are applied here,
    not on import.

    Parameters
    ----------
    argv : sequence of str or None
        The arguments [``sys.argv[1:]``].
    """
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
