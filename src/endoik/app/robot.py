"""The robot options of ``endoik solve``: a robot given by its own URDF or DH table."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

__all__ = ["robot_options", "robot_spec"]


def robot_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """Add ``--urdf``/``--dh`` and the options of a robot given by its own file.

    Parameters
    ----------
    f : callable
        The command function.

    Returns
    -------
    callable
        ``f`` with the options.
    """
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


def robot_spec(options: dict[str, Any], model: str | None) -> dict[str, Any] | None:
    """The model spec ``{urdf|dh, tip, base_link, platform, task}`` of ``--urdf``/``--dh``.

    File names are made absolute, so that the rerun block names the same files.

    Parameters
    ----------
    options : dict
        The command's options; the robot options are removed from it.
    model : str or None
        The MODEL argument (refused beside ``--urdf``/``--dh``).

    Returns
    -------
    dict or None
        The spec, or None when neither ``--urdf`` nor ``--dh`` is given.

    Raises
    ------
    click.UsageError
        A robot option without its file, both files, MODEL beside one, or a missing ``--tip``.
    """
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
