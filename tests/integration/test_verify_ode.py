"""The error-controlled integration behind ``converged``: the compiled DOP853 pair against
SciPy's, and no ``converged`` whose motion (SciPy's DOP853 at 1e-12 on the model's SymPy
equations, :mod:`motion`) misses the target by more than tol, where the RK4 grid aliases the
controls or cannot follow them.

The basis-resolution test of :mod:`endoik.problem.resolution` already catches the aliasing
cases; here it is switched off (``unresolved``) so that the integration alone must catch them,
and the old verdict (integration off as well) is shown to be wrong first.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from conftest import PAPER_LAMBDA0, PAPER_TARGETS
from motion import motion

import endoik as ek
import endoik.problem.resolution as resolution
import endoik.solver.verify as verify
from endoik.kernels.verify_ode import integrate
from endoik.models import chained_form, get

t = sp.Symbol("t")


def _true_error(res: ek.SolveResult) -> float:
    mo = motion(res.problem, res.c)
    assert mo.exists, mo.reason
    return float(np.linalg.norm(mo.y - res.target))


@pytest.fixture
def unresolved(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every grid taken as resolving its basis (the Simpson-defect test off)."""
    monkeypatch.setattr(resolution, "resolving_steps", lambda problem, limit: problem.steps)


def _without_integration(monkeypatch: pytest.MonkeyPatch) -> None:
    """The verification as it was: the error-controlled integration always agrees."""
    monkeypatch.setattr(verify, "integrated", lambda problem, C, Y, tol, grid=None: (
        np.zeros(len(C)), np.zeros(len(C)), np.zeros((len(C), problem.dim))))


# --- the compiled pair against SciPy's DOP853 ----------------------------------------------
@pytest.mark.parametrize(("name", "basis"), [
    ("unicycle-2r", ek.Basis.fourier(2, T=1.0)),
    ("unicycle-2r", ek.Basis.piecewise_constant(5, T=1.0)),
    ("kinematic-car", ek.Basis.legendre(3, T=1.0)),
    ("chained", ek.Basis.at_rest(3, T=2.0, smooth=True)),
    ("unicycle", ek.Basis.at_rest(2, T=1.5)),
    ("unicycle", ek.Basis.from_functions(
        [1, sp.Abs(t - 0.4), sp.Piecewise((t, t < 0.5), (1 - t, True)), sp.tanh(50 * (t - 0.6))],
        t=t, T=1.0)),
])
def test_the_compiled_pair_agrees_with_scipy(name: str, basis: ek.Basis) -> None:
    """q(T) and y of three configurations within 1e-10 of SciPy's DOP853 at 1e-12; at a loose
    tolerance the carried bound covers the error it reports."""
    model = chained_form() if name == "chained" else get(name)
    pr = ek.Problem(model, basis, steps=40)
    C = np.random.default_rng(3).normal(scale=0.6, size=(3, pr.s))
    tight, loose = integrate(pr, C, 1e-13), integrate(pr, C, 1e-6)
    assert np.all(tight.code == 0) and np.all(loose.code == 0)
    for i in range(3):
        mo = motion(pr, C[i])
        assert mo.exists
        np.testing.assert_allclose(tight.q[i], mo.q, rtol=0, atol=1e-10)
        np.testing.assert_allclose(tight.y[i], mo.y, rtol=0, atol=1e-10)
        assert np.max(np.abs(loose.q[i] - mo.q)) <= loose.bound[i] + 1e-14
        assert loose.bound[i] < 1e-4
        assert tight.bound[i] < 1e-10
    # dk/dq at q(T) by central differences of k
    from motion import functions

    fns = functions(model)
    x = pr.split(C[0])[1]
    q = tight.q[0]
    fd = np.column_stack([(fns.output(q + d, x) - fns.output(q - d, x)) / 2e-6
                          for d in 1e-6 * np.eye(pr.n)])
    np.testing.assert_allclose(tight.dkdq[0], fd, atol=1e-6)


def test_one_integrator_serves_every_model() -> None:
    """Two models of other sizes share the one compiled integrator, which keeps a single
    signature (the models' functions reach it as first-class functions, not as types it is
    specialised on), while each model has its own part; both integrations agree with SciPy."""
    from endoik.kernels.verify_ode import integrator, verify_module

    a = ek.Problem(get("unicycle-2r"), ek.Basis.fourier(1, T=1.0), steps=20)
    b = ek.Problem(get("kinematic-car"), ek.Basis.legendre(2, T=1.0), steps=20)
    for pr in (a, b):
        C = np.random.default_rng(5).normal(scale=0.4, size=(1, pr.s))
        out = integrate(pr, C, 1e-12)
        np.testing.assert_allclose(out.y[0], motion(pr, C[0]).y, rtol=0, atol=1e-9)
    assert verify_module(a) is not verify_module(b)
    assert len(integrator().dopri_motion.signatures) == 1


