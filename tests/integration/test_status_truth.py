"""Every status true: ``stalled`` only at a local minimum of ||e||, one reach verdict for every
strategy (the examples of each false status, on the 3R arm the suite already compiles)."""

from __future__ import annotations

import numpy as np
import pytest

import endoik as ek


def _reach(c: np.ndarray) -> np.ndarray:
    x1, x12, x123 = np.cumsum(c)
    return np.array([np.cos(x1) + np.cos(x12) + np.cos(x123),
                     np.sin(x1) + np.sin(x12) + np.sin(x123)])


@pytest.mark.parametrize(("c0", "settings"), [
    ((0.0, 1e-9, 0.0), {"kappa": 0.5, "h": 0.1}),
    ((0.0, 1e-4, 0.0), {"kappa": 0.5, "h": 0.01}),
    ((0.0, 1e-9, 0.0), {"step": ek.AdaptiveStep(h0=0.01)}),
])
def test_a_saddle_of_the_stretched_arm_is_not_a_stall(arm3r, c0, settings):
    """The arm stretched along x toward (2, 0): ||J* e|| / (|J| ||e||) ~ 1e-5 there, yet the
    point is a saddle of ||e||^2 (folding any joint lowers ||e||): the solve converges, and
    the motion reaches the target (closed-form kinematics)."""
    res = ek.solve(arm3r, (2.0, 0.0), c0, max_iter=5000, **settings)
    assert res.converged, res.message
    np.testing.assert_allclose(_reach(res.c), [2.0, 0.0], atol=1e-6)


@pytest.mark.parametrize("inverse", ["sri", "pinv", "transpose"])
@pytest.mark.parametrize("step", ["fixed", "adaptive"])
def test_one_reach_verdict_for_every_strategy(arm3r, inverse, step):
    """(4, 0.5) lies at distance 4.03 (reach 3): every strategy ends ``stalled`` at the
    closest point, ||e|| = |y_d| - 3, with the arm pointing at the target."""
    yd = np.array([4.0, 0.5])
    res = ek.solve(arm3r, yd, (0.1, 0.2, 0.3), inverse=inverse, step=step)
    assert res.status == "stalled", res.message
    assert res.final_error == pytest.approx(np.linalg.norm(yd) - 3.0, abs=1e-6)
    assert "local minimum" in res.message and res.details["curvature"] > 0.0
    np.testing.assert_allclose(_reach(res.c), 3.0 * yd / np.linalg.norm(yd), atol=1e-3)


def test_batch_rows_equal_solve_after_the_stationarity_test(arm3r):
    """solve_many gives each row what solve gives it, the examination of a stop included."""
    targets = np.array([[2.0, 0.0], [4.0, 0.5], [1.0, 1.0]])
    c0s = np.array([[0.0, 1e-9, 0.0], [0.1, 0.2, 0.3], [0.3, 0.2, 0.1]])
    batch = ek.solve_many(arm3r, targets, c0s, kappa=0.5, h=0.1)
    for i in range(3):
        one = ek.solve(arm3r, targets[i], c0s[i], kappa=0.5, h=0.1)
        assert batch.status[i] == one.status
        np.testing.assert_array_equal(batch.c[i], one.c)
    assert list(batch.status) == ["converged", "stalled", "converged"]


# --- constraints: a local minimum on the boundary is not infeasibility ---------------------
@pytest.fixture(scope="module")
def limited():
    """The 3R arm with |x_i| <= 1.2 (its kernels are the arm's, already compiled)."""
    return ek.Problem(ek.models.planar_arm([1, 1, 1]), constraints=[ek.JointLimits(-1.2, 1.2)])


def test_a_minimum_on_the_limits_is_a_local_minimum_not_infeasible(arm3r, limited):
    """The target of x = (-0.376, -0.889, -0.295), inside the limits: from the default start
    the constrained iteration stops on x1 = -1.2, x3 = 1.2. That is a local minimum of ||e||
    (status ``local_minimum``, naming the binding limits and the closest point); restarts
    within the limits reach the target, with every joint within its limit."""
    x = np.array([-0.376, -0.889, -0.295])
    yd = _reach(x)
    res = ek.solve(limited, yd)
    assert res.status == "local_minimum", res.message
    assert "x1 >= -1.2" in res.message and "x3 <= 1.2" in res.message
    assert "closest point reached" in res.message
    again = ek.solve(limited, yd, restarts=5)
    assert again.converged, again.message
    assert np.all(np.abs(again.c) <= 1.2) and np.linalg.norm(_reach(again.c) - yd) <= 1e-6
    assert again.details["restarts"]["returned"] >= 1


