"""The vectorised pieces of the collision and joint-limit rows against independent
computations: the bodies' speed gains against the per-body loop they replace, the bound on two
bodies' relative speed against finite differences of the bodies' poses, the states' slopes
all at once (and from constant rows of ``G``) against one at a time through the Picard boxes,
the enclosures of constant outputs against interval evaluation, the lazily made gradients of
the joint-limit rows against their definition, the bound of a row's change along a step
against the rows' gradients, and the step's QP over the rows its length (or each trial step)
could violate against the QP over every row.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import endoik as ek
from endoik.constraints import Speed, bind, resolve
from endoik.constraints.enclosure import Enclosure, UnsupportedError
from endoik.geometry import Box, Collision, Scene
from endoik.problem.robot import DEFAULT_REST_ORDER
from endoik.solver.constrained_iteration import RowsAt
from endoik.solver.constrained_step import Stepper, step_options

SHELF = Scene([Box((0.4, 0.8, 0.02), pose={"xyz": (1.1, 0.0, 0.7)}, name="board"),
               Box((0.4, 0.02, 0.6), pose={"xyz": (1.1, 0.4, 0.8)}, name="side")])


@pytest.fixture(scope="module")
def driven() -> ek.Problem:
    """TIAGo with its arm driven (the robot defaults' model and basis size), few steps."""
    return ek.Problem(ek.models.get("tiago"), ek.Basis.at_rest(DEFAULT_REST_ORDER, T=2.0), steps=20,
                      constraints=[Collision(SHELF)], velocity=False)


def _state(pr: ek.Problem, seed: int) -> tuple[object, dict, np.ndarray]:
    rng = np.random.default_rng(seed)
    c = 0.3 * rng.normal(size=pr.s)
    bc = bind(pr, list(pr.constraints), factor=2)
    fam = bc.families[0]
    return fam, fam._state(bc.motion(c)), c


def _loop_speed_gains(poses: object, Gz: np.ndarray) -> np.ndarray:
    """The per-body loop of ``||J_v(c) Gz||_2 + r ||J_w Gz||_2`` (a reference: NumPy's
    spectral norms)."""
    geo = poses.geometry
    N, B = poses.p.shape[:2]
    out = np.zeros((N, B))
    centres = poses.centres()
    for b in range(B):
        c = centres[:, b]
        lin = np.zeros((N, 3, Gz.shape[2]))
        ang = np.zeros((N, 3, Gz.shape[2]))
        r = c - poses.base
        lin[:, 0] += Gz[:, 0] - r[:, 1, None] * Gz[:, 2]
        lin[:, 1] += Gz[:, 1] + r[:, 0, None] * Gz[:, 2]
        ang[:, 2] += Gz[:, 2]
        for i in range(geo.bodies[b].frame):
            a = poses.axes[:, i]
            if geo.kinds[i] == "prismatic":
                lin += a[:, :, None] * Gz[:, None, 3 + i]
            else:
                lin += np.cross(a, c - poses.origins[:, i])[:, :, None] * Gz[:, None, 3 + i]
                ang += a[:, :, None] * Gz[:, None, 3 + i]
        out[:, b] = np.linalg.norm(lin, ord=2, axis=(1, 2)) + geo.radii[b] * np.linalg.norm(
            ang, ord=2, axis=(1, 2))
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_speed_gains_match_the_per_body_loop(driven: ek.Problem, seed: int) -> None:
    _, st, _ = _state(driven, seed)
    mine = st["poses"].speed_gains(st["Z"])
    ref = _loop_speed_gains(st["poses"], st["Z"])
    np.testing.assert_allclose(mine, ref, rtol=1e-8, atol=1e-12)
    assert np.all(mine >= ref)  # raised for rounding: a bound


@pytest.mark.parametrize("seed", [0, 1])
def test_relative_speed_bounds_finite_differences_of_the_poses(driven: ek.Problem,
                                                               seed: int) -> None:
    """For every self pair, points fixed to the two bodies (random points of their bounding
    spheres) move apart, in any direction, no faster than the bound along the columns the
    two bodies do not share: ``d(w_1 - w_2)/dz Gz`` by central differences of the bodies'
    poses (no point Jacobian) against ``pair_speed_gains``; and coal's distance of the pair
    does not change along the shared columns (central differences)."""
    fam, st, c = _state(driven, seed)
    rng = np.random.default_rng(20 + seed)
    own = np.flatnonzero(fam.pself)
    q = bind(driven, list(driven.constraints), factor=2).motion(c).q[fam.idx]
    x = np.zeros(driven.p)
    poses = st["poses"]
    geo = fam.geo
    js = rng.integers(0, q.shape[0], own.size)
    bound = poses.pair_speed_gains(st["Z"], fam.pa[own], fam.pb[own])[js, np.arange(own.size)]
    shared = poses.shared_columns(fam.pa[own], fam.pb[own])
    assert shared[:, :3].all() and not shared.all()
    h = 1e-6
    still = []  # the distance's rate along shared columns
    for k, (j, a, b) in enumerate(zip(js, fam.pa[own], fam.pb[own], strict=True)):
        # body-fixed points: offsets inside each bounding sphere, in the body's frame
        cen = poses.centres()[j]
        offs = []
        for body in (a, b):
            d = rng.normal(size=3)
            d *= geo.radii[body] * rng.random() / np.linalg.norm(d)
            offs.append(poses.R[j, body].T @ (cen[body] + d - poses.p[j, body]))
        Jrel = np.zeros((3, geo.nz))
        for i in range(geo.nz):
            dq = np.zeros_like(q[j])
            dq[i] = h
            w, d = [], []
            for sgn in (1.0, -1.0):
                pp = fam.bound.evaluate((q[j] + sgn * dq)[None, :], x)
                w.append(pp.R[0, a] @ offs[0] + pp.p[0, a] - pp.R[0, b] @ offs[1] -
                         pp.p[0, b])
                if shared[k, i] and k % 8 == 0:
                    d.append(fam._distance(fam.shapes[a], pp.R[0, a], pp.p[0, a],
                                           fam.shapes[b], fam._T(pp.R[0, b], pp.p[0, b]))[0])
            Jrel[:, i] = (w[0] - w[1]) / (2 * h)
            if d:
                still.append(abs(d[0] - d[1]) / (2 * h))
        Jrel[:, shared[k]] = 0.0
        assert np.linalg.norm(Jrel @ st["Z"][j], ord=2) <= bound[k] * (1 + 1e-6) + 1e-7
    assert len(still) > 20 and max(still) <= 1e-6


@pytest.mark.parametrize("seed", [0, 1])
def test_bounding_volume_gaps_bound_coal_distances(driven: ek.Problem, seed: int) -> None:
    """The gaps that stand in for far pairs' distances (spheres and coal's local boxes) are
    at most coal's distance of every pair at every sample, and tighter than the spheres'
    alone for some."""
    fam, st, _ = _state(driven, seed)
    N, P = st["N"], len(fam.pairs)
    js, ks = np.meshgrid(np.arange(N), np.arange(P), indexing="ij")
    fam._fill(st, js.ravel(), ks.ravel())
    apart = st["D"] > 0
    assert apart.sum() > 0.9 * apart.size
    assert np.all(st["lb"][apart] <= st["D"][apart] + 1e-12)
    cen, rr = st["poses"].centres(), fam.geo.radii
    w = np.where(fam.pself, 0, fam.pb)  # the world body of a world pair
    spheres = np.linalg.norm(cen[:, fam.pa] - np.where(fam.pself[None, :, None], cen[:, fam.pr],
                                                      fam.wc[w][None]), axis=2) - \
        rr[fam.pa] - np.where(fam.pself, rr[fam.pr], fam.wr[w])
    assert np.all(st["lb"] >= spheres - 1e-12)
    assert np.mean(st["lb"][:, fam.pself] > spheres[:, fam.pself] + 0.01) > 0.1


def test_states_slopes_at_once_match_one_at_a_time(driven: ek.Problem) -> None:
    """Speed.states_slopes of every posture (through the Picard boxes) against state_slopes
    of each, and for the driven joints (constant rows of G) without a box against with."""
    rng = np.random.default_rng(4)
    lam = 0.5 * rng.normal(size=driven.m * driven.b)
    c = np.concatenate([lam, np.zeros(driven.p)])
    bc = bind(driven, [], factor=2)
    q = bc.fine.trajectory(c).q
    speed = Speed(driven, np.linspace(0.0, driven.T, q.shape[0]))
    rates = speed.rates(q, lam)
    Gq = speed.G(q)
    index = np.arange(driven.model.n)
    sign = np.where(index % 2, -1.0, 1.0)
    w = sign[None, :, None] * Gq
    lo, hi = speed.states_slopes(rates, index, w, lam)
    for i in index:
        lo1, hi1 = speed.state_slopes(rates, int(i), float(sign[i]), w[:, i], lam)
        np.testing.assert_allclose(lo[:, i], lo1, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(hi[:, i], hi1, rtol=1e-12, atol=1e-12)
    joints = index[3:]  # the arm's joints: q_i' = u_k
    assert speed.constant_rows(joints) is not None
    assert speed.constant_rows(index[:3]) is None  # the platform's rows turn with theta
    lo_c, hi_c = speed.states_slopes(None, joints, w[:, 3:], lam)
    np.testing.assert_array_equal(lo_c, lo[:, 3:])
    np.testing.assert_array_equal(hi_c, hi[:, 3:])
    # w the same at every sample (broadcast, as the joint limits give it): the (K, m) tables
    same = np.broadcast_to(w[:1, 3:], w[:, 3:].shape)
    assert same.strides[0] == 0
    lo_b, hi_b = speed.states_slopes(None, joints, same, lam)
    lo_r, hi_r = speed.states_slopes(None, joints, np.ascontiguousarray(same), lam)
    np.testing.assert_allclose(lo_b, lo_r, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(hi_b, hi_r, rtol=1e-13, atol=1e-15)
    assert np.all(lo_b < hi_b)


def test_enclosures_of_constant_outputs_are_evaluated_once_as_intervals() -> None:
    """Outputs without a variable get the interval evaluation of their expression, widened,
    on every box; the others are still evaluated per box; an unsupported function in a
    constant output is still refused."""
    a = sp.Symbol("a", real=True)
    exprs = [sp.Integer(0), sp.cos(a), sp.Rational(3, 2), sp.cos(sp.Integer(1)) * 2, a ** 2]
    enc = Enclosure([a], exprs)
    lo = np.array([[-1.0], [0.5], [2.0]])
    hi = lo + 0.25
    elo, ehi = enc(lo, hi)
    mask, clo, chi = enc.constants()
    assert mask.tolist() == [True, False, True, True, False]
    for i, val in ((0, 0.0), (2, 1.5), (3, 2 * np.cos(1.0))):
        assert np.all(elo[:, i] == clo[i]) and np.all(ehi[:, i] == chi[i])
        assert clo[i] <= val <= chi[i] and chi[i] - clo[i] <= 1e-11 * (1 + abs(val))
    np.testing.assert_allclose(elo[:, 4], np.where(lo[:, 0] * hi[:, 0] < 0, 0.0,
                                                   np.minimum(lo[:, 0] ** 2, hi[:, 0] ** 2)),
                               rtol=1e-11, atol=1e-11)
    with pytest.raises(UnsupportedError):
        Enclosure([a], [sp.sinh(sp.Integer(1)) + 0 * a, a])


def test_joint_limit_rows_have_the_gradients_of_their_definition() -> None:
    """The rows of a driven joint's limits: gradient ``sign S_j[index]`` (the trajectory
    sensitivities), norms from them, at every radius; and those fetched along a step."""
    model = ek.models.get("tiago")
    pr = ek.Problem(model, ek.Basis.at_rest(DEFAULT_REST_ORDER, T=2.0), steps=20,
                    velocity=False)
    cons = resolve([ek.JointLimits(joints=["arm_2_joint", "torso_lift_joint"],
                                   lower=[-1.0, 0.0], upper=[0.1, 0.35])], model)
    bc = bind(pr, cons, factor=2)
    c = 0.4 * np.random.default_rng(5).normal(size=pr.s)
    mo = bc.motion(c)
    fam = bc.families[0]
    for radius in (0.0, 0.3, np.inf):
        rows = fam.rows(mo, 0, radius)
        assert rows.g.size
        for k, (_, fn) in enumerate(fam.items):
            index, sign = fn.state
            mine = rows.comp == k
            js = np.searchsorted(mo.t, rows.t[mine])
            np.testing.assert_array_equal(rows.G[mine, :pr.m * pr.b],
                                          sign * mo.S[js, index, :])
            norms = np.linalg.norm(mo.S[:, index, :], axis=1)
            np.testing.assert_allclose(fam._full(mo)[k][3], norms, rtol=1e-13, atol=1e-15)
    # along a step: every row the step breaks to first order and every row near its bound,
    # among every row, and fewer than a step of its length could reach
    every = fam.rows(mo, 0, np.inf)
    for scale in (0.05, 0.5):
        d = scale * np.random.default_rng(6).normal(size=pr.s)
        got = fam.rows(mo, 0, scale, along=d, floor=1e-4)
        value = every.g + every.margin
        need = np.flatnonzero((value + every.G @ d > 1e-12) | (value > -1e-4))
        assert need.size
        key = set(zip(got.comp.tolist(), got.t.tolist(), strict=True))
        assert {(int(every.comp[i]), float(every.t[i])) for i in need} <= key
        assert got.g.size < fam.rows(mo, 0, 1.2 * np.linalg.norm(d)).g.size


def _rows_by_length(bc: object, c: np.ndarray) -> object:
    """The rows of a step's length only (no fetch along the step)."""
    at = RowsAt(bc, c)
    return lambda radius: at(radius)


@pytest.mark.parametrize("fetch", ["along", "length"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_step_over_the_rows_within_reach_is_the_step_over_every_row(
        driven: ek.Problem, seed: int, fetch: str) -> None:
    """The constrained step with the rows its length could violate, or those each trial
    step could violate (fetched as the iteration fetches them), equals the step with every
    row of every pair at every sample."""
    rng = np.random.default_rng(30 + seed)
    bc = bind(driven, list(driven.constraints), factor=2)
    c = driven.default_start() + 0.2 * rng.normal(size=driven.s)
    _, J = driven.kinematics_and_jacobian(c)
    e = 2.0 * rng.normal(size=J.shape[0])
    st = step_options(ek.Options().settings, ctol=1e-6, factor=2, window=25,
                      stall_rtol=1e-6)
    stepper = Stepper(driven, st, None)
    every = bc.rows(c)
    modes = []
    for h in (1.0, 0.3):
        mine = stepper.step(c, J, e, h, RowsAt(bc, c) if fetch == "along" else
                            _rows_by_length(bc, c))
        ref = stepper.step(c, J, e, h, lambda radius: every)
        assert mine.mode == ref.mode
        modes.append(mine.mode)
        np.testing.assert_allclose(mine.dc, ref.dc, rtol=0, atol=1e-8 * max(
            1.0, float(np.linalg.norm(ref.dc))))
    assert "qp" in modes  # the rows bind: the QP, not the free step, is compared


@pytest.mark.parametrize("seed", [0, 1])
def test_the_bound_along_a_step_bounds_every_rows_change_and_keeps_what_it_could_break(
        driven: ek.Problem, seed: int) -> None:
    """For random steps ``d``: the bound of ``dg/dc . d`` per entry (the bodies' and pairs'
    displacement gains, :meth:`Poses.displacement_gains`) is at least ``|G d|`` of every row
    of every pair at every sample, and the rows fetched along ``d`` hold every row that
    ``d`` violates to first order and every row within ``floor`` of its bound."""
    from endoik.solver.constrained_step import normalised

    fam, st, c = _state(driven, seed)
    bc = bind(driven, list(driven.constraints), factor=2)
    mo = bc.motion(c)
    every = fam.rows(mo, 0, np.inf)
    js = np.searchsorted(fam.t, every.t)
    assert np.allclose(fam.t[js], every.t) and every.g.size == st["N"] * len(fam.pairs)
    rng = np.random.default_rng(40 + seed)
    floor = 1e-4
    for scale in (0.05, 0.3, 1.0):
        d = scale * rng.normal(size=driven.s)
        bound = fam._along(fam._state(mo), d)[js, every.comp]
        change = np.abs(every.G @ d)
        assert np.all(change <= bound * (1 + 1e-9) + 1e-12)
        assert np.mean(change > 0.2 * bound) > 0.05  # not a loose bound everywhere
        got = fam.rows(mo, 0, scale, along=d, floor=floor)
        kept = set(zip(got.comp.tolist(), got.t.tolist(), strict=True))
        Gn, rhs = normalised(every)
        need = np.flatnonzero((Gn @ d - rhs > 1e-12) | (every.g + every.margin > -floor))
        assert need.size  # the step breaks rows: the test can fail
        assert {(int(every.comp[i]), float(every.t[i])) for i in need} <= kept
        assert got.g.size < every.g.size  # and the others are left out


def test_products_per_sample_match_the_gathered_product() -> None:
    """``through_samples`` (one product per sample, rows in any order) against the product
    with ``Z`` gathered per row."""
    from endoik.geometry.poses import through_samples

    rng = np.random.default_rng(6)
    nJ, Z = rng.normal(size=(300, 11)), rng.normal(size=(40, 11, 25))
    js = rng.integers(0, 40, 300)
    np.testing.assert_allclose(through_samples(nJ, Z, js),
                               np.einsum("cj,cjs->cs", nJ, Z[js]), rtol=1e-12, atol=1e-12)
    assert through_samples(nJ[:0], Z, js[:0]).shape == (0, 25)
