"""A constraint kind defined outside the package: a half-plane the platform must stay in.

The kind implements the protocol of :mod:`endoik.constraints.base` (``describe`` and
``families``) on the library's rows along the motion, registers its parser, and is then solved
with, read from a problem-file table and from the command line. The solve is checked on the
motion integrated independently of the kernels (``solve_ivp``, 20 times finer than the RK4 grid).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from nlp_peer import TrueMotion

import endoik as ek
from endoik import _validate as v
from endoik.constraints import (
    Constraint,
    ConstraintParser,
    Family,
    PointFunctions,
    bind,
    constraint_from_text,
    constraints_from_dict,
    number_text,
    register,
    unregister,
)
from endoik.constraints.points import point_expr
from endoik.constraints.registry import parser_for
from endoik.constraints.states import MotionFunctions
from endoik.errors import ChoiceError, InvalidInputError
from endoik.models import unicycle_2r
from endoik.solver.constrained import solve_constrained


@dataclass(frozen=True)
class HalfPlane(Constraint):
    """``normal . p(t) <= offset`` along the whole motion for the point ``p`` named by ``on``."""

    normal: Any = (1.0, 0.0)
    offset: float = 0.0
    on: str = "platform"
    kind: str = field(default="half_plane", init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "normal", tuple(float(a) for a in
                                                 v.vector("HalfPlane.normal", self.normal)))
        object.__setattr__(self, "offset", v.real("HalfPlane.offset", self.offset))

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "normal": list(self.normal), "offset": self.offset,
                "on": self.on}

    def families(self, owner: int, bound: Any) -> list[Family]:
        pr = bound.problem
        a = np.array(self.normal)
        points = PointFunctions(pr.model, point_expr(pr.model, self.on, a.size))

        def fn(q: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            P, Dq, Dx = points(q, x)
            return P @ a - self.offset, np.einsum("d,jda->ja", a, Dq), \
                np.einsum("d,jda->ja", a, Dx)

        text = ", ".join(number_text(c) for c in a)
        label = f"HalfPlane: ({text}) . {self.on}(t) <= {number_text(self.offset)}"
        return [MotionFunctions(owner, pr.s, pr.m * pr.b, [(label, fn)], bound.speed())]


@pytest.fixture()
def half_planes() -> Iterator[ConstraintParser]:
    """The kind registered for one test, forgotten after it."""
    parser = register(ConstraintParser("half_planes", HalfPlane, ("normal", "offset", "on"),
                                       word="half-plane"))
    yield parser
    unregister("half_planes")


def test_a_registered_kind_is_solved_with(half_planes: ConstraintParser) -> None:
    """unicycle-2r to (2, 1): the free platform rises to y = 0.13; kept in y <= 0.05 the true
    path stays there, touching it, and the target is reached."""
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50)
    target = (2.0, 1.0)
    free = ek.solve(pr, target, step="adaptive", h=0.5)
    assert TrueMotion(pr, free.c).q[:, 1].max() > 0.1
    con = HalfPlane((0.0, 1.0), 0.05)
    res = solve_constrained(pr, target, constraints=[con], h=0.5, kappa=0.05)
    assert str(getattr(res.status, "value", res.status)) == "converged"
    mo = TrueMotion(pr, res.c)
    assert mo.q[:, 1].max() <= 0.05 + 1e-8
    assert mo.q[:, 1].max() >= 0.05 - 1e-3
    assert np.linalg.norm(mo.y_T - target) <= 2e-6
    assert any(b.startswith("HalfPlane: (0, 1) . platform(t) <= 0.05") for b in res.binding)
    value, _ = bind(pr, [con]).check(res.c)
    assert value[0] <= 1e-12  # the bound checked between samples holds too


def test_a_registered_kind_is_read_from_text_and_tables(half_planes: ConstraintParser) -> None:
    """The command line and a problem file's table name the kind by its parser."""
    want = HalfPlane((0.0, 1.0), 0.05)
    assert constraint_from_text("half-plane normal=0,1 offset=0.05") == want
    assert constraints_from_dict({"half-planes": {"normal": [0, 1], "offset": 0.05}}) == [want]
    assert constraints_from_dict({"half_planes": [{"normal": [1, 0]}, {"normal": [0, 1]}]}) == \
        [HalfPlane((1.0, 0.0)), HalfPlane((0.0, 1.0))]
    assert parser_for("half-plane") is half_planes
    with pytest.raises(InvalidInputError, match="keys among normal, offset, on"):
        constraint_from_text("half-plane normal=0,1 radius=1")
    with pytest.raises(ChoiceError, match="half-plane"):
        constraint_from_text("half-space normal=0,1")
    with pytest.raises(InvalidInputError, match="half_planes"):
        register(ConstraintParser("half_planes", HalfPlane, ("normal",)))


def test_an_unregistered_kind_is_refused() -> None:
    """Without the registration the kind is unknown, and the built-in kinds alone are named
    (the collision kind once the geometry package, which defines it, is imported)."""
    import endoik.geometry  # noqa: F401

    assert parser_for("half-plane") is None
    with pytest.raises(ChoiceError, match="obstacle") as err:
        constraint_from_text("half-plane normal=0,1")
    assert str(err.value).split(", got")[0] == (
        "constraint: expected one of 'control-bounds', 'joint-limits', 'state-bounds', "
        "'obstacle', 'collision'")
