"""Stationary arms (n = 0): the planar arm of Section 5.1 with any number of links."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from endoik.errors import InvalidInputError
from endoik.problem.model import Model

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")


def planar_arm(lengths: Sequence[float] = (1.0, 1.0, 1.0)) -> Model:
    """Planar arm with revolute joints, Section 5.1.

    ``k(x) = (sum_i l_i cos(x_1 + ... + x_i), sum_i l_i sin(x_1 + ... + x_i))``; with three unit
    links this is the paper's 3R arm. Joints ``x1..xp``, parameters ``l1..lp``; r = 2.

    Parameters
    ----------
    lengths : sequence of float
        The link lengths ``l1..lp`` (default three unit links).

    Returns
    -------
    Model
        The stationary arm (n = 0, p = len(lengths), r = 2).
    """
    if isinstance(lengths, (str, bytes)):
        raise InvalidInputError("lengths", lengths, "a sequence of positive numbers")
    try:
        values = [float(v) for v in lengths]
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidInputError("lengths", lengths, "a sequence of positive numbers") from exc
    if len(values) > 50:
        raise InvalidInputError("lengths", f"{len(values)} links", "at most 50 links")
    if not values or any(not (v > 0) or v != v or v == float("inf") for v in values):
        raise InvalidInputError("lengths", lengths, "at least one positive, finite link length")
    p = len(values)
    x = sp.symbols(f"x1:{p + 1}", real=True)
    ls = sp.symbols(f"l1:{p + 1}", positive=True)
    angle = sp.Integer(0)
    px = py = sp.Integer(0)
    points = {"base": sp.Matrix([0, 0])}
    for i, (xi, li) in enumerate(zip(x, ls, strict=True)):
        angle = angle + xi
        px += li * sp.cos(angle)
        py += li * sp.sin(angle)
        points["tip" if i == p - 1 else f"joint{i + 2}"] = sp.Matrix([px, py])
    return Model(q=[], u=[], x=x, G=None, k=sp.Matrix([px, py]), points=points,
                 params=dict(zip(ls, values, strict=True)), name=f"planar-arm-{p}r",
                 description=f"planar {p}R arm, task (x, y) of the end effector (Section 5.1)")
