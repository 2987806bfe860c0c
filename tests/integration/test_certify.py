"""The radii are conditional: counterexamples inside them, and certify() on the reachable ball."""

from __future__ import annotations

import math

import numpy as np
import pytest

import endoik as ek
from endoik import convergence as cv

PI = math.pi
H, KAPPA = 0.1, 0.5
X0_ARM = np.array([0.0, 0.05, 0.05])
C0_CHAINED = np.array([0.005, 0.0, -0.005, 0.0])
CURVATURE_CHAINED = 2 * PI * float(np.linalg.svd([[PI, 1.0], [-1.0, 0.0]],
                                                 compute_uv=False)[0])


def _closed_form_K(c):
    """Section 5.2: K(lambda) = 2 pi (l1, l3, pi l1 l3 - l2 l3 + l1 l4)."""
    l1, l2, l3, l4 = c
    return 2 * PI * np.array([l1, l3, PI * l1 * l3 - l2 * l3 + l1 * l4])


def _closed_form_lambda_min(c):
    """Smallest eigenvalue of D = 4 pi^2 [[1, 0, a], [0, 1, b], [a, b, d]] (docs/convergence.md)."""
    l1, l2, l3, l4 = c
    a, b = PI * l3 + l4, PI * l1 - l2
    rho2 = l1**2 + l3**2
    d = a**2 + b**2 + rho2
    small = ((1 + d) - math.sqrt((1 + d) ** 2 - 4 * rho2)) / 2
    return 4 * PI**2 * min(small, 1.0)


def _pushed(arm, d):
    """The target beyond the arm's reach: K(x0) moved radially outwards by d."""
    y0 = arm.kinematics(X0_ARM)
    return y0 * (1 + d / np.linalg.norm(y0))


# --- counterexamples: ||e0|| below the tight radius, and no convergence -----------------------
@pytest.mark.parametrize("d", [0.556, 1.056])
def test_3r_arm_inside_the_tight_radius_never_converges(arm3r, d):
    lam = cv.lambda_star_planar_arm_3r(1e-3)
    r_tight = cv.radius_tight(H, KAPPA, cv.omega_planar_arm(), lam)
    assert r_tight == pytest.approx(1.111111, abs=1e-6)
    target = _pushed(arm3r, d)
    e0 = float(np.linalg.norm(arm3r.kinematics(X0_ARM) - target))
    assert e0 == pytest.approx(d, abs=1e-12) and e0 < r_tight
    # the start lies in the paper's region |sin x3| >= eps
    assert cv.planar_arm_region(1e-3).contains(X0_ARM)
    # no configuration reaches a target farther than l1 + l2 + l3 = 3 from the base
    assert np.linalg.norm(target) > 3.0 + 0.5
    res = ek.solve(arm3r, target, X0_ARM, kappa=KAPPA, h=H, max_iter=3000)
    assert not res.converged
    assert res.final_error >= np.linalg.norm(target) - 3.0 - 1e-9
    # the iterates run into the stretched arm, where lambda_min(D) -> 0 < lambda*
    assert cv.lambda_min(arm3r, res.c) < lam


def test_chained_form_inside_the_tight_radius_has_no_solution(chained):
    lam = cv.lambda_star_chained_form(1e-3, 1.0)
    r_tight = cv.radius_tight(H, KAPPA, cv.omega_chained_form(), lam)
    assert r_tight == pytest.approx(0.126652, abs=1e-6)
    target = np.array([0.0, 0.0, 0.1])
    e0 = float(np.linalg.norm(chained.kinematics(C0_CHAINED) - target))
    assert e0 == pytest.approx(0.110, abs=5e-4) and e0 < r_tight
    assert cv.chained_form_region(1e-3, 1.0).contains(C0_CHAINED)
    # the RK4 map agrees with the closed form, and the closed form cannot reach the target:
    # y1 = y2 = 0 forces l1 = l3 = 0 and then y3 = 0
    rng = np.random.default_rng(4)
    for c in rng.normal(size=(5, 4)):
        assert np.allclose(chained.kinematics(c), _closed_form_K(c), atol=1e-8)
    res = ek.solve(chained, target, C0_CHAINED, kappa=KAPPA, h=H, max_iter=3000)
    assert not res.converged
    # the error can only shrink by driving l1, l3 to 0 and l2, l4 to infinity
    assert abs(res.c[1]) + abs(res.c[3]) > 1.0 and res.final_error > 1e-3