@pytest.mark.parametrize(("yd", "c0"), [
    ((0.4786167496265905, 4.179375814150469),
     (-0.16171064668808444, 0.9822639927288541, -0.729287353734142)),
    ((-1.992823438027334, 3.523621804130757),
     (1.020378390300477, -1.1143146250430565, 0.5549593920511504)),
])
def test_an_unreachable_target_beside_a_limit_ends_at_its_local_minimum(limited, yd, c0):
    """Targets beyond the reach 3 (tools/status_campaign.py, seed 1): the pseudo-inverse with
    the adaptive step, its step shrinking below h_min next to x1 = 1.2 with the last two links
    almost stretched, ends ``local_minimum`` naming x1 <= 1.2 (it ended ``step_underflow``), at
    the point SciPy's bounded least squares on the closed form finds: x1 = 1.2, links 2-3
    stretched toward the target."""
    from scipy.optimize import least_squares

    res = ek.solve(limited, yd, c0, inverse="pinv", step="adaptive", tol=1e-6,
                   max_iter=20_000)
    assert res.status == "local_minimum", res.message
    assert res.binding == ("JointLimits: x1 <= 1.2",)
    assert "closest point reached" in res.message
    ls = least_squares(lambda x: _reach(x) - yd, np.clip(res.c, -1.2 + 1e-9, 1.2 - 1e-9),
                       bounds=(-1.2, 1.2), method="trf",
                       xtol=1e-15, ftol=1e-15, gtol=1e-15)
    np.testing.assert_allclose(res.c, ls.x, atol=1e-6)
    assert res.final_error == pytest.approx(float(np.linalg.norm(ls.fun)), abs=1e-9)
    assert np.all(np.abs(res.c) <= 1.2 + 1e-9)  # within ctol


def test_restart_starts_are_within_the_limits_and_deterministic(limited):
    starts = ek.restart_starts(limited, None, 50, seed=3)
    assert starts.shape == (50, 3) and np.all(np.abs(starts) <= 1.2)
    np.testing.assert_array_equal(starts, ek.restart_starts(limited, None, 50, seed=3))
    assert not np.array_equal(starts, ek.restart_starts(limited, None, 50, seed=4))
    with pytest.raises(ek.errors.InvalidInputError, match="restarts"):
        ek.solve(limited, (1.0, 1.0), restarts=-1)


def test_inactive_joint_limits_change_nothing(arm3r):
    """|x_i| <= 10 never binds: the same status, iterations and c as without it."""
    loose = ek.Problem(ek.models.planar_arm([1, 1, 1]), constraints=[ek.JointLimits(-10, 10)])
    for yd, c0 in (((2.0, 0.0), (0.0, 1e-9, 0.0)), ((1.0, 1.5), (0.3, 0.2, 0.1)),
                   ((5.0, 0.0), (0.3, 0.4, 0.5))):
        free = ek.solve(arm3r, yd, c0)
        held = ek.solve(loose, yd, c0)
        assert held.status == free.status and held.iterations == free.iterations
        np.testing.assert_array_equal(held.c, free.c)


def test_control_bounds_never_active_change_nothing(chained):
    """ControlBounds(+-1e6) on the paper's problems: the unconstrained solve, bit for bit."""
    from conftest import PAPER_LAMBDA0, PAPER_TARGETS

    wide = ek.Problem(chained.model, chained.basis, constraints=[ek.ControlBounds(-1e6, 1e6)])
    for target in PAPER_TARGETS:
        free = ek.solve(chained, target, PAPER_LAMBDA0)
        held = ek.solve(wide, target, PAPER_LAMBDA0)
        assert held.status == free.status == "converged"
        assert held.iterations == free.iterations
        np.testing.assert_array_equal(held.c, free.c)


@pytest.mark.parametrize(("inverse", "step"), [("sri", "fixed"), ("pinv", "fixed"),
                                               ("transpose", "adaptive")])
def test_a_stop_on_the_bounds_names_them_with_every_strategy(arm3r, inverse, step):
    """|x_i| <= 0.1 keeps the arm near (3, 0), far from (0, 2.5): every strategy ends
    ``local_minimum`` (a KKT point of ||e||^2 on the bounds, multipliers from NNLS) naming
    the limits, never ``stalled ... the constraints do not block the step``."""
    tight = ek.Problem(ek.models.planar_arm([1, 1, 1]), constraints=[ek.JointLimits(-0.1, 0.1)])
    res = ek.solve(tight, (0.0, 2.5), inverse=inverse, step=step)
    assert res.status == "local_minimum", res.message
    assert "x1 <= 0.1" in res.message and "closest point reached" in res.message


