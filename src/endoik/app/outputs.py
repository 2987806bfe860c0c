"""The files ``endoik solve`` writes: checked before the solve, written atomically after it.

``--json`` (the result record with its rerun block), ``--plot`` (the figures), ``--animate``
(a GIF), ``--export`` (CSV, Parquet, a ROS 2 bag, ROS-style JSON) and ``--html`` (the
interactive view) are staged under temporary names and renamed all at once; on any error
none of them is left behind, not even a folder this command made.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click

from endoik.app.rerun import is_pose, rerun_block
from endoik.io.export import format_of
from endoik.io.rosbag import is_bag

__all__ = ["OutputRequest", "write_figures"]


@dataclass(frozen=True)
class OutputRequest:
    """The outputs one ``endoik solve`` is asked for.

    Parameters
    ----------
    json_path, plot_dir, gif_path, html_path : str or None
        ``--json``, ``--plot``, ``--animate`` and ``--html``.
    frames : int
        Frames of the animation.
    export_paths : tuple of str
        The ``--export`` files.
    export_rate : float or None
        ``--export-rate`` (Hz).
    quiet : bool
        Print nothing on success.
    """

    json_path: str | None
    plot_dir: str | None
    gif_path: str | None
    frames: int
    export_paths: tuple[str, ...]
    html_path: str | None
    export_rate: float | None
    quiet: bool

    def paths(self) -> dict[str, Any]:
        """The output options and their paths, for :func:`endoik.app.common.no_clashes`.

        Returns
        -------
        dict
            Option -> path (or list of paths).
        """
        return {"--json": self.json_path, "--plot": self.plot_dir, "--animate": self.gif_path,
                "--export": list(self.export_paths), "--html": self.html_path}

    def check(self) -> None:
        """Check every output before any work: writable, and of a known format.

        Raises
        ------
        endoik.errors.InvalidInputError
            An output that cannot be written, or an export of an unknown format.
        """
        from endoik._io import check_output

        if self.json_path is not None:
            check_output("json", self.json_path)
        if self.plot_dir is not None:
            check_output("plot", self.plot_dir, folder=True)
        if self.gif_path is not None:
            check_output("animate", self.gif_path, suffix=".gif")
        _check_exports(self.export_paths, self.html_path, self.export_rate)

    def write(self, result: Any, opts: dict[str, Any]) -> None:
        """Write the requested outputs to temporary names, then rename them all at once.

        On any error nothing is left (not even a folder this command made).

        Parameters
        ----------
        result : endoik.Result
            The solve's result.
        opts : dict
            The effective options (for the rerun block of ``--json``).

        Raises
        ------
        endoik.errors.InvalidInputError
            An output that could not be written, named by its option.
        """
        from endoik._io import Outputs, Progress
        from endoik.errors import InvalidInputError

        show = None if (self.plot_dir or self.gif_path) and not self.quiet else False
        with Progress(2, enabled=show) as progress, Outputs() as out:
            where: list[Any] = ["json", self.json_path]
            try:
                self._stage(result, opts, progress, out, where)
                written = out.commit()
            except InvalidInputError as exc:
                if exc.parameter == "rate":  # the rate given, for the file it was given for
                    raise InvalidInputError("export_rate", exc.value,
                                            f"{exc.expected}, for {where[1]}") from None
                if exc.parameter in ("path", "folder", "frames"):
                    raise InvalidInputError(where[0], where[1], exc.expected) from None
                raise
            except OSError as exc:
                raise InvalidInputError(where[0], where[1], "a writable path "
                                        f"({exc.strerror or exc})") from None
        if written and not self.quiet:
            click.echo(f"{'wrote':12s} {', '.join(written)}")

    def _stage(self, result: Any, opts: dict[str, Any], progress: Any, out: Any,
               where: list[Any]) -> None:
        """Write each output to its staged name; ``where`` is kept at the one being written."""
        from endoik._io import to_json
        from endoik.io.export import result_record

        if self.json_path is not None:
            data = result_record(result)
            if is_pose(result.problem):
                data["target_pose"] = result.problem.task.pose_of(result.target).tolist()
                data["pose"] = result.problem.pose(result.c).tolist()
            data["rerun"] = rerun_block(opts, result)
            if any(getattr(c, "kind", None) == "collision" for c in result.problem.constraints):
                from endoik.viz.viewer import scene

                # the robot's collision bodies posed along the motion and the closest approach,
                # which `endoik view` draws and the trajectory alone cannot give back
                data["view"] = scene(result)
            Path(out.stage(self.json_path)).write_text(to_json(data) + "\n")
        if self.plot_dir is not None:
            where[:] = ["plot", self.plot_dir]
            progress.stage("drawing figures")
            write_figures(result, self.plot_dir, stage=out.stage)
        if self.gif_path is not None:
            where[:] = ["animate", self.gif_path]
            progress.stage("animating")
            from endoik.viz.animation import animate

            animate(result, out.stage(self.gif_path), frames=self.frames)
        for path in self.export_paths:
            where[:] = ["export", path]
            from endoik.io.export import export

            export(result, out.stage(path), self.export_rate)
        if self.html_path is not None:
            where[:] = ["html", self.html_path]
            from endoik.viz.viewer import write_html

            write_html(result, out.stage(self.html_path))


def _check_exports(export_paths: tuple[str, ...], html_path: str | None,
                   export_rate: float | None = None) -> None:
    """``--export``, ``--export-rate`` and ``--html``, checked before any work."""
    from endoik import _validate as v
    from endoik._io import check_output
    from endoik.errors import InvalidInputError
    from endoik.io.export import FORMATS

    if export_rate is not None:
        v.real("export_rate", export_rate, low=0.0, low_open=True)
    for path in export_paths:
        kind = format_of(Path(path))
        if kind not in FORMATS:
            raise InvalidInputError("export", path, "a file name ending in "
                                    + ", ".join(FORMATS))
        if kind == ".bag":  # a rosbag2 is a folder; only a bag is replaced
            check_output("export", path, folder=True)
            if Path(path).exists() and not is_bag(Path(path)):
                raise InvalidInputError("export", path, "a new folder name or an existing "
                                        "rosbag2 folder (it holds something else)")
        else:
            check_output("export", path)
    if html_path is not None:
        if Path(html_path).suffix.lower() not in (".html", ".htm"):
            raise InvalidInputError("html", html_path, "a file name ending in .html")
        check_output("html", html_path)


def write_figures(result: Any, folder: str | Path, *, dpi: int = 100,
                  stage: Callable[[Path], Path] | None = None) -> list[str]:
    """Write every figure that applies to ``result`` into ``folder``.

    See :func:`endoik.viz.plotting.write_figures`. With ``stage`` (see
    :class:`endoik._io.Outputs`) the figures are drawn in a temporary folder and each is
    staged to its place in ``folder``.

    Parameters
    ----------
    result : endoik.Result
        The result to draw.
    folder : str or Path
        Where the figures go.
    dpi : int
        Resolution of the PNG files.
    stage : callable or None
        Maps a final path to the temporary path to write it at.

    Returns
    -------
    list of str
        The figures' file names (their final paths).
    """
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
