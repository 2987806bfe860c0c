"""``endoik view``: the interactive view (one offline HTML page) of a saved result."""

from __future__ import annotations

from pathlib import Path

import click

from endoik.app.common import debug_option, fail, guard, no_clashes

__all__ = ["view_cmd"]


@click.command("view", epilog="""\b
Examples:
  endoik solve unicycle-2r --target 1 1.5 --json result.json
  endoik view result.json
  endoik view result.json --out motion.html""")
@click.argument("result_file", metavar="RESULT.json", type=click.Path(dir_okay=False,
                                                                      exists=True))
@click.option("--out", "out_path", type=click.Path(dir_okay=False),
              help="The page to write [RESULT.html beside RESULT.json].")
@click.option("--quiet", "-q", is_flag=True, help="Print nothing.")
@debug_option
@click.pass_context
def view_cmd(ctx: click.Context, result_file: str, out_path: str | None, quiet: bool) -> None:
    """Write the interactive view (one offline HTML page) of a saved result.

    RESULT.json is the file of `endoik solve --json`: the page shows the platform's path,
    posture and arm over time (slider and play button), the target, obstacles and the error
    history.
    \f

    Parameters
    ----------
    ctx : click.Context
        The command's context.
    result_file : str
        The saved result (JSON).
    out_path : str or None
        The page to write.
    quiet : bool
        Print nothing.
    """
    with guard(ctx):
        from endoik.errors import InvalidInputError
        from endoik.viz.viewer import read_result, write_html

        out = out_path or str(Path(result_file).with_suffix(".html"))
        if Path(out).suffix.lower() not in (".html", ".htm"):
            fail(f"--out: expected a file name ending in .html, got {out!r}")
        no_clashes({"RESULT.json": result_file}, {"--out": out})
        try:
            sc = read_result(result_file)
        except InvalidInputError as exc:
            fail(str(exc) if exc.parameter.startswith(result_file) else
                  f"{result_file}: expected {exc.expected}")
        try:
            write_html(sc, out)
        except InvalidInputError as exc:
            raise InvalidInputError("out", out, exc.expected) from None
        if not quiet:
            click.echo(f"{'wrote':12s} {out}")