def test_div_bound_is_honoured_with_constraints(arm3r):
    loose = ek.Problem(ek.models.planar_arm([1, 1, 1]), constraints=[ek.JointLimits(-10, 10)])
    assert ek.solve(arm3r, (2.5, 0.0), (0.1, 0.2, 0.3), div_bound=1e-3).status == "diverged"
    res = ek.solve(loose, (2.5, 0.0), (0.1, 0.2, 0.3), div_bound=1e-3)
    assert res.status == "diverged" and res.iterations == 0
    # the constrained iteration itself (a bound near the motion, so not the plain path)
    tight = ek.Problem(ek.models.planar_arm([1, 1, 1]), constraints=[ek.JointLimits(-0.3, 0.3)])
    res = ek.solve(tight, (2.5, 0.0), (0.1, 0.2, 0.3), div_bound=1e-3)
    assert res.status == "diverged" and res.iterations == 0
    assert ek.solve(tight, (2.5, 0.0), (0.1, 0.2, 0.3)).status != "diverged"


def test_a_problem_is_immutable_and_refined_is_the_way(chained):
    """Assigning ``steps`` once left the basis tables at the old size (a trajectory of 401 rows,
    350 of them zeros); now it is refused, naming the attribute, and ``refined`` builds the
    grid with its tables."""
    with pytest.raises(ek.errors.ImmutableError, match="steps"):
        chained.steps = 400
    with pytest.raises(AttributeError, match="refined"):
        chained.q0 = np.ones(3)
    assert chained.steps == 200
    fine = chained.refined(400)
    assert fine.tab1.shape[0] == 400 and fine.steps == 400
    c = np.array([0.1, 0.2, 0.3, 0.4])
    traj = fine.trajectory(c)
    assert traj.q.shape[0] == 401 and np.all(np.abs(traj.q[1:]).sum(axis=1) > 0.0)
    np.testing.assert_allclose(traj.q[-1], chained.trajectory(c).q[-1], atol=1e-8)


# --- bases: jumps refused, content above the grid resolved before `converged` ----------------
@pytest.mark.parametrize("jump", ["Heaviside(t - 0.5)", "sign(t - 0.3)", "floor(3*t)",
                                  "ceiling(2*t + 0.5)", "Piecewise((0, t < 0.4), (1, True))"])
def test_a_function_with_a_jump_is_refused(jump):
    import sympy as sp

    t = sp.Symbol("t")
    with pytest.raises(ek.errors.ModelError, match=r"functions\[1\].*jumps at t ="):
        ek.Basis.from_functions([1, sp.sympify(jump, locals={"t": t})], t=t, T=1.0)


def test_continuous_pieces_and_kinks_are_accepted():
    import sympy as sp

    t = sp.Symbol("t")
    b = ek.Basis.from_functions([sp.Abs(t - 0.5), sp.Piecewise((t, t < 0.5), (1 - t, True)),
                                 sp.sign(t + 1)], t=t, T=1.0)
    np.testing.assert_allclose(b.values([0.25, 0.75]), [[0.25, 0.25, 1.0], [0.25, 0.25, 1.0]])


def test_a_basis_the_grid_aliases_is_resolved_before_converged():
    """{1, cos(64 pi t)} on 8 steps: cos(64 pi t) is 1 at every stage time of the 8- and the
    16-step grids, so the Richardson estimate sees nothing and the old verification reported
    ``converged`` for a motion that misses. The Simpson defect of the basis flags the grid;
    the motion is re-checked and iterated on a grid that resolves it, and the independent
    integration (DOP853 at 1e-12) confirms the error is within tol."""
    import sympy as sp
    from motion import motion

    from endoik.models import chained_form

    t = sp.Symbol("t")
    basis = ek.Basis.from_functions([1, sp.cos(64 * sp.pi * t)], t=t, T=1.0)
    pr = ek.Problem(chained_form(), basis, steps=8)
    target = np.array([0.5, 0.3, 0.075])
    res = ek.solve(pr, target)
    true_error = float(np.linalg.norm(np.asarray(motion(pr, res.c).y) - target))
    assert (not res.converged) or true_error <= 1e-6
    assert res.converged and res.problem.steps >= 512, res.message
    from endoik.problem.resolution import resolved, resolving_steps

    assert not resolved(basis, 8) and not resolved(basis, 64) and resolved(basis, 512)
    assert resolving_steps(pr, 1 << 20) == 512
    many = ek.solve_many(pr, target[None, :])
    assert many.status[0] == res.status
    np.testing.assert_array_equal(many.c[0], res.c)


