"""Section 4 in code: radius (19) with (24), (25), the tighter radii, Lemma 5.1, lambda*."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import PAPER_ITERATIONS

import endoik as ek
from endoik import convergence as cv
from endoik.models import planar_arm

PI = math.pi


# --- eqs. (19), (24), (25) against hand-computed values ---------------------------------------
def test_alpha_beta_radius_hand_values():
    # h = 0.5, kappa = 1, lambda* = 1, omega = 2: x = h lambda*/(kappa + lambda*) = 1/4
    assert cv.alpha(0.5, 1.0, 1.0) == pytest.approx(math.sqrt(0.75), rel=1e-15)
    assert cv.beta(0.5, 1.0, 2.0) == pytest.approx(2 * 0.25 / 8, rel=1e-15)
    assert cv.radius(0.5, 1.0, 2.0, 1.0) == pytest.approx((1 - math.sqrt(0.75)) / 0.0625,
                                                          rel=1e-13)
    # h = 1, kappa = 3, lambda* = 1, omega = 4: alpha = sqrt(3/4), beta = 4/24
    assert cv.radius(1.0, 3.0, 4.0, 1.0) == pytest.approx((1 - math.sqrt(0.75)) * 6, rel=1e-13)


def test_radius_paper_setting_as_printed():
    lam = 1e-6 / (1e-6 * (PI**2 + PI + 1) + (PI + 1) + 1)
    assert cv.lambda_star_chained_form(1e-3, 1.0) == pytest.approx(lam, rel=1e-15)
    x = 0.1 * lam / (0.5 + lam)
    expected = 8 * 0.5 * (1 - math.sqrt(1 - x)) / (8 * PI**2 * 0.01)
    r = cv.radius(0.1, 0.5, 8 * PI**2, lam)
    assert r == pytest.approx(expected, rel=1e-8)
    assert r < 1e-6  # far below the paper's 5.065060
    # the misprint (no '1 -' under the root) reproduces the paper's printed digits
    assert round(cv.radius_misprint(0.1, 0.5, 8 * PI**2, lam), 6) == 5.065060


def test_radius_vectorised_over_h_and_kappa():
    hs = np.array([0.05, 0.1, 0.3, 1.0])[:, None]
    ks = np.array([0.01, 0.5, 1.0])[None, :]
    R = cv.radius(hs, ks, 9.0, 1e-4)
    assert R.shape == (4, 3)
    for i in range(4):
        for j in range(3):
            assert R[i, j] == pytest.approx(cv.radius(float(hs[i, 0]), float(ks[0, j]), 9.0,
                                                      1e-4), rel=1e-14)
    T = cv.radius_tight(hs, ks, 9.0, 1e-4)
    assert T.shape == (4, 3) and np.all(T >= R)


@pytest.mark.parametrize(("kw", "name"), [
    ({"h": 0.0}, "h"), ({"h": -1.0}, "h"), ({"kappa": 0.0}, "kappa"),
    ({"omega": -2.0}, "omega"), ({"lambda_star": 0.0}, "lambda_star"),
    ({"h": float("nan")}, "h"), ({"h": 1.9, "lambda_star": 10.0}, "h"), ({"h": 2.5}, "h"),
])
def test_radius_refuses_inputs_outside_the_theorem(kw, name):
    args = {"h": 0.1, "kappa": 0.5, "omega": 1.0, "lambda_star": 0.1} | kw
    with pytest.raises(ek.InvalidInputError, match=name):
        cv.radius(**args)


def test_radius_tight_refuses_h_at_least_2():
    with pytest.raises(ek.InvalidInputError, match="h"):
        cv.radius_tight(2.0, 0.5, 1.0, 0.1)
    with pytest.raises(ek.InvalidInputError, match="h"):
        cv.radius_tight(np.array([0.5, 2.5]), 0.5, 1.0, 0.1)


# --- the tighter bounds ---------------------------------------------------------------------
def _contraction_norm(D, h, kappa):
    r = D.shape[0]
    return np.linalg.norm(np.eye(r) - h * D @ np.linalg.inv(kappa * np.eye(r) + D), 2)


@pytest.mark.parametrize("h", [0.1, 0.7, 1.0, 1.4, 1.9])
def test_alpha_tight_is_the_exact_norm(h):
    rng = np.random.default_rng(3)
    kappa, lam, mu = 0.4, 0.05, 30.0
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    D = Q @ np.diag([lam, 1.0, mu]) @ Q.T
    a = cv.alpha_tight(h, kappa, lam, mu)
    assert _contraction_norm(D, h, kappa) == pytest.approx(a, rel=1e-12)
    # the paper's (24), where it applies, is never below the exact norm
    if h <= 1:
        assert a == pytest.approx(cv.alpha(h, kappa, lam) ** 2, rel=1e-14)
        assert cv.alpha(h, kappa, lam) >= a


def test_beta_tight_closed_form():
    # interior maximiser mu = kappa gives the paper's 1/(4 kappa)
    assert cv.beta_tight(0.1, 0.5, 2.0, 0.01) == pytest.approx(cv.beta(0.1, 0.5, 2.0))
    # lambda* > kappa: the maximum of mu/(kappa+mu)^2 is at lambda*
    assert cv.beta_tight(0.1, 0.5, 2.0, 1.5) == pytest.approx(0.5 * 2 * 0.01 * 1.5 / 4.0)
    # mu_max < kappa: at mu_max
    assert cv.beta_tight(0.1, 2.0, 2.0, 0.1, 1.0) == pytest.approx(0.5 * 2 * 0.01 * 1.0 / 9.0)


def test_radius_spectral_hand_value_and_ordering():
    assert cv.radius_spectral(0.1, 0.5, 8 * PI**2, 0.0 + 1e-300) == pytest.approx(
        1.0 / (0.8 * PI**2))
    assert cv.radius_spectral(0.5, 1.0, 2.0, 0.2) == pytest.approx((2 + 1.5 * 0.2) / 1.0)
    hs, ks = np.meshgrid(np.linspace(0.05, 1.0, 9), np.linspace(0.01, 2.0, 7))
    for lam in (1e-7, 1e-2, 1.0):
        assert np.all(cv.radius_tight(hs, ks, 5.0, lam) >= cv.radius(hs, ks, 5.0, lam))
        assert np.all(cv.radius_exact_norms(hs, ks, 5.0, lam) >= cv.radius(hs, ks, 5.0, lam))


def _curvature_chained() -> float:
    B = np.array([[PI, 1.0], [-1.0, 0.0]])
    return 2 * PI * float(np.linalg.svd(B, compute_uv=False)[0])


def test_errors_never_grow_inside_the_tight_radius(chained):
    """Theorem 2 of docs/convergence.md: inside the tight radius ||e_k|| is nonincreasing."""
    rng = np.random.default_rng(11)
    omega = _curvature_chained()
    for h, kappa in [(0.1, 0.5), (1.0, 0.2), (1.5, 1.0)]:
        r = cv.radius_tight(h, kappa, omega, 1e-12)
        P = 40
        C0 = rng.normal(size=(P, 4)) * rng.uniform(0.2, 2.0, size=(P, 1))
        E = rng.normal(size=(P, 3))
        E *= 0.999 * r / np.linalg.norm(E, axis=1, keepdims=True)
        Y = np.array([chained.kinematics(c) for c in C0]) + E
        b = ek.solve_many(chained, Y, C0, kappa=kappa, h=h, tol=1e-9, max_iter=150, verify=False,
                          record=True)
        d = np.diff(b.error_norms, axis=1)
        assert np.nanmax(d) <= 1e-12


# --- analytic constants of Section 5 ----------------------------------------------------------
def test_analytic_constants():
    assert cv.omega_planar_arm([1, 1, 1]) == 9.0
    assert cv.omega_planar_arm([1, 2, 0.5]) == pytest.approx(3 * 3.5)
    assert cv.omega_chained_form() == pytest.approx(8 * PI**2)
    assert cv.lambda_star_planar_arm_3r(1e-3) == pytest.approx(1e-6 / 14)
    assert cv.lambda_star_planar_arm_3r(0.1, [1, 2, 0.5]) == pytest.approx(
        4 * 0.25 * 0.01 / (3.5**2 + 2.5**2 + 0.25))
    with pytest.raises(ek.InvalidInputError, match="lengths"):
        cv.lambda_star_planar_arm_3r(0.1, [1, 1])


def test_second_derivatives_of_chained_form_closed_form(chained):
    H = cv.second_derivatives(chained, [0.3, -0.2, 0.7, 0.1])
    H3 = 2 * PI * np.array([[0, 0, PI, 1], [0, 0, -1, 0], [PI, -1, 0, 0], [1, 0, 0, 0]])
    assert np.allclose(H[:2], 0.0, atol=1e-7)
    assert np.allclose(H[2], H3, rtol=1e-6, atol=1e-6)


def test_delta_estimator_against_closed_forms(chained):
    """Lemma 5.1: delta = l1+l2+l3 (stretched arm) and 2 pi^2 (chained form), exactly."""
    arm = ek.Problem(planar_arm([1.0, 2.0, 0.5]))
    est = cv.estimate_delta(arm, cv.Region.box([-PI] * 3, [PI] * 3), samples=60, refine=3,
                            seed=1)
    assert est.value == pytest.approx(3.5, rel=1e-6)
    assert est.value <= 3.5 * (1 + 1e-9)  # a sampled maximum never exceeds the supremum
    assert est.samples == 60 and "box" in est.region
    est = cv.estimate_delta(chained, cv.chained_form_region(1e-3, 1.0), samples=10, refine=1)
    assert est.value == pytest.approx(2 * PI**2, rel=1e-6)
    om = cv.estimate_omega(chained, cv.chained_form_region(1e-3, 1.0), samples=10, refine=1)
    assert om.value == pytest.approx(8 * PI**2, rel=1e-6)


def test_curvature_omega_closed_form(chained):
    om = cv.estimate_omega(chained, cv.chained_form_region(1e-3, 1.0), method="curvature",
                           samples=5, refine=1)
    assert om.value == pytest.approx(_curvature_chained(), rel=1e-6)
    assert om.value < 8 * PI**2
    with pytest.raises(ek.ChoiceError, match="method"):
        cv.estimate_omega(chained, cv.chained_form_region(1e-3, 1.0), method="guess")


def test_lambda_star_estimator_respects_the_3r_bound(arm3r):
    for eps, lengths in [(1e-3, [1.0, 1.0, 1.0]), (0.1, [1.0, 2.0, 0.5])]:
        problem = arm3r if lengths == [1.0, 1.0, 1.0] else ek.Problem(planar_arm(lengths))
        est = cv.estimate_lambda_star(problem, cv.planar_arm_region(eps), samples=300,
                                      refine=8, seed=2)
        bound = cv.lambda_star_planar_arm_3r(eps, lengths)
        assert est.value >= bound
        assert abs(math.sin(est.argument[2])) >= eps * (1 - 1e-6)


def test_lambda_min_chained_form_closed_form(chained):
    eps, eta = 1e-2, 0.7
    exact = cv.lambda_min_chained_form(eps, eta)
    # attained at rho = eps with pi (l3, l1) aligned with (l4, -l2), |(l2, l4)| = eta
    assert cv.lambda_min(chained, [0.0, 0.0, eps, eta]) == pytest.approx(exact, rel=1e-6)
    assert exact >= cv.lambda_star_chained_form(eps, eta)
    est = cv.estimate_lambda_star(chained, cv.chained_form_region(eps, eta), samples=200,
                                  refine=6, seed=0)
    assert exact * (1 - 1e-6) <= est.value <= exact * 1.01


def test_region_sampling_and_validation(chained):
    reg = cv.chained_form_region(0.5, 0.3)
    X = reg.sample(50, np.random.default_rng(0))
    assert X.shape == (50, 4) and all(reg.contains(x) for x in X)
    ball = cv.Region.ball([0, 0, 0, 0], 0.2)
    assert all(np.linalg.norm(x) <= 0.2 + 1e-12 for x in ball.sample(30, np.random.default_rng(1)))
    with pytest.raises(ek.InvalidInputError, match="region"):
        cv.estimate_delta(chained, cv.Region.box([0, 0], [1, 1]))


def test_local_estimate_problem_3(chained):
    le = cv.local_estimate(chained, (2, 3, 4), (0.1,) * 4, h=0.1, kappa=0.5, margin=0.05,
                           samples=1, seed=0)
    assert le.status == "converged" and le.iterations == PAPER_ITERATIONS[2]
    assert le.e0 == pytest.approx(4.686812, abs=5e-7)
    # lambda*_loc is below the smallest eigenvalue seen on the path, omega_loc is the
    # constant curvature of the chained form
    assert le.lambda_star <= le.path_lambda_min.min()
    assert le.omega == pytest.approx(_curvature_chained(), rel=1e-6)
    assert le.radius == pytest.approx(cv.radius_tight(0.1, 0.5, le.omega, le.lambda_star))
    assert le.guarantee_from is not None
    assert le.path_errors[le.guarantee_from] < le.radius * 10  # inside a local radius later on
    assert le.radius > 1e3 * cv.radius(0.1, 0.5, 8 * PI**2, cv.lambda_star_chained_form(1e-3, 1))


def test_radius_report():
    from endoik.convergence import radius_report

    assert cv.radius_report is radius_report
    rep = radius_report("chained-form", h=0.1, kappa=0.5, eps=1e-3, eta=1.0)
    lam = cv.lambda_star_chained_form(1e-3, 1.0)
    assert rep["radius_19"] == pytest.approx(cv.radius(0.1, 0.5, 8 * PI**2, lam))
    assert rep["radius_tight"] == pytest.approx(cv.radius_tight(0.1, 0.5, 8 * PI**2, lam))
    assert rep["metric"].startswith("coefficients")
    assert rep["condition"] == cv.CONDITION and "conditional on" in rep["condition"]
    arm = radius_report("planar-arm", lengths=[1, 2, 0.5])
    assert arm["omega"] == pytest.approx(10.5)
    with pytest.raises(ek.ChoiceError, match="model"):
        radius_report("unicycle")


def test_regions_refuse_eps_zero_and_estimators_refuse_non_problems():
    with pytest.raises(ek.InvalidInputError, match=r"eps: expected a number in \(0.0, 1.0\]"):
        cv.planar_arm_region(0.0)
    with pytest.raises(ek.InvalidInputError, match=r"eps: expected a number in \(0.0, inf\]"):
        cv.chained_form_region(0.0, 1.0)
    for fn in (cv.delta_at, cv.curvature_at, cv.lambda_min, cv.second_derivatives):
        with pytest.raises(TypeError, match="problem: expected an endoik.Problem"):
            fn([[1.0]], [0.1, 0.2])


@pytest.mark.parametrize("name", ["estimate_delta", "estimate_omega", "estimate_lambda_star"])
def test_estimators_refuse_non_problems_with_a_type_error(name):
    with pytest.raises(ek.InvalidTypeError, match="problem: expected an endoik.Problem"):
        getattr(cv, name)("chained-form", cv.chained_form_region(1e-3, 1.0))
    with pytest.raises(ek.InvalidTypeError, match="problem: expected an endoik.Problem"):
        cv.local_estimate(object(), [1, 1, 1])


def test_estimators_refuse_a_region_of_another_type(chained):
    with pytest.raises(ek.InvalidTypeError, match="region"):
        cv.estimate_delta(chained, [[0, 1]] * 4)


def test_tight_radius_survives_a_tiny_lambda_star():
    """1 - alpha_tight rounds to 0 for lambda* ~ 1e-18; the radius is still the spectral one."""
    r = cv.radius_tight(0.1, 0.5, 9.0, 1e-18)
    assert r == pytest.approx(1.0 / 0.9, rel=1e-12)
    assert cv.radius_exact_norms(0.1, 0.5, 9.0, 1e-18) == pytest.approx(
        8 * 0.5 * 1e-18 / (0.5 * 9.0 * 0.1), rel=1e-9)


# --- the radii are worded as conditional wherever they are shown ------------------------------
ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]


def _radius_cli(*args):
    from click.testing import CliRunner

    from endoik.app.cli import _gather, cli

    return CliRunner().invoke(cli, _gather(["radius", *args]), prog_name="endoik")


def test_radius_wording_is_conditional_everywhere():
    texts = {"README.md": (ROOT / "README.md").read_text(),
             "docs/theory.md": (ROOT / "docs" / "theory.md").read_text(),
             "radius --help": _radius_cli("--help").output,
             "radius output": _radius_cli("chained-form").output}
    for where, text in texts.items():
        assert "guaranteed" not in text.lower(), where
        assert "global convergence" not in text.lower(), where
        assert "conditional" in text.lower(), where
    assert "lambda_min(D(c_k)) >= lambda*" in texts["radius output"]


def test_radius_command_estimates_any_model(tmp_path):
    res = _radius_cli("planar-arm", "--c0", "0.3", "0.4", "0.5", "--ball", "0.1",
                      "--samples", "20", "--json", str(tmp_path / "r.json"))
    assert res.exit_code == 0, res.output
    assert "lambda_star            " in res.output and "(estimate: sampled minimum of 20" in \
        res.output
    data = __import__("json").loads((tmp_path / "r.json").read_text())
    assert data["lambda_star"]["kind"] == "estimate" and data["radius_tight"] > 0
    # the estimate is the true minimum over the ball, at least as small as at its centre
    assert data["lambda_star"]["value"] <= cv.lambda_min(
        ek.Problem(planar_arm([1, 1, 1])), [0.3, 0.4, 0.5]) * (1 + 1e-12)


@pytest.mark.slow
def test_radius_command_reads_a_model_file(tmp_path):
    from endoik.io.config import model_to_toml

    (tmp_path / "arm.toml").write_text(model_to_toml(planar_arm([1.0, 1.0, 1.0])))
    res = _radius_cli(str(tmp_path / "arm.toml"), "--samples", "10")
    assert res.exit_code == 0, res.output
    assert "estimate: sampled" in res.output and "condition" in res.output
    res = _radius_cli(str(tmp_path / "arm.toml"), "--c0", "0.1", "0.6", "0.6", "--target",
                      "2.0", "1.3", "--samples", "10")
    assert res.exit_code == 0, res.output
    assert "holds " in res.output and "reason" in res.output and "kind" in res.output


def test_radius_command_refuses_unknown_models():
    res = _radius_cli("frobnicate")
    assert res.exit_code == 2
    assert "MODEL: expected one of" in res.stderr


# --- the curvature of many rows ---------------------------------------------------------------
def _sphere_maximum(H: np.ndarray, starts: int = 60) -> float:
    """``max ||H[v, v]||`` over unit ``v`` by SciPy's SLSQP from seeded random starts: an
    optimiser of its own, on ``v`` (the estimator climbs over ``w``)."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(7)
    best = 0.0
    for _ in range(starts):
        v0 = rng.standard_normal(H.shape[1])
        res = minimize(lambda v: -np.linalg.norm(np.einsum("i,kij,j->k", v, H, v)), v0,
                       method="SLSQP", constraints=[{"type": "eq", "fun": lambda v: v @ v - 1}],
                       options={"ftol": 1e-14, "maxiter": 500})
        v = res.x / np.linalg.norm(res.x)
        best = max(best, float(np.linalg.norm(np.einsum("i,kij,j->k", v, H, v))))
    return best


