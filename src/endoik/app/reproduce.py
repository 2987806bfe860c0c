"""``endoik reproduce``: the paper's Section 5, every number and figure, into a folder."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import click

from endoik.app.common import debug_option, guard, optional, writable_folder

__all__ = ["reproduce_cmd"]


@click.command("reproduce", epilog="""\b
Examples:
  endoik reproduce --out out
  endoik reproduce --out out --quick --quiet""")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="out",
              show_default=True, callback=lambda _c, _p, val: writable_folder(val),
              help="Folder for the report (report.md, report.json) and the figures.")
@click.option("--quick", is_flag=True, help="Small sample sizes (the report says which).")
@click.option("--seed", type=int, help="Seed of the random sampling.")
@click.option("--quiet", "-q", is_flag=True, help="No progress display and no summary.")
@debug_option
@click.pass_context
def reproduce_cmd(ctx: click.Context, out_dir: str, quick: bool, seed: int | None,
                  quiet: bool) -> None:
    """Reproduce the paper's Section 5: every number and figure, into --out.

    Writes report.md (each number of the paper beside the computed one), report.json and the
    figures. Exit status 0 when it ran, whether or not every number agrees (the report says).
    \f

    Parameters
    ----------
    ctx : click.Context
        The command's context.
    out_dir : str
        The folder of the report and figures.
    quick : bool
        Small sample sizes.
    seed : int or None
        Seed of the random sampling.
    quiet : bool
        No progress display and no summary.
    """
    with guard(ctx):
        run = optional("io.reproduce", "run")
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