@pytest.mark.parametrize("case", ["arm", "chained"])
@pytest.mark.slow
def test_certify_refuses_the_counterexamples(arm3r, chained, case):
    if case == "arm":
        cert = cv.certify(arm3r, _pushed(arm3r, 0.556), X0_ARM, samples=20, refine=1)
    else:
        cert = cv.certify(chained, [0, 0, 0.1], C0_CHAINED, samples=20, refine=1)
    assert cert.holds is False
    assert not all(cert.conditions.values())
    assert cert.to_dict()["kind"] == "estimate"
    assert "sampled" in str(cert)
    # the ball explored grew beyond one step, towards the singular configurations
    assert cert.ball > H / (2 * math.sqrt(KAPPA)) * cert.e0
    assert cert.lambda_star is not None and cert.lambda_star.value < 1e-6


# --- a start that can be certified -------------------------------------------------------------
@pytest.fixture(scope="module")
def certified(chained):
    c0 = np.array([1.0, 0.1, 1.0, 0.1])
    target = chained.kinematics(c0) + np.array([0.3, -0.3, 0.2])
    return c0, target, cv.certify(chained, target, c0, samples=20, refine=1, seed=3)


@pytest.mark.slow
def test_certificate_holds_and_the_path_respects_it(chained, certified):
    c0, target, cert = certified
    # the conditions hold with the sampled estimates; the Lipschitz bound on lambda_min(D)
    # over this ball is too weak to back them, so the verdict is "likely", not "holds"
    assert cert.verdict == "likely" and not cert.holds and all(cert.conditions.values())
    assert "20 sampled points" in cert.reason
    assert cert.e0 < cert.radius and cert.reach <= cert.ball
    assert cert.seed == 3 and cert.samples == 20
    res = ek.solve(chained, target, c0, kappa=KAPPA, h=H, tol=1e-10)
    assert res.converged
    path = ek.replay(chained, target, c0, iterations=res.iterations, inverse=ek.SRI(KAPPA),
                     step=ek.FixedStep(H))
    dist = np.linalg.norm(path.c - c0, axis=1)
    assert dist.max() <= cert.reach  # the iterates never leave the certified ball
    ratios = path.norms[1:] / path.norms[:-1]
    assert ratios.max() <= cert.contraction + 1e-9  # geometric decrease at rate q
    # lambda_min along the path, by the closed form, never drops below the true minimum,
    # which the sampled estimate can only overstate
    lam_path = np.array([_closed_form_lambda_min(c) for c in path.c])
    assert lam_path.min() >= 0.9 * cert.lambda_star.value


def test_certificate_estimates_against_closed_forms(certified):
    c0, _, cert = certified
    # omega: the constant curvature of the chained form; lambda*: the closed-form eigenvalue
    # at the reported minimiser, and never above its value at the centre c0
    assert cert.omega.value == pytest.approx(CURVATURE_CHAINED, rel=1e-6)
    arg = cert.lambda_star.argument
    assert np.linalg.norm(arg - c0) <= cert.ball * (1 + 1e-9)
    assert cert.lambda_star.value == pytest.approx(_closed_form_lambda_min(arg), rel=1e-6)
    assert cert.lambda_star.value <= _closed_form_lambda_min(c0) * (1 + 1e-9)
    assert cert.radius == pytest.approx(cv.radius_tight(H, KAPPA, cert.omega.value,
                                                        cert.lambda_star.value))
    d = cert.to_dict()
    assert d["lambda_star"]["kind"] == "estimate" and d["condition"] == cv.CONDITION