# --- the documentation's snippets run ------------------------------------------------------
@pytest.mark.slow  # the page's TIAGo solves
def test_the_constraints_page_first_snippet_runs(capsys):
    """docs/constraints.md's first example defines what it uses and does what it says."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "constraints.md").read_text()
    m = re.search(r"<!-- constraints-python -->\s*```python\n(.*?)```", text, re.S)
    assert m, "no python block after <!-- constraints-python --> in docs/constraints.md"
    scope: dict = {}
    exec(compile(m.group(1), "constraints.md", "exec"), scope)
    res = scope["res"]
    assert res.converged and any("Obstacle" in b for b in res.binding)
    assert capsys.readouterr().out.startswith("converged (")


def test_model_limits_is_a_list_to_unpack():
    from types import SimpleNamespace

    from endoik.constraints import model_limits

    limits = model_limits(SimpleNamespace(limits={"a1": (-1.0, 1.0)}))  # as a URDF's model
    assert isinstance(limits, list) and len(limits) == 1
    assert isinstance(limits[0], ek.JointLimits) and limits[0].joints == ("a1",)


# --- certify: fields consistent, verdict worded by what backs it -----------------------------
def test_certificate_of_an_affine_map_has_an_infinite_radius_and_a_linear_rate():
    """For an affine K (omega = 0) the radius is infinite and the contraction is the linear
    iteration's rate ``max |1 - h mu / (kappa + mu)|`` < 1, not radius 0 with contraction 1."""
    from endoik.convergence.certify import _certificate, _Run
    from endoik.convergence.estimators import Estimate

    lam = Estimate("lambda_star", 2.0, np.zeros(2), None, 10, 0, 0, "minimum")
    om = Estimate("omega", 0.0, np.zeros(2), None, 10, 0, 0, "maximum")
    run = _Run(None, np.zeros(2), np.zeros(2), 0.1, 0.5, 1.0, 10, 0, 0)  # type: ignore[arg-type]
    cert = _certificate(run, 1.0, 0.5, lam, om, "likely", {}, "", [])
    assert cert.radius == np.inf and not cert.holds and cert.verdict == "likely"
    assert cert.contraction == pytest.approx(1.0 - 0.1 * 2.0 / 2.5, rel=1e-6)


def test_certify_reads_the_task_error_of_a_stationary_arm(arm3r):
    """The 3R arm inside its reach: e0 and D are those of the task error, and the verdict is
    not "holds" from samples alone (a sampled estimate is no bound for a non-quadratic K)."""
    from endoik import convergence as cv

    c0 = np.array([0.3, 0.6, 0.9])
    target = _reach(c0) + np.array([0.02, -0.01])
    cert = cv.certify(arm3r, target, c0, samples=10, refine=0)
    assert cert.e0 == pytest.approx(np.hypot(0.02, 0.01))
    assert cert.verdict in ("likely", "not shown") and not cert.holds
    assert cert.to_dict()["verdict"] == cert.verdict


def _unicycle_arcs(c: np.ndarray, pieces: int, T: float) -> tuple[np.ndarray, np.ndarray]:
    """The unicycle under piecewise-constant (v, w), arc by arc in closed form: the end
    posture and theta at every jump (theta is linear between them)."""
    v, w = c[:pieces], c[pieces:]
    tau = T / pieces
    px = py = th = 0.0
    thetas = [th]
    for vi, wi in zip(v, w, strict=True):
        if abs(wi) < 1e-12:
            px, py = px + vi * tau * np.cos(th), py + vi * tau * np.sin(th)
        else:
            px += vi / wi * (np.sin(th + wi * tau) - np.sin(th))
            py -= vi / wi * (np.cos(th + wi * tau) - np.cos(th))
        th += wi * tau
        thetas.append(th)
    return np.array([px, py, th]), np.array(thetas)


@pytest.mark.parametrize(("inverse", "step"), [
    (ek.PseudoInverse(), ek.FixedStep(h=0.5)), (ek.SRI(kappa=0.1), ek.AdaptiveStep(h0=1.0))])
