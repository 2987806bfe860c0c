"""Every bad input is refused with a documented endoik exception naming the parameter."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sympy as sp
from budget import bounded_work

import endoik as ek
from endoik.errors import (
    ChoiceError,
    EndoikError,
    InvalidInputError,
    InvalidTypeError,
    ModelError,
    NonFiniteError,
    ShapeError,
)
from endoik.models import (
    chained_form,
    get,
    kinematic_car,
    planar_arm,
    unicycle_2r,
    unicycle_3r,
)
from endoik.solver import inverses

t = sp.Symbol("t")
a, L = sp.symbols("a L")
q1, u1 = sp.symbols("q1 u1")
B = ek.Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi)
CF = chained_form()
P = ek.Problem(CF, B)
ARM = planar_arm([1, 1, 1])
Y = [1.0, 1.0, 1.0]
NAN = float("nan")


def _model(**kw: Any) -> ek.Model:
    base: dict[str, Any] = {"q": [], "u": [], "x": [a], "G": None, "k": [a]}
    return ek.Model(**(base | kw))


# (label, call, exception, message pattern)
CASES: list[tuple[str, Callable[[], object], type[Exception], str]] = [
    # --- Basis constructors
    ("fourier order str", lambda: ek.Basis.fourier("2", T=1.0), InvalidTypeError,
     "order: expected an integer, got '2'"),
    ("fourier order negative", lambda: ek.Basis.fourier(-1, T=1.0), InvalidInputError,
     r"order: expected an integer in \[0, 1000\]"),
    ("fourier order huge", lambda: ek.Basis.fourier(10**9, T=1.0), InvalidInputError,
     r"order: expected an integer in \[0, 1000\], got 1000000000"),
    ("fourier order float", lambda: ek.Basis.fourier(2.0, T=1.0), InvalidTypeError, "order"),
    ("fourier order bool", lambda: ek.Basis.fourier(True, T=1.0), InvalidTypeError, "order"),
    ("fourier T str", lambda: ek.Basis.fourier(2, T="1"), InvalidTypeError,
     "T: expected a real number"),
    ("fourier T nan", lambda: ek.Basis.fourier(2, T=NAN), NonFiniteError,
     "T: expected a finite number"),
    ("fourier T inf", lambda: ek.Basis.fourier(2, T=np.inf), NonFiniteError, "T"),
    ("fourier T zero", lambda: ek.Basis.fourier(2, T=0.0), InvalidInputError,
     r"T: expected a number in \(0.0, inf\], got 0.0"),
    ("fourier T negative", lambda: ek.Basis.fourier(2, T=-1.0), InvalidInputError, "T"),
    ("legendre degree negative", lambda: ek.Basis.legendre(-1, T=1.0), InvalidInputError,
     "degree"),
    ("legendre degree huge", lambda: ek.Basis.legendre(10_000, T=1.0), InvalidInputError,
     r"degree: expected an integer in \[0, 60\]"),
    ("legendre T zero", lambda: ek.Basis.legendre(2, T=0), InvalidInputError, "T"),
    ("pieces zero", lambda: ek.Basis.piecewise_constant(0, T=1.0), InvalidInputError,
     r"pieces: expected an integer in \[1, 2001\]"),
    ("pieces huge", lambda: ek.Basis.piecewise_constant(10**12, T=1.0), InvalidInputError,
     "pieces"),
    ("pieces str", lambda: ek.Basis.piecewise_constant("3", T=1.0), InvalidTypeError,
     "pieces"),
    ("functions T symbolic", lambda: ek.Basis.from_functions([1], t=t, T=sp.Symbol("b")),
     InvalidTypeError, "T: expected a real number"),
    ("functions t not a symbol", lambda: ek.Basis.from_functions([1], t="t", T=1.0),
     InvalidTypeError, "t: expected a SymPy symbol"),
    ("functions not a sequence", lambda: ek.Basis.from_functions(3, t=t, T=1.0),
     InvalidTypeError, "functions: expected a sequence"),
    ("functions a string", lambda: ek.Basis.from_functions("sin(t)", t=t, T=1.0),
     InvalidTypeError, "functions: expected a sequence"),
    ("functions empty", lambda: ek.Basis.from_functions([], t=t, T=1.0), InvalidInputError,
     "functions: expected at least one basis function"),
    ("functions other symbol", lambda: ek.Basis.from_functions([a * t], t=t, T=1.0),
     ModelError, r"functions\[0\]: depends on \['a'\]"),
    ("functions code text", lambda: ek.Basis.from_functions(["__import__('os')"], t=t, T=1.0),
     ModelError, r"functions\[0\].*not allowed"),
    ("functions infinite", lambda: ek.Basis.from_functions([sp.zoo], t=t, T=1.0), ModelError,
     "not a finite real function"),
    ("functions pole on interval", lambda: ek.Basis.from_functions([1 / t], t=t, T=1.0),
     ModelError, r"not finite everywhere on \[0, 1\]"),
    ("functions complex", lambda: ek.Basis.from_functions([sp.I * t], t=t, T=1.0), ModelError,
     "not a finite real function"),
    ("functions object", lambda: ek.Basis.from_functions([object()], t=t, T=1.0), ModelError,
     "expected a SymPy expression"),
    ("values side", lambda: B.values([0.1], side="middle"), ChoiceError,
     "side: expected one of 'right', 'left'"),
    ("values t str", lambda: B.values("a"), InvalidTypeError, "t: expected real times"),
    ("values t nan", lambda: B.values([NAN]), NonFiniteError, "t: expected finite times"),
    ("gram m zero", lambda: B.gram(0), InvalidInputError, "m: expected an integer in"),
    ("gram R raises", lambda: B.gram(1, lambda s: 1 / 0), InvalidInputError,
     "R: expected a callable R.*raised ZeroDivisionError"),
    ("controls lam length", lambda: B.controls([1.0], [0.0], 2), ShapeError, "lam: expected"),
    # --- Model
    ("model q a string", lambda: _model(q="q1"), ModelError, "q: expected SymPy symbols"),
    ("model x repeated", lambda: _model(x=[a, a]), ModelError, "x: symbols must be distinct"),
    ("model symbol twice", lambda: ek.Model(q=[a], u=[u1], x=[a], G=[[1]], k=[a]), ModelError,
     "appears in more than one"),
    ("model name empty", lambda: _model(name=""), ModelError, "name: expected a non-empty"),
    ("model name int", lambda: _model(name=3), ModelError, "name"),
    ("model params not a mapping", lambda: _model(params=3), ModelError,
     "params: expected a mapping"),
    ("model param nan", lambda: _model(k=[a * L], params={"L": NAN}), ModelError,
     r"params\[L\]: expected a finite number"),
    ("model param str", lambda: _model(k=[a * L], params={"L": "1"}), ModelError,
     r"params\[L\]: expected a real number"),
    ("model param is a joint", lambda: _model(params={"a": 1.0}), ModelError,
     "already a posture, control or joint"),
    ("model param undeclared", lambda: _model(k=[a * L]), ModelError,
     r"k: uses undeclared symbols \['L'\]"),
    ("model G undeclared", lambda: ek.Model(q=[q1], u=[u1], x=[], G=[[a]], k=[q1]), ModelError,
     r"G: uses undeclared symbols \['a'\]"),
    ("model G shape", lambda: ek.Model(q=[q1], u=[u1], x=[], G=[[1, 2]], k=[q1]), ModelError,
     r"G: expected shape \(1, 1\), got \(1, 2\)"),
    ("model k empty", lambda: _model(k=[]), ModelError, r"k: expected shape \(r, 1\)"),
    ("model k 2 columns", lambda: _model(k=sp.ones(2, 2) * a), ModelError,
     r"k: expected shape \(r, 1\)"),
    ("model k complex", lambda: _model(k=[sp.I * a]), ModelError, "is complex"),
    ("model k infinite", lambda: _model(k=[sp.zoo * a]), ModelError,
     "k: contains infinity or NaN"),
    ("model k undefined function", lambda: _model(k=[sp.Function("f")(a)]), ModelError,
     r"undefined functions \['f'\]"),
    ("model k unevaluated derivative", lambda: _model(k=[sp.Derivative(sp.sin(a), a)]),
     ModelError, "unevaluated derivative"),
    ("model k code text", lambda: _model(k=["__import__('os').system('true')"]), ModelError,
     "attribute access not allowed"),
    ("model k undeclared text", lambda: _model(k=["a*b"]), ModelError, "undeclared name 'b'"),
    ("model k object", lambda: _model(k=[object()]), ModelError, "expected SymPy expressions"),
    ("model nothing", lambda: ek.Model(q=[], u=[], x=[], G=None, k=[1]), ModelError,
     "needs a platform posture or arm joints"),
    ("model platform without u", lambda: ek.Model(q=[q1], u=[], x=[], G=None, k=[q1]),
     ModelError, "needs at least one control"),
    ("model arm with u", lambda: ek.Model(q=[], u=[u1], x=[a], G=None, k=[a]), ModelError,
     "has no controls"),
    ("with_params unknown", lambda: CF.with_params(L=1.0), ModelError,
     "'L' is not a parameter"),
    ("with_params nan", lambda: ARM.with_params(l1=NAN), ModelError, "finite"),
    # --- catalogue
    ("planar arm empty", lambda: planar_arm([]), InvalidInputError, "lengths"),
    ("planar arm negative", lambda: planar_arm([1, -1]), InvalidInputError,
     "lengths: expected at least one positive"),
    ("planar arm str", lambda: planar_arm("abc"), InvalidInputError, "lengths"),
    ("planar arm number", lambda: planar_arm(5), InvalidInputError, "lengths"),
    ("planar arm too many", lambda: planar_arm([1.0] * 51), InvalidInputError,
     "at most 50 links"),
    ("chained n=1", lambda: chained_form(1), InvalidInputError, r"n: expected an integer in"),
    ("chained n huge", lambda: chained_form(10**6), InvalidInputError, r"\[2, 50\]"),
    ("car wheelbase zero", lambda: kinematic_car(0), InvalidInputError, "wheelbase"),
    ("unicycle-2r l1 str", lambda: unicycle_2r(l1="a"), InvalidTypeError, "l1"),
    ("unicycle-3r h negative", lambda: unicycle_3r(h=-1), InvalidInputError, "h"),
    ("catalogue unknown", lambda: get("foo"), ChoiceError, "model: expected one of"),
    # --- Problem
    ("problem model str", lambda: ek.Problem("x", B), InvalidTypeError,
     "model: expected an endoik.Model"),
    ("problem basis for arm", lambda: ek.Problem(ARM, B), InvalidInputError,
     "basis: expected None for a stationary arm"),
    ("problem no basis", lambda: ek.Problem(CF), InvalidTypeError,
     "basis: expected an endoik.Basis"),
    ("problem steps zero", lambda: ek.Problem(CF, B, steps=0), InvalidInputError,
     "steps: expected an integer in"),
    ("problem steps float", lambda: ek.Problem(CF, B, steps=2.0), InvalidTypeError, "steps"),
    ("problem steps huge", lambda: ek.Problem(CF, B, steps=10**9), InvalidInputError, "steps"),
    ("problem q0 length", lambda: ek.Problem(CF, B, q0=[0, 0]), ShapeError,
     "q0: expected length 3, not 2"),
    ("problem q0 nan", lambda: ek.Problem(CF, B, q0=[0, 0, NAN]), NonFiniteError, "q0"),
    ("problem q0 str", lambda: ek.Problem(CF, B, q0="abc"), InvalidTypeError, "q0"),
    ("problem q0 2-D", lambda: ek.Problem(CF, B, q0=np.zeros((3, 1))), ShapeError, "q0"),
    ("problem metric", lambda: ek.Problem(CF, B, metric="l2"), ChoiceError,
     "metric: expected one of 'coefficients', 'L2'"),
    ("problem metric list", lambda: ek.Problem(CF, B, metric=[]), ChoiceError, "metric"),
    ("problem R negative", lambda: ek.Problem(CF, B, metric="L2", R=-1.0), InvalidInputError,
     "R: expected a positive definite"),
    ("problem R shape", lambda: ek.Problem(CF, B, metric="L2", R=np.eye(3)), ShapeError,
     r"R: expected shape \(2, 2\)"),
    ("problem R asymmetric", lambda: ek.Problem(CF, B, metric="L2", R=[[1, 1], [0, 1]]),
     InvalidInputError, "R: expected a symmetric"),
    ("problem R(t) shape", lambda: ek.Problem(CF, B, metric="L2", R=lambda s: np.eye(3)),
     ShapeError, r"R\(t\)"),
    ("problem R str", lambda: ek.Problem(CF, B, metric="L2", R="a"), InvalidTypeError, "R"),
    ("problem W singular", lambda: ek.Problem(ARM, metric="L2", W=np.zeros((3, 3))),
     InvalidInputError, "W: expected a positive definite"),
    ("problem W nan", lambda: ek.Problem(ARM, metric="L2", W=NAN), NonFiniteError, "W"),
    ("problem R without L2", lambda: ek.Problem(CF, B, R=np.eye(2)), InvalidInputError,
     "metric: expected 'L2' when R or W is given"),
    ("kinematics c length", lambda: P.kinematics([1.0]), ShapeError, "c: expected length 4"),
    ("kinematics c nan", lambda: P.kinematics([NAN] * 4), NonFiniteError, "c"),
    ("trajectory c str", lambda: P.trajectory("a"), InvalidTypeError, "c"),
    ("controls t str", lambda: P.controls([0.1] * 4, "a"), InvalidTypeError, "t"),
    ("controls t nan", lambda: P.controls([0.1] * 4, [NAN]), NonFiniteError, "t"),
    ("error target length", lambda: P.error([0.1] * 4, [1.0]), ShapeError, "target"),
    ("inner c2 length", lambda: P.inner([0.1] * 4, [1.0]), ShapeError, "c2"),
    # --- solve
    ("solve problem", lambda: ek.solve(CF, Y), InvalidTypeError,
     "problem: expected an endoik.Problem"),
    ("solve target length", lambda: ek.solve(P, [1, 2]), ShapeError,
     "target: expected length 3"),
    ("solve target str", lambda: ek.solve(P, "abc"), InvalidTypeError, "target"),
    ("solve target None", lambda: ek.solve(P, None), InvalidTypeError, "target"),
    ("solve target nan", lambda: ek.solve(P, [1, NAN, 1]), NonFiniteError, "target"),
    ("solve target inf", lambda: ek.solve(P, [1, np.inf, 1]), NonFiniteError, "target"),
    ("solve c0 length", lambda: ek.solve(P, Y, [0.1] * 3), ShapeError, "c0: expected length 4"),
    ("solve c0 nan", lambda: ek.solve(P, Y, [NAN] * 4), NonFiniteError, "c0"),
    ("solve kappa negative", lambda: ek.solve(P, Y, kappa=-1), InvalidInputError,
     r"kappa: expected a number in \(0.0, inf\]"),
    ("solve kappa zero with sri", lambda: ek.solve(P, Y, kappa=0), InvalidInputError, "kappa"),
    ("solve kappa str", lambda: ek.solve(P, Y, kappa="0.5"), InvalidTypeError, "kappa"),
    ("solve kappa nan", lambda: ek.solve(P, Y, kappa=NAN), NonFiniteError, "kappa"),
    ("solve kappa with pinv", lambda: ek.solve(P, Y, kappa=0.5, inverse="pinv"),
     InvalidInputError, "kappa: expected 0 or None with inverse='pinv'"),
    ("solve kappa with transpose", lambda: ek.solve(P, Y, kappa=0.5, inverse="transpose"),
     InvalidInputError, "kappa: expected None with inverse='transpose'"),
    ("solve h zero", lambda: ek.solve(P, Y, h=0), InvalidInputError, "h: expected a number"),
    ("solve h negative", lambda: ek.solve(P, Y, h=-0.1), InvalidInputError, "h"),
    ("solve h inf", lambda: ek.solve(P, Y, h=np.inf), NonFiniteError, "h"),
    ("solve h above h_max", lambda: ek.solve(P, Y, h=2.0, step="adaptive"), InvalidInputError,
     "h: expected at most h_max"),
    ("solve tol zero", lambda: ek.solve(P, Y, tol=0), InvalidInputError, "tol"),
    ("solve tol negative", lambda: ek.solve(P, Y, tol=-1e-6), InvalidInputError, "tol"),
    ("solve max_iter negative", lambda: ek.solve(P, Y, max_iter=-1), InvalidInputError,
     "max_iter"),
    ("solve max_iter float", lambda: ek.solve(P, Y, max_iter=1.5), InvalidTypeError,
     "max_iter: expected an integer"),
    ("solve max_iter huge", lambda: ek.solve(P, Y, max_iter=10**9), InvalidInputError,
     r"max_iter: expected an integer in \[0, 10000000\]"),
    ("solve inverse unknown", lambda: ek.solve(P, Y, inverse="SRI"), ChoiceError,
     "inverse: expected one of 'pinv', 'sri', 'transpose'"),
    ("solve inverse number", lambda: ek.solve(P, Y, inverse=5), InvalidTypeError,
     "inverse: expected SRI"),
    ("solve inverse list", lambda: ek.solve(P, Y, inverse=[]), InvalidTypeError, "inverse"),
    ("solve kappa conflicts", lambda: ek.solve(P, Y, inverse=ek.SRI(0.3), kappa=0.5),
     InvalidInputError, "kappa: expected None: the inverse is already given"),
    ("solve h conflicts", lambda: ek.solve(P, Y, step=ek.FixedStep(0.2), h=0.1),
     InvalidInputError, "h: expected None: the step is already given"),
    ("solve grow with fixed step", lambda: ek.solve(P, Y, step="fixed", grow=3.0),
     InvalidInputError,
     "grow: expected None with a fixed step"),
    ("solve kappa bool", lambda: ek.solve(P, Y, kappa=True), InvalidTypeError,
     "kappa: expected a real number, not a bool"),
    ("solve step unknown", lambda: ek.solve(P, Y, step="adapt"), ChoiceError,
     "step: expected one of 'fixed', 'adaptive'"),
    ("solve grow below 1", lambda: ek.solve(P, Y, grow=0.5, step="adaptive"),
     InvalidInputError, "grow"),
    ("solve shrink 1", lambda: ek.solve(P, Y, shrink=1.0, step="adaptive"), InvalidInputError,
     "shrink"),
    ("solve h_min zero", lambda: ek.solve(P, Y, h_min=0.0, step="adaptive"),
     InvalidInputError, "h_min"),
    ("solve h_max zero", lambda: ek.solve(P, Y, h_max=0.0, step="adaptive"),
     InvalidInputError, "h_max"),
    ("solve h_min above h_max", lambda: ek.solve(P, Y, step=ek.AdaptiveStep(h0=0.1, h_min=2.0)),
     InvalidInputError, "h_min: expected at most h_max"),
    ("solve div_bound zero", lambda: ek.solve(P, Y, div_bound=0.0), InvalidInputError,
     "div_bound"),
    ("solve rcond above 1", lambda: ek.solve(P, Y, rcond=2.0), InvalidInputError, "rcond"),
    ("solve time_limit zero", lambda: ek.solve(P, Y, time_limit=0), InvalidInputError,
     "time_limit"),
    ("solve time_limit str", lambda: ek.solve(P, Y, time_limit="1"), InvalidTypeError,
     "time_limit"),
    # --- solve_flow
    ("flow problem", lambda: ek.solve_flow(None, Y), InvalidTypeError, "problem"),
    ("flow kappa zero", lambda: ek.solve_flow(P, Y, kappa=0), InvalidInputError, "kappa"),
    ("flow gamma zero", lambda: ek.solve_flow(P, Y, gamma=0), InvalidInputError, "gamma"),
    ("flow theta_max negative", lambda: ek.solve_flow(P, Y, theta_max=-1), InvalidInputError,
     "theta_max"),
    ("flow method", lambda: ek.solve_flow(P, Y, method="xx"), ChoiceError,
     "method: expected one of 'RK23'"),
    ("flow rtol negative", lambda: ek.solve_flow(P, Y, rtol=-1), InvalidInputError,
     r"rtol: expected a number in \[1e-13, 1.0\]"),
    ("flow rtol tiny", lambda: ek.solve_flow(P, Y, rtol=1e-20), InvalidInputError, "rtol"),
    ("flow atol str", lambda: ek.solve_flow(P, Y, atol="a"), InvalidTypeError, "atol"),
    ("flow target", lambda: ek.solve_flow(P, [1.0]), ShapeError, "target"),
    # --- solve_many
    ("many problem", lambda: ek.solve_many(None, [Y]), InvalidTypeError, "problem"),
    ("many targets str", lambda: ek.solve_many(P, "abc"), InvalidTypeError, "targets"),
    ("many targets ragged", lambda: ek.solve_many(P, [Y, [1]]), InvalidTypeError, "targets"),
    ("many targets 1-D", lambda: ek.solve_many(P, Y), ShapeError,
     r"targets: expected shape \(P, 3\) with P >= 1"),
    ("many targets empty", lambda: ek.solve_many(P, np.zeros((0, 3))), ShapeError, "targets"),
    ("many targets nan", lambda: ek.solve_many(P, [[1, NAN, 1]]), NonFiniteError, "targets"),
    ("many c0s str", lambda: ek.solve_many(P, [Y], "abc"), InvalidTypeError, "c0s"),
    ("many c0s nan", lambda: ek.solve_many(P, [Y], [NAN] * 4), NonFiniteError, "c0s"),
    ("many c0s shape", lambda: ek.solve_many(P, [Y, Y], np.zeros((3, 4))), ShapeError,
     r"c0s: expected shape \(2, 4\)"),
    ("many kappa", lambda: ek.solve_many(P, [Y], kappa=-1), InvalidInputError, "kappa"),
    ("many record too large", lambda: ek.solve_many(P, np.ones((100, 3)), max_iter=10**6,
                                                    record=True),
     InvalidInputError, "record: expected False"),
    # --- inverses
    ("sri kappa zero", lambda: inverses.sri(np.eye(2), 0), InvalidInputError, "kappa"),
    ("sri J str", lambda: inverses.sri("a", 0.5), InvalidInputError, "J: expected a 2-D"),
    ("sri J 1-D", lambda: inverses.sri(np.ones(3), 0.5), InvalidInputError, "J"),
    ("sri J nan", lambda: inverses.sri(np.full((2, 2), NAN), 0.5), NonFiniteError, "J"),
    ("sri Minv shape", lambda: inverses.sri(np.eye(2), 0.5, np.eye(3)), ShapeError, "Minv"),
    ("pinv singular", lambda: inverses.pseudo_inverse(np.zeros((2, 3))),
     inverses.SingularConfigurationError, "J: expected a regular configuration"),
    ("pinv rcond negative", lambda: inverses.pseudo_inverse(np.eye(2), rcond=-1),
     InvalidInputError, "rcond"),
    ("transpose J str", lambda: inverses.transpose("a"), InvalidInputError, "J"),
]

_q1r, _u1r = sp.symbols("q1 u1", real=True)
_t2 = sp.Symbol("t", real=True)
_Lpos = sp.Symbol("L", positive=True)
# Loose types and silent changes: values NumPy or SymPy would convert (losing something) are
# refused, the same way at every entry point (the checks live in endoik._validate).
LOOSE: list[tuple[str, Callable[[], object], type[Exception], str]] = [
    ("solve target strings", lambda: ek.solve(P, ["2", "3", "4"]), InvalidTypeError,
     "target: expected a sequence of real numbers, not text"),
    ("solve target numpy strings", lambda: ek.solve(P, np.array(["2", "3", "4"])),
     InvalidTypeError, "target: expected .*not text"),
    ("solve target complex", lambda: ek.solve(P, np.array([1 + 2j, 3, 4])), InvalidTypeError,
     "target: expected .*not complex numbers"),
    ("solve target masked", lambda: ek.solve(P, np.ma.masked_array([1.0, 2, 3], [0, 1, 0])),
     InvalidTypeError, "target: expected .*not a masked array"),
    ("solve target bools", lambda: ek.solve(P, [True, False, True]), InvalidTypeError,
     "target: expected .*not booleans"),
    ("solve target bool mixed", lambda: ek.solve(P, [1.0, True, 3.0]), InvalidTypeError,
     "target: expected .*not booleans"),
    ("solve target objects", lambda: ek.solve(P, np.array([1.0, None, 3.0], dtype=object)),
     InvalidTypeError, "target: expected .*got an entry None"),
    ("solve c0 strings", lambda: ek.solve(P, Y, ["0.1"] * 4), InvalidTypeError,
     "c0: expected .*not text"),
    ("solve c0 complex", lambda: ek.solve(P, Y, np.full(4, 0.1 + 0j)), InvalidTypeError,
     "c0: expected .*not complex"),
    ("solve kappa bool with pinv", lambda: ek.solve(P, Y, kappa=False, inverse="pinv"),
     InvalidTypeError, "kappa: expected a real number, not a bool"),
    ("solve kappa complex", lambda: ek.solve(P, Y, kappa=0.5 + 0j), InvalidTypeError, "kappa"),
    ("solve h numpy bool", lambda: ek.solve(P, Y, h=np.True_), InvalidTypeError, "h"),
    ("solve tol huge int", lambda: ek.solve(P, Y, tol=10**400), NonFiniteError, "tol"),
    ("many targets strings", lambda: ek.solve_many(P, [["1", "2", "3"]]), InvalidTypeError,
     "targets: expected .*not text"),
    ("many targets complex", lambda: ek.solve_many(P, np.ones((2, 3)) * 1j), InvalidTypeError,
     "targets: expected .*not complex"),
    ("many targets masked", lambda: ek.solve_many(P, np.ma.masked_array(np.ones((1, 3)))),
     InvalidTypeError, "targets: expected .*masked"),
    ("many c0s bools", lambda: ek.solve_many(P, [Y], [[True] * 4]), InvalidTypeError,
     "c0s: expected .*not booleans"),
    ("kinematics c strings", lambda: P.kinematics(["1"] * 4), InvalidTypeError, "c: expected"),
    ("controls t complex", lambda: P.controls([0.1] * 4, [1j]), InvalidTypeError, "t"),
    ("problem q0 bools", lambda: ek.Problem(CF, B, q0=[True, False, True]), InvalidTypeError,
     "q0"),
    ("problem W bool", lambda: ek.Problem(ARM, metric="L2", W=True), InvalidTypeError, "W"),
    ("problem huge tables", lambda: ek.Problem(CF, ek.Basis.piecewise_constant(2001, T=1.0),
                                               steps=10_000_000),
     InvalidInputError, "steps and basis: expected a size that fits in memory"),
    ("problem L2 degenerate basis",
     lambda: ek.Problem(CF, ek.Basis.from_functions([1, 1], t=t, T=1.0), metric="L2"),
     InvalidInputError, "basis: expected linearly independent functions"),
    ("problem L2 near-duplicate basis",
     lambda: ek.Problem(CF, ek.Basis.from_functions([1, sp.sin(t), sp.sin(t) + 1e-8 * t],
                                                    t=t, T=2.0), metric="L2"),
     InvalidInputError, r"basis: expected linearly independent .*condition number"),
    ("model param named like a posture symbol, text",
     lambda: ek.Model(q=[_q1r], u=[_u1r], x=[], G=[["1"]], k=["q1"], params={"q1": 1.0}),
     ModelError, "q1 is already a posture, control or joint symbol"),
    ("model param named like a joint, text",
     lambda: _model(k=["a"], params={"a": 2.0}), ModelError, "already a posture"),
    ("model positive param negative",
     lambda: ek.Model(q=[], u=[], x=[a], G=None, k=[_Lpos * a], params={_Lpos: -1.0}),
     ModelError, "declared positive"),
    ("with_params contradicts the factory", lambda: unicycle_2r().with_params(l1=-1),
     ModelError, r"params\[l1\]: expected a positive number"),
    ("with_params zero length", lambda: ARM.with_params(l2=0.0), ModelError,
     "expected a positive number"),
    ("catalogue name a list", lambda: get(["x"]), ChoiceError, "model: expected one of"),
    ("catalogue name None", lambda: get(None), ChoiceError, "model: expected one of"),
    ("functions a matrix", lambda: ek.Basis.from_functions([sp.Matrix([1, t])], t=t, T=1.0),
     ModelError, r"functions\[0\]: expected a scalar SymPy expression"),
    ("model k unicode folding", lambda: _model(k=["\uff53\uff49\uff4e(a)"]), ModelError,
     "U\\+FF53"),
    ("model k exponent tower", lambda: _model(k=["a + sin(exp(exp(100)))"]), ModelError,
     "a number too large"),
    ("basis text exponent tower", lambda: ek.Basis.from_functions(["exp(exp(exp(100)))*t"],
                                                                  t=_t2, T=1.0),
     ModelError, "a number too large"),
]
CASES += LOOSE


@pytest.mark.parametrize(("label", "call", "exc", "match"), CASES, ids=[c[0] for c in CASES])
def test_refused(label: str, call: Callable[[], object], exc: type[Exception],
                 match: str) -> None:
    with pytest.raises(exc, match=match) as info:
        call()
    assert isinstance(info.value, EndoikError)
    assert isinstance(info.value, ValueError)  # every refusal is also a ValueError


def test_labels_are_distinct() -> None:
    assert len({c[0] for c in CASES}) == len(CASES)


def test_refusals_are_quick() -> None:
    """The size refusals come before any large allocation or symbolic work."""
    for label, call, exc, _match in LOOSE:
        if "huge" in label or "tower" in label:
            with bounded_work(30, label), pytest.raises(exc):
                call()


def test_model_of_sympy_objects_too_large_is_refused_before_code_generation() -> None:
    from endoik.expressions import MAX_TREE_DEPTH
    from endoik.kernels.codegen import load_kernels

    deep = a
    for _ in range(MAX_TREE_DEPTH + 5):
        deep = sp.sin(deep)
    for k, match in (([a + sp.sin(sp.exp(sp.exp(100)))], "number too large"),
                     ([deep], "nested deeper than"),
                     ([a] * 65, "r \\(task coordinates, k\\) = 65; at most 64")):
        model = _model(k=k)
        with pytest.raises(ModelError, match=match):
            load_kernels(model)


def test_type_errors_are_type_errors() -> None:
    with pytest.raises(TypeError, match="order"):
        ek.Basis.fourier("2", T=1.0)
    with pytest.raises(TypeError, match="problem"):
        ek.solve("not a problem", Y)


def test_message_carries_parameter_value_and_expectation() -> None:
    with pytest.raises(InvalidInputError) as info:
        ek.solve(P, Y, h=-0.5)
    err = info.value
    assert (err.parameter, err.value) == ("h", -0.5)
    assert "(0.0, inf]" in err.expected
    assert str(err) == "h: expected a number in (0.0, inf], got -0.5"


def test_choice_error_lists_the_choices() -> None:
    with pytest.raises(ChoiceError) as info:
        ek.solve(P, Y, inverse="svd")
    assert info.value.choices == ("pinv", "sri", "transpose")


@pytest.mark.parametrize("call", [
    lambda: ek.solve(P, Y, foo=1),
    lambda: ek.solve_flow(P, Y, max_iter=3),
    lambda: ek.solve_many(P, [Y], time_limit=1.0),
    lambda: ek.Problem(CF, B, horizon=1.0),
    lambda: ek.Basis.fourier(2, T=1.0, t=t),
    lambda: get("unicycle", wheelbase=2.0),
])
def test_unknown_keywords_are_refused(call: Callable[[], object]) -> None:
    with pytest.raises(TypeError, match="unexpected keyword argument"):
        call()


def test_text_in_a_model_never_runs(tmp_path: Path) -> None:
    sentinel = tmp_path / "ran"
    text = f"__import__('pathlib').Path({str(sentinel)!r}).touch()"
    for make in (lambda: _model(k=[text]),
                 lambda: ek.Basis.from_functions([text], t=t, T=1.0),
                 lambda: ek.Model(q=[q1], u=[u1], x=[], G=[[text]], k=[q1])):
        with pytest.raises(ModelError, match="not allowed"):
            make()
    assert not sentinel.exists()


def test_model_text_is_parsed_with_the_model_symbols() -> None:
    m = _model(k=["L*cos(a)", "sin(a)"], params={"L": 2.0})
    assert m.r == 2
    (L_sym,) = m.params
    assert str(L_sym) == "L" and m.k[0] == L_sym * sp.cos(a)
    b = ek.Basis.from_functions(["1", "sin(t)"], t=t, T=2.0)
    assert b.size == 2