@pytest.mark.slow
def test_certify_with_the_l2_metric_measures_the_ball_in_m(chained):
    problem = ek.Problem(chained.model, chained.basis, metric="L2")
    c0 = np.array([1.0, 0.1, 1.0, 0.1])
    target = problem.kinematics(c0) + np.array([0.3, -0.3, 0.2])
    cert = cv.certify(problem, target, c0, samples=15, refine=1)
    assert cert.verdict == "likely", cert.reason
    res = ek.solve(problem, target, c0, kappa=KAPPA, h=H, tol=1e-10)
    path = ek.replay(problem, target, c0, iterations=res.iterations, inverse=ek.SRI(KAPPA),
                     step=ek.FixedStep(H))
    dM = np.sqrt(np.einsum("ki,ij,kj->k", path.c - c0, problem.M, path.c - c0))
    assert res.converged and dM.max() <= cert.reach


def test_certify_trivial_and_invalid_inputs(chained):
    c0 = np.array([1.0, 0.1, 1.0, 0.1])
    cert = cv.certify(chained, chained.kinematics(c0), c0)
    assert cert.holds and cert.e0 == 0.0 and cert.ball == 0.0
    with pytest.raises(ek.InvalidTypeError, match="problem: expected an endoik.Problem"):
        cv.certify("chained-form", [1, 1, 1])
    with pytest.raises(ek.InvalidInputError, match="h"):
        cv.certify(chained, [1, 1, 1], h=2.0)
    with pytest.raises(ek.ShapeError, match="target"):
        cv.certify(chained, [1, 1])
    with pytest.raises(ek.InvalidInputError, match="samples"):
        cv.certify(chained, [1, 1, 1], samples=0)
    with pytest.raises(ek.InvalidInputError, match="inverse: expected endoik.SRI"):
        cv.certify(chained, [1, 1, 1], inverse=ek.Transpose())
    with pytest.raises(ek.InvalidInputError, match="step: expected endoik.FixedStep"):
        cv.certify(chained, [1, 1, 1], step=ek.AdaptiveStep())
    with pytest.raises(ek.InvalidInputError, match="kappa"):
        cv.certify(chained, [1, 1, 1], inverse=ek.SRI(0.5), kappa=0.2)


def test_certify_strategies_are_the_shorthand(chained):
    c0 = np.array([1.0, 0.1, 1.0, 0.1])
    target = chained.kinematics(c0) + np.array([0.05, 0.0, 0.0])
    a = cv.certify(chained, target, c0, kappa=0.3, h=0.2, samples=5, refine=0)
    b = cv.certify(chained, target, c0, inverse=ek.SRI(0.3), step=ek.FixedStep(0.2),
                   samples=5, refine=0)
    assert (a.kappa, a.h) == (b.kappa, b.h) == (0.3, 0.2)
    assert a.to_dict() == b.to_dict()


def test_contraction_factor_is_a_valid_rate():
    """q bounds the one-step ratio of Theorems 1 and 2 for random spectra (docs/convergence.md)."""
    rng = np.random.default_rng(8)
    h, kappa, omega, lam = 0.5, 0.3, 2.0, 0.05
    r = cv.radius_tight(h, kappa, omega, lam)
    for E in (0.1 * r, 0.5 * r, 0.95 * r):
        q = cv.contraction(h, kappa, omega, lam, E)
        assert 0 < q < 1
        # the bound of Theorem 2 for a direction mixture: sqrt(sum c_i^2 w_i) + (w h^2 E/2)
        # sum phi w_i, maximised over random spectra >= lambda* and weights
        mu = lam + rng.exponential(1.0, size=(2000, 3))
        w = rng.dirichlet(np.ones(3), size=2000)
        g = mu / (kappa + mu)
        phi = mu / (kappa + mu) ** 2
        ratio = np.sqrt(((1 - h * g) ** 2 * w).sum(1)) + omega * h**2 * E / 2 * (phi * w).sum(1)
        assert ratio.max() <= q + 1e-12
    assert cv.contraction(h, kappa, omega, lam, 2 * r) == 1.0