def test_the_curvature_of_many_rows_against_a_closed_form_and_another_optimiser():
    """More than three rows (a pose task's twelve): ``H_k = a_k E`` gives ``||a|| rho(E)``
    exactly; for random symmetric ``H`` the climbed value is what SLSQP on the sphere finds
    from 60 starts, never above it by more than rounding (a value the maximum attains)."""
    from endoik.convergence.estimators import curvature_of

    rng = np.random.default_rng(3)
    E = rng.standard_normal((9, 9))
    E = E + E.T
    a = rng.standard_normal(12)
    H = a[:, None, None] * E[None]
    want = np.linalg.norm(a) * np.abs(np.linalg.eigvalsh(E)).max()
    for fine in (False, True):
        assert curvature_of(H, None, fine) == pytest.approx(want, rel=1e-12)
    for seed in range(3):
        G = np.random.default_rng(seed).standard_normal((6, 10, 10))
        G = G + G.transpose(0, 2, 1)
        other = _sphere_maximum(G)
        got = curvature_of(G, None, True)
        assert got <= other * (1 + 1e-9) and got >= other * (1 - 1e-6), (got, other)


@pytest.mark.slow
def test_radius_of_a_robot_is_sampled_without_refinement_and_ends():
    """TIAGo's 40 coefficients: the constants are the sampled extrema (0 refined), so the
    command ends in seconds (its refinements had run past ten minutes)."""
    res = _radius_cli("tiago", "--samples", "20")
    assert res.exit_code == 0, res.output
    assert "sampled maximum of 20 samples, 0 refined" in res.output
    assert "sampled minimum of 20 samples, 0 refined" in res.output
