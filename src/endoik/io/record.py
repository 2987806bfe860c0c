"""A solve's result as a JSON record: its ``to_dict`` with its motion on the RK4 grid.

What ``endoik solve --json`` writes and the HTML view reads (:func:`result_record`); enough to
draw the motion again without the model (:func:`trajectory_record`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from endoik.io.atomic import replace_file
from endoik.io.motion import as_result, motion
from endoik.io.ros import pose_indices
from endoik.solver.result import finite

__all__ = ["result_record", "save_result", "trajectory_record"]


def trajectory_record(result: Any) -> dict[str, Any]:
    """The motion on the RK4 grid as JSON-ready lists with names: the ``trajectory`` of a saved
    result, enough to draw it again without the model (see :func:`endoik.viz.viewer.write_html`).

    Keys: ``t``; ``q``, ``u``, ``x``, ``y`` (lists of rows) with ``q_names``, ``u_names``,
    ``x_names``, ``y_names``, ``y_exprs`` (the task map k as text); ``points``: the chain's
    named points per sample (``{name: rows}``, from the model's ``points``; empty where the
    model has none); ``pose``: the indices in q of the platform's x, y and heading (None
    without a planar platform).

    Parameters
    ----------
    result : SolveResult
        A solve's result.

    Returns
    -------
    dict
        JSON-ready lists.

    Raises
    ------
    InvalidTypeError
        If ``result`` is not a solve's result.
    """
    from endoik.viz.plotting import chain_path

    result = as_result(result)
    mo = motion(result)
    chain = chain_path(result.problem.model, mo.q, mo.x)
    points: dict[str, Any] = {}
    if chain is not None:
        names, P = chain
        points = {name: P[:, j].tolist() for j, name in enumerate(names)}
    return {"t": mo.t.tolist(), "q": mo.q.tolist(), "u": mo.u.tolist(), "x": mo.x.tolist(),
            "y": mo.y.tolist(), "q_names": list(mo.q_names), "u_names": list(mo.u_names),
            "x_names": list(mo.x_names), "y_names": list(mo.y_names),
            "y_exprs": [str(e) for e in result.problem.model.k], "points": points,
            "pose": pose_indices(result.problem.model)}


def result_record(result: Any) -> dict[str, Any]:
    """The result's :meth:`~endoik.SolveResult.to_dict` with its motion (``trajectory``, see
    :func:`trajectory_record`): what ``endoik solve --json`` writes and the view reads.

    Parameters
    ----------
    result : SolveResult
        A solve's result.

    Returns
    -------
    dict
        JSON-ready (non-finite numbers as None).

    Raises
    ------
    InvalidTypeError
        If ``result`` is not a solve's result.
    """
    result = as_result(result)
    return finite({**result.to_dict(), "trajectory": trajectory_record(result)})


def save_result(result: Any, path: str | Path) -> Path:
    """Write :func:`result_record` as JSON, atomically (a temporary name renamed into place).

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    path : str or Path
        The JSON file.

    Returns
    -------
    Path
        The file written.

    Examples
    --------
    >>> import endoik as ek, tempfile, pathlib
    >>> problem = ek.Problem(ek.models.chained_form(), ek.Basis.fourier(1, T=1.0), steps=50)
    >>> res = ek.solve(problem, (1, 1, 1))
    >>> path = save_result(res, pathlib.Path(tempfile.mkdtemp()) / "r.json")
    >>> path.suffix
    '.json'
    """
    record = json.dumps(result_record(result), indent=1, allow_nan=False)
    return replace_file(Path(path), lambda tmp: tmp.write_text(record))
