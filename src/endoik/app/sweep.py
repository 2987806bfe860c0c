"""``endoik sweep``: many solves from a sweep file, on Dask, into Parquet chunks."""

from __future__ import annotations

import sys

import click

from endoik.app.common import EXIT_NOT_CONVERGED, debug_option, guard, optional

__all__ = ["sweep_cmd"]


@click.command("sweep", epilog="""\b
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
@debug_option
@click.pass_context
def sweep_cmd(ctx: click.Context, sweep_files: tuple[str, ...], out_dir: str,
              scheduler: str | None, workers: int, quiet: bool) -> None:
    """Run many solves (a grid or a seeded random sample) from a sweep file, on Dask.

    The sweep file format is described in the endoik.io.sweep module. Everything is checked
    before a cluster starts; a refused sweep leaves OUT as it was. Exit status 0 when every
    chunk is written.
    \f

    Parameters
    ----------
    ctx : click.Context
        The command's context.
    sweep_files : tuple of str
        The sweep file (exactly one).
    out_dir : str
        The folder of the chunks.
    scheduler : str or None
        The address of a running Dask scheduler.
    workers : int
        Processes of the local cluster.
    quiet : bool
        No progress display and no summary.

    Raises
    ------
    click.UsageError
        Not exactly one sweep file.
    """
    if len(sweep_files) != 1:
        got = "none" if not sweep_files else f"{len(sweep_files)}: {', '.join(sweep_files)}"
        raise click.UsageError(f"SWEEP.toml: expected one sweep file, got {got}; run "
                               "endoik sweep once per file, each with its own --out")
    with guard(ctx):
        run_sweep = optional("io.sweep", "run_sweep")
        summary = run_sweep(sweep_files[0], out_dir, scheduler=scheduler, workers=workers,
                            progress=(not quiet) and sys.stderr.isatty())
        if not quiet:
            click.echo(str(summary))
        elif getattr(summary, "error", ""):
            click.echo(summary.error, err=True)
        if not getattr(summary, "complete", True):
            sys.exit(EXIT_NOT_CONVERGED)
