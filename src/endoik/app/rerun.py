"""The rerun block of a saved result: the effective options, as a problem file holds them.

``endoik solve --json`` writes it under ``"rerun"``; ``endoik solve --problem result.json``
reads it back, so a saved result names the run that made it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["constraint_table", "is_pose", "number_list", "rerun_block"]


def number_list(key: str, value: Any) -> list[float] | None:
    """The numbers of an option or file value (one number or a list), or None.

    Parameters
    ----------
    key : str
        The parameter, named by an error.
    value : object
        A number, a number's text, a list of them, or None.

    Returns
    -------
    list of float or None
        The numbers; None when ``value`` is None.

    Raises
    ------
    endoik.errors.InvalidInputError
        A value that is not a non-empty list of numbers.
    """
    from endoik.io.numbers import numbers

    return None if value is None else numbers(key, value)


def is_pose(problem: Any) -> bool:
    """Whether the problem's task is a pose (targets and results are 4x4 poses).

    Parameters
    ----------
    problem : endoik.Problem
        The problem.

    Returns
    -------
    bool
        True for a pose task.
    """
    return problem.task is not None and problem.task.is_pose


def rerun_block(opts: dict[str, Any], result: Any) -> dict[str, Any]:
    """The effective options of a solve, as a problem file would hold them.

    ``basis_size`` is the number of functions per control, as everywhere. A robot's inverse,
    where none was given, is left out, so that the rerun takes the same default.

    Parameters
    ----------
    opts : dict
        The options the solve was given (command line and problem file merged).
    result : endoik.Result
        The solve's result (its problem and settings, with every default resolved).

    Returns
    -------
    dict
        The problem file's keys and values.
    """
    pr = result.problem
    spec = opts.get("model")
    out: dict[str, Any] = {"model": dict(spec) if isinstance(spec, dict) else str(spec)}
    if opts.get("lengths") is not None:
        out["lengths"] = number_list("lengths", opts["lengths"])
    if opts.get("params"):
        out["params"] = {k: float(v) for k, v in opts["params"].items()}
    out["target"] = pr.task.pose_of(result.target).tolist() if is_pose(pr) else \
        result.target.tolist()
    out["c0"] = result.c0.tolist()
    if pr.n:
        out |= _motion_keys(result)
    st = result.settings
    out["h"] = st.step.h0
    out["tol"] = st.tol
    out["max_iter"] = st.max_iter
    if opts.get("restarts"):
        out["restarts"] = int(opts["restarts"])
    out["step"] = st.step.name
    if pr.model.robot is None or opts.get("inverse") is not None or \
            opts.get("kappa") is not None:
        out["inverse"] = st.inverse.name
        if st.inverse.name == "sri":
            out["kappa"] = st.inverse.kappa
    # else a robot's default inverse, left out: the rerun takes the same default, whose kappa
    # the solve chose (and under a collision's rows lowered as it went, see endoik.solve)
    if pr.constraints:
        out["constraints"] = constraint_table(pr.constraints)
    if opts.get("objective") is not None:
        out["objective"] = opts["objective"]
    return out


def _motion_keys(result: Any) -> dict[str, Any]:
    """The keys of a mobile problem: q0, the basis, T, steps and metric."""
    from endoik.io.config import basis_name

    pr = result.problem
    out: dict[str, Any] = {"q0": pr.q0.tolist()}
    kind = basis_name(pr.basis)
    if kind is not None:
        out["basis"] = kind
        out["basis_size"] = int(pr.basis.size)
    timing = result.details.get("timing")
    out["T"] = "auto" if timing else pr.T  # a timed motion: planned again, timed again
    out["steps"] = pr.steps
    out["metric"] = pr.metric
    return out


def constraint_table(constraints: Sequence[Any]) -> dict[str, list[dict[str, Any]]]:
    """The problem's constraints as a problem file's ``[constraints]`` table.

    The model's limits are resolved: ``{joint_limits = [{lower, upper, joints}], ...}``; an
    infinite bound is written as null (JSON), which reads back as no bound.

    Parameters
    ----------
    constraints : sequence
        The problem's constraints (each with ``describe()``).

    Returns
    -------
    dict
        Kind -> the list of each constraint's keys.
    """
    out: dict[str, list[dict[str, Any]]] = {}
    for con in constraints:
        desc = dict(con.describe())
        kind = desc.pop("kind")
        key = "obstacles" if kind in ("obstacle", "obstacles") else kind
        out.setdefault(key, []).append({k: (list(val) if isinstance(val, tuple) else val)
                                        for k, val in desc.items() if val is not None})
    return out