def test_the_part_passed_by_address_integrates_as_the_dispatchers(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The model's three functions reach the integrator by their compiled addresses
    (``entries``): the same motions, bit for bit, as with the dispatchers passed, which is how
    Numba passes them otherwise; a part whose functions are not compiled once is passed as
    it is."""
    import endoik.kernels.verify_ode as vo

    pr = ek.Problem(get("unicycle-2r"), ek.Basis.fourier(2, T=1.0), steps=20)
    C = np.random.default_rng(9).normal(scale=0.5, size=(3, pr.s))
    part = vo.verify_module(pr)
    found = vo.entries(part)
    assert [type(f).__name__ for f in found] == ["_Entry"] * 3
    assert vo.entries(part) is found  # looked up once per part
    by_address = integrate(pr, C, 1e-10)
    monkeypatch.setattr(vo, "entries", lambda part: (part.dopri_stage, part.dopri_output,
                                                     part.dopri_basis))
    by_dispatcher = integrate(pr, C, 1e-10)
    for name in ("q", "y", "dkdq", "phi", "carried", "steps", "code"):
        assert np.array_equal(getattr(by_address, name), getattr(by_dispatcher, name),
                              equal_nan=True), name
    monkeypatch.undo()

    class Uncompiled:
        dopri_stage = dopri_output = dopri_basis = staticmethod(lambda *a: None)
        __name__ = "uncompiled"

    assert vo.entries(Uncompiled()) == (Uncompiled.dopri_stage,) * 3  # type: ignore[arg-type]


def test_the_integrator_holds_scipys_tableau_exactly() -> None:
    """The coefficients written into the integrator's text (so that a warm process needs no
    SciPy) are SciPy's DOP853 coefficients bit for bit."""
    from scipy.integrate._ivp import dop853_coefficients as d

    from endoik.kernels.verify_ode import integrator

    module = integrator()
    s = d.N_STAGES
    for name, ref in (("TABLEAU_A", d.A[:s, :s]), ("TABLEAU_B", d.B), ("TABLEAU_C", d.C[:s]),
                      ("TABLEAU_E5", d.E5)):
        np.testing.assert_array_equal(getattr(module, name), ref)


def test_a_motion_through_a_pole_has_no_bound() -> None:
    """``q' = u / q`` from q(0) = 1 with u = -3 ceases to exist at t = 1/6: no finite bound."""
    q1, u1 = sp.symbols("q1 u1")
    pr = ek.Problem(ek.Model(q=[q1], u=[u1], x=[], G=[[1 / q1]], k=[q1]),
                    ek.Basis.fourier(0, T=1.0), q0=[1.0])
    out = integrate(pr, np.array([[-3.0]]), 1e-8)
    assert out.code[0] != 0 and out.bound[0] == np.inf
    _err, margin, _e = verify.integrated(pr, np.array([[-3.0]]), np.array([[0.0]]), 1e-6)
    assert margin[0] == np.inf


# --- aliasing: the old verdict was wrong, the new one is not --------------------------------
ALIASED = [
    pytest.param(chained_form, [1, sp.cos(64 * sp.pi * t)], 8, (0.5, 0.3, 0.075), id="64pi-8"),
    pytest.param(lambda: get("unicycle"), [1, sp.cos(80 * sp.pi * t)], 10, (1.0, 0.0, 0.0),
                 id="80pi-10"),
]


@pytest.mark.parametrize(("model", "functions", "steps", "target"), ALIASED)
def test_an_aliased_grid_was_reported_converged(unresolved: None, model, functions, steps,
                                                target, monkeypatch: pytest.MonkeyPatch) -> None:
    """Without the integration (and without the resolution test) the RK4 figure alone says
    ``converged`` for a motion that misses by far more than tol."""
    _without_integration(monkeypatch)
    pr = ek.Problem(model(), ek.Basis.from_functions(functions, t=t, T=1.0), steps=steps)
    res = ek.solve(pr, target)
    assert res.converged and res.problem.steps == steps
    assert _true_error(res) > 0.1