def test_a_back_off_no_step_can_meet_is_not_infeasibility(inverse, step):
    """tools/reliability_campaign.py, seed 0, case 388: the unicycle on three pieces with
    theta(t) <= 0.001 while theta(0) = 0. On a piecewise basis the rows' between-sample
    back-off at t = 0 is as large as L dt / 2 (~1e-3) and no step changes that row, so the
    linearised rows needed a relaxation for 30 iterations and the solve ended ``infeasible``
    although ||e|| was 1.7e-10 and the constraint's bound along the motion held. It ends
    ``converged``; the arcs in closed form reach the target with theta within its bounds."""
    pr = ek.Problem(ek.models.get("unicycle"), ek.Basis.piecewise_constant(3, T=1.0), steps=78,
                    constraints=[ek.StateBounds("theta", -0.4361681594530988, 0.001)])
    yd = np.array([0.2554562819617133, -0.08903972599538569, -0.19759968467446787])
    res = ek.solve(pr, yd, tol=1e-4, max_iter=300, inverse=inverse, step=step)
    assert res.converged, res.message
    end, thetas = _unicycle_arcs(res.c, 3, 1.0)
    assert np.linalg.norm(end - yd) <= 1e-4
    assert thetas.max() <= 0.001 + 1e-9 and thetas.min() >= -0.4361681594530988 - 1e-9


def test_a_stall_least_squares_escapes_from_the_same_start_is_not_returned(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """tools/reliability_campaign.py, seed 0, case 431: the car on a constant control, SRI
    with kappa = 2 and the adaptive step, stopped at a local minimum of ||e|| (``stalled``)
    while least squares from the same start reaches the target. It ends ``converged``, and the
    motion integrated by SciPy's DOP853 (tests/motion.py) ends within tol of the target. The
    kernels are the campaign's own (it runs with ``ENDOIK_SPECIALISE=0``), which the campaign
    tests compile too."""
    from motion import motion

    monkeypatch.setenv("ENDOIK_SPECIALISE", "0")
    pr = ek.Problem(ek.models.get("kinematic-car", wheelbase=0.609),
                    ek.Basis.legendre(0, T=2.0), q0=[-0.1315, -0.0272, 0.1534, 0.4246],
                    steps=16)
    yd = np.array([-1.1321778480928268, 0.7148177740849947, -1.7612211181568465])
    res = ek.solve(pr, yd, [0.4667, -0.1638], inverse=ek.SRI(kappa=2.0),
                   step=ek.AdaptiveStep(h0=0.1), tol=1e-6, max_iter=500)
    assert res.converged, res.message
    mo = motion(pr, res.c)
    assert mo.exists and np.linalg.norm(mo.y - yd) <= 1e-6


def test_a_constrained_stall_slsqp_escapes_from_the_same_start_is_not_returned():
    """Case 489: the unicycle on three pieces with tight control bounds and theta >= -0.0217;
    SRI with kappa = 0.01 and h = 1 ended ``stalled`` where SciPy's SLSQP from the same start
    under the constraints reaches the target. It ends ``converged``: the arcs in closed form
    reach the target, the controls and theta within their bounds."""
    ub = (0.6327997175832762, 0.6717971193520339)
    pr = ek.Problem(ek.models.get("unicycle"), ek.Basis.piecewise_constant(3, T=1.0), steps=12,
                    constraints=[ek.ControlBounds((-ub[0], -ub[1]), ub),
                                 ek.StateBounds("theta", -0.021676852095991822,
                                                0.20403181235689996)])
    yd = np.array([0.4308942016127909, 0.0360278200483574, -0.02067685209599182])
    c0 = [-0.2498456764260825, 0.14194126529006612, -0.05967593194734816, -0.0785769318377566,
          0.23459998828506273, 0.1204115072102725]
    res = ek.solve(pr, yd, c0, inverse=ek.SRI(kappa=0.01), step=ek.FixedStep(h=1.0), tol=1e-4,
                   max_iter=300)
    assert res.converged, res.message
    end, thetas = _unicycle_arcs(res.c, 3, 1.0)
    assert np.linalg.norm(end - yd) <= 1e-4
    assert thetas.min() >= -0.021676852095991822 - 1e-9 and thetas.max() <= 0.20403181235689996
    assert np.all(np.abs(res.c[:3]) <= ub[0] + 1e-9) and np.all(np.abs(res.c[3:]) <= ub[1] + 1e-9)
