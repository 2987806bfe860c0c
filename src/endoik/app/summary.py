"""The summary ``endoik solve`` prints: status, model, solver, target, error, time and c."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from endoik.app.rerun import is_pose

__all__ = ["fmt", "fmt_pose", "print_summary", "spec_text"]


def spec_text(spec: Any) -> str:
    """A model spec as the summary prints it (a robot's file by its name and tip).

    Parameters
    ----------
    spec : str or dict
        The model spec (a name or file, or a ``--urdf``/``--dh`` table).

    Returns
    -------
    str
        The spec's text.
    """
    if isinstance(spec, dict) and ("urdf" in spec or "dh" in spec):
        kind = "urdf" if "urdf" in spec else "dh"
        tip = f" -> {spec['tip']}" if spec.get("tip") else ""
        return f"{Path(spec[kind]).name}{tip} on {spec.get('platform', 'unicycle')}"
    return str(spec)


def fmt(a: Any) -> str:
    """Numbers as ``[a, b, ...]`` with 6 significant digits.

    Parameters
    ----------
    a : iterable of float
        The numbers.

    Returns
    -------
    str
        Their text.
    """
    return "[" + ", ".join(f"{float(v):.6g}" for v in a) + "]"


def fmt_pose(T: Any) -> str:
    """A 4x4 pose as ``xyz [...] rpy [...]`` (URDF's roll-pitch-yaw, radians).

    Parameters
    ----------
    T : ndarray
        The 4x4 homogeneous pose.

    Returns
    -------
    str
        Its text.
    """
    from endoik.problem.tasks import rpy_of

    return f"xyz {fmt(T[:3, 3])} rpy {fmt(rpy_of(T[:3, :3]))}"


def _where(pr: Any) -> str:
    """The basis and horizon of the summary's model line."""
    basis = pr.basis.describe() if pr.basis is not None else None
    if basis is None:
        return "stationary arm"
    if basis["kind"] == "functions":
        return f"basis {{{', '.join(basis['functions'])}}} on T = {pr.T:g}"
    return f"basis {basis['kind']} ({basis['size']} functions per control) on T = {pr.T:g}"


def print_summary(result: Any, spec: str) -> None:
    """Print the summary of a solve, one ``key value`` line each.

    Parameters
    ----------
    result : endoik.Result
        The solve's result.
    spec : str
        The model spec's text (:func:`spec_text`).
    """
    pr = result.problem
    st = result.settings
    inv = st.inverse.name
    inv_text = f"{inv}, kappa = {st.inverse.kappa:g}" if inv == "sri" else inv
    lines = [
        ("status", result.status),
        ("", result.message),
        ("model", f"{spec} (n={pr.n}, m={pr.m}, p={pr.p}, r={pr.r}, s={pr.s}), {_where(pr)}, "
                  + (f"{pr.steps} RK4 steps, " if pr.n else "") + f"metric {pr.metric}"),
        ("solver", f"{inv_text}, h = {st.step.h0:g}, step {st.step.name}"),
        ("target", fmt(result.target) if not is_pose(pr) else
         fmt_pose(pr.task.pose_of(result.target))),
        *([("pose at T", fmt_pose(pr.pose(result.c)))] if is_pose(pr) else []),
        ("iterations", str(result.iterations)),
        ("final error", f"{result.final_error:.3e}"
                        + (f" (discretisation estimate {result.discretisation_error:.1e})"
                           if pr.n else "")),
        ("time", f"{1e3 * result.time_s:.1f} ms solving (with Numba's compiles on a first "
                 f"use), {1e3 * result.compile_s:.0f} ms generating, compiling or loading "
                 "kernels"),
        ("c", fmt(result.c)),
    ]
    for key, val in lines:
        click.echo(f"{key:12s} {val}")