@pytest.mark.parametrize(("model", "functions", "steps", "target"), ALIASED)
def test_the_integration_alone_catches_an_aliased_grid(unresolved: None, model, functions,
                                                       steps, target) -> None:
    """The integration disagrees with the grid; the iteration goes on on a finer grid, and
    whatever it ends with, ``converged`` holds in the true motion. solve_many agrees."""
    pr = ek.Problem(model(), ek.Basis.from_functions(functions, t=t, T=1.0), steps=steps)
    res = ek.solve(pr, target)
    assert res.problem.steps > steps, res.message
    assert (not res.converged) or _true_error(res) <= 1e-6
    many = ek.solve_many(pr, np.array([target]))
    assert many.status[0] == res.status
    np.testing.assert_array_equal(many.c[0], res.c)


def test_the_unicycle_at_80pi_converges_on_the_finer_grid(unresolved: None) -> None:
    pr = ek.Problem(get("unicycle"), ek.Basis.from_functions([1, sp.cos(80 * sp.pi * t)], t=t,
                                                            T=1.0), steps=10)
    res = ek.solve(pr, (1.0, 0.0, 0.0))
    assert res.converged, res.message
    assert _true_error(res) <= 1e-6


# --- controls the grid cannot follow --------------------------------------------------------
@pytest.mark.parametrize("f", [sp.tanh(1000 * (t - 0.37)), t ** sp.Rational(1, 3), sp.sqrt(t),
                               sp.Abs(t - 0.37)], ids=["tanh", "cbrt", "sqrt", "kink"])
@pytest.mark.parametrize("tol", [1e-4, 1e-8])
def test_no_converged_misses_with_controls_the_grid_cannot_follow(unresolved: None, f, tol):
    pr = ek.Problem(get("unicycle"), ek.Basis.from_functions([1, t, f], t=t, T=1.0), steps=20)
    for target in [(0.5, 0.3, 0.2), (0.2, -0.4, 0.6)]:
        res = ek.solve(pr, target, tol=tol)
        assert (not res.converged) or _true_error(res) <= tol, res.message


# --- a grid that is fine: the verdict is the one before -------------------------------------
@pytest.mark.parametrize("k", [0, 2])
def test_a_fine_grid_keeps_its_verdict(chained: ek.Problem, k: int,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """The paper's problems: the same status, c bit for bit and refinements as without the
    integration, and the integration's figure within tol."""
    new = ek.solve(chained, PAPER_TARGETS[k], PAPER_LAMBDA0, kappa=0.5, h=0.1)
    err, margin, _e = verify.integrated(chained, new.c[None, :], new.target[None, :], 1e-6)
    assert err[0] + margin[0] <= 1e-6 and margin[0] < 1e-7
    _without_integration(monkeypatch)
    old = ek.solve(chained, PAPER_TARGETS[k], PAPER_LAMBDA0, kappa=0.5, h=0.1)
    assert new.status == old.status == "converged"
    np.testing.assert_array_equal(new.c, old.c)
    assert new.refinements == old.refinements and new.iterations == old.iterations


# --- basis functions that jump are refused ---------------------------------------------------
@pytest.mark.parametrize("jump", ["frac(2*t + 0.3)", "Mod(t, 0.5)", "atan2(t - 0.5, -1)",
                                  "Piecewise((t, t < 0.5), (t + 1, True))",
                                  "Max(t, 0.5) + Heaviside(t - 0.7)", "sign(sin(7*t))"])
def test_more_forms_of_a_jump_are_refused(jump: str) -> None:
    with pytest.raises(ek.errors.ModelError, match=r"functions\[1\].*(jumps|not continuous)"):
        ek.Basis.from_functions([1, sp.sympify(jump, locals={"t": t})], t=t, T=1.0)


@pytest.mark.parametrize(("form", "match"), [
    ("DiracDelta(t - 0.5)", "distribution"), ("arg(t - 0.5)", "cannot be compiled"),
    ("im(log(t - 0.5))", "cannot be compiled"), ("KroneckerDelta(0, floor(2*t))", "NumPy")])
def test_distributions_and_what_cannot_be_compiled_are_refused(form: str, match: str) -> None:
    with pytest.raises(ek.errors.ModelError, match=match):
        ek.Basis.from_functions([1, sp.sympify(form, locals={"t": t})], t=t, T=1.0)


def test_kinks_and_continuous_complex_parts_are_accepted() -> None:
    """Min, Max and the real and imaginary parts of a square root are continuous."""
    fs = [sp.Max(t - 0.5, 0), sp.Min(t, 1 - t), sp.re(sp.sqrt(t - 0.5)), sp.im(sp.sqrt(t - 0.5))]
    b = ek.Basis.from_functions(fs, t=t, T=1.0)
    np.testing.assert_allclose(b.values([0.25])[0], [0.0, 0.25, 0.0, 0.5], atol=1e-15)
