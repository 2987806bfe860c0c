"""The command line run in this process, as ``endoik`` runs it: shared by the CLI tests."""

from __future__ import annotations

from click.testing import CliRunner, Result

from endoik.app.cli import _gather, cli


def invoke(*args: str, env: dict[str, str] | None = None) -> Result:
    """Run ``endoik ARGS`` in this process (numbers gathered as ``main`` gathers them).

    Parameters
    ----------
    *args : str
        The command line after ``endoik``.
    env : dict, optional
        Environment variables for the run.

    Returns
    -------
    click.testing.Result
        Exit code, stdout and stderr (apart), and the exception raised, if any.
    """
    return CliRunner().invoke(cli, _gather(list(args)), prog_name="endoik", env=env)
