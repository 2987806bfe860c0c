"""The compiled constrained path (constraints linear in c): its QP against DAQP, its rows and
checks against the constraint families', and its solves against the general path and against
the motion integrated by SciPy."""

from __future__ import annotations

import numpy as np
import pytest

import endoik as ek
import endoik.solver.constrained as constrained_module
from endoik.constraints import resolve
from endoik.constraints.linear import linear_rows
from endoik.kernels.qp import QP_OK
from endoik.models import planar_arm, unicycle_2r


def _all_rows(lr: object, s: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every row ``A dc <= r`` of the step at the ``c`` last evaluated (unit gradients), with
    its (component, sample)."""
    from endoik.kernels.qp import gradient

    kind, b = lr.pack[0], lr.b
    A, r, at = [], [], []
    row = np.zeros(s)
    for k in range(kind.size):
        n = lr.pack[6].shape[1] if kind[k] == 0 else lr.pack[11].shape[1] if kind[k] == 1 else 1
        for j in range(n):
            nrm = gradient(lr.pack, k, j, b, s, row)
            if nrm > 0.0:
                A.append(row / nrm)
                r.append(-(lr.G[k, j] + lr.Mg[k, j]) / nrm)
                at.append((k, j))
    return np.array(A), np.array(r), np.array(at)


def test_step_is_the_qp_optimum_over_every_row_by_kkt() -> None:
    """The working-set step (rows screened block by block, margins bounded where far) meets
    the KKT conditions of the QP over every row of the check grid: feasible for all, and
    ``H dc + f = -A_act' mu`` with ``mu >= 0`` on the rows it reports active."""
    pr, cons = _unicycle()
    lr = linear_rows(pr, cons, 10)
    assert lr is not None
    rng = np.random.default_rng(7)
    s, checked = pr.s, 0
    for trial in range(30):
        c = 0.4 * rng.standard_normal(s)
        lr.evaluate(c, exact=bool(trial % 2))
        B = rng.standard_normal((s, s))
        H = B @ B.T + 0.5 * np.eye(s)
        f = rng.standard_normal(s) * rng.uniform(0.5, 4.0)
        dc0 = -np.linalg.solve(H, f)
        lr.warm_k, lr.warm_j = np.zeros(0, np.int64), np.zeros(0, np.int64)
        code, dc, ak, aj = lr.step(H, f, dc0, c)
        if code != QP_OK:
            continue
        lr.evaluate(c)  # every margin exact for the reference rows
        A, r, at = _all_rows(lr, s)
        assert np.max(A @ dc - r) <= 1e-8
        act = [int(np.flatnonzero((at[:, 0] == k) & (at[:, 1] == j))[0])
               for k, j in zip(ak, aj, strict=True)]
        grad = H @ dc + f
        if act:
            mu, *_ = np.linalg.lstsq(A[act].T, -grad, rcond=None)
            assert np.min(mu) >= -1e-8
            np.testing.assert_allclose(A[act] @ dc, r[act], rtol=0, atol=1e-8)
            np.testing.assert_allclose(A[act].T @ mu, -grad, rtol=0, atol=1e-7)
            checked += 1
        else:
            np.testing.assert_allclose(dc, dc0, rtol=0, atol=1e-12)
    assert checked >= 10


def _unicycle() -> tuple[ek.Problem, list]:
    cons = [ek.ControlBounds(-1.5, 1.5), ek.StateBounds("theta", -0.6, 0.6)]
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50, constraints=cons)
    return pr, resolve(cons, pr.model)


def test_least_distance_form_is_the_qp_by_daqp() -> None:
    """The step's QP in least-distance form (``H = L L'``, ``u = L' x + L^-1 f``): ``L^-1``
    whitens ``H``, the rows are ``A L^-T`` and ``r + A L^-T v``, and DAQP's solution of
    ``min ||u||^2 / 2`` mapped back is DAQP's solution of the QP itself, with the same
    multipliers; an ``H`` that is not positive definite, or so ill conditioned that the two
    forms' rounding would differ by more than the QP's own, is refused."""
    import daqp

    from endoik.kernels.qp import ldp_factor, ldp_rows, ldp_step, working_rows

    pr, cons = _unicycle()
    lr = linear_rows(pr, cons, 10)
    assert lr is not None
    rng = np.random.default_rng(11)
    s, solved = pr.s, 0
    for _ in range(12):
        c = 0.4 * rng.standard_normal(s)
        lr.evaluate(c)
        B0 = rng.standard_normal((s, s))
        H = B0 @ B0.T + 0.3 * np.eye(s)
        f = 3.0 * rng.standard_normal(s)
        ok, Li, v = ldp_factor(H, f)
        assert ok
        np.testing.assert_allclose(Li @ H @ Li.T, np.eye(s), rtol=0, atol=1e-10)
        np.testing.assert_allclose(np.linalg.solve(Li, v), f, rtol=0, atol=1e-10)
        _, _, at = _all_rows(lr, s)
        pick = rng.choice(len(at), size=min(40, len(at)), replace=False)
        wk, wj = at[pick, 0].astype(np.int64), at[pick, 1].astype(np.int64)
        n = wk.size
        A, r = np.empty((n, s)), np.empty(n)
        working_rows(lr.pack, lr.b, lr.G, lr.Mg, wk, wj, 0, n, A, r)
        Bl, rl = np.empty((n, s)), np.empty(n)
        ldp_rows(lr.pack, lr.b, lr.G, lr.Mg, wk, wj, 0, n, Li, v, Bl, rl)
        np.testing.assert_allclose(Bl, A @ Li.T, rtol=0, atol=1e-12)
        np.testing.assert_allclose(rl, r + Bl @ v, rtol=0, atol=1e-12)
        lower = np.full(n, -1e30)
        x, _, flag, info = daqp.solve(H, f, A, r, lower, np.zeros(n, np.int32),
                                      primal_tol=1e-12)
        u, _, flag_u, info_u = daqp.solve(np.eye(s), np.zeros(s), Bl, rl, lower,
                                          np.zeros(n, np.int32), primal_tol=1e-12)
        assert flag == flag_u
        if flag != 1:
            continue
        np.testing.assert_allclose(ldp_step(Li, v, np.asarray(u)), x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(info_u["lam"], info["lam"], rtol=0, atol=1e-8)
        solved += 1
    assert solved >= 6
    bad = np.eye(s)
    bad[0, 0] = -1.0
    assert not ldp_factor(bad, np.ones(s))[0]
    bad[0, 0] = 1e-8  # cond(H) = 1e8: L's diagonal spread 1e-4, below LDP_SPREAD
    assert not ldp_factor(bad, np.ones(s))[0]
    bad[0, 0] = 1e-4
    assert ldp_factor(bad, np.ones(s))[0]


def test_packed_rows_equal_the_families() -> None:
    pr, cons = _unicycle()
    lr = linear_rows(pr, cons, 10)
    assert lr is not None
    rng = np.random.default_rng(2)
    for _ in range(4):
        c = rng.standard_normal(pr.s)
        top, at = lr.evaluate(c)
        vals, ats = lr.bc.check(c)
        np.testing.assert_allclose(top, vals, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(np.isnan(at), np.isnan(ats))
        rows = lr.bc.rows(c, 1e300)  # every row
        kind = lr.pack[0]
        for g, mg, k, t in zip(rows.g, rows.margin, rows.comp, rows.t, strict=True):
            grid = lr.pack[8] if kind[k] == 0 else lr.pack[18]
            j = int(np.argmin(np.abs(grid - t)))
            assert abs(lr.G[k, j] - g) <= 1e-12 and abs(lr.Mg[k, j] - mg) <= 1e-12


def test_largest_rows_are_the_families_largest_rows_and_their_gradients() -> None:
    """What SLSQP reads on the compiled path: per component the largest row value at the
    samples (no margin) and its gradient, against every row of the families; the gradient
    also against central differences of the row values (the rows are linear in c)."""
    pr, cons = _unicycle()
    lr = linear_rows(pr, cons, 10)
    assert lr is not None
    rng = np.random.default_rng(5)
    for _ in range(3):
        c = rng.standard_normal(pr.s)
        g, G = lr.largest_rows(c)
        rows = lr.bc.rows(c, 1e300)  # every row
        d = rng.standard_normal(pr.s) * 1e-3
        up, down = lr.bc.rows(c + d, 1e300), lr.bc.rows(c - d, 1e300)
        for k in range(len(lr.bc.labels)):
            mine = np.nonzero(rows.comp == k)[0]
            j = mine[int(np.argmax(rows.g[mine]))]
            assert abs(g[k] - rows.g[j]) <= 1e-12
            np.testing.assert_allclose(G[k], rows.G[j], rtol=0, atol=1e-12)
            # the same row (component, time) at c +- d: central differences of a linear row
            at = [np.nonzero((r.comp == k) & (r.t == rows.t[j]))[0][0] for r in (up, down)]
            assert abs((up.g[at[0]] - down.g[at[1]]) / 2 - G[k] @ d) <= 1e-12


def test_an_obstacle_is_not_linear() -> None:
    cons = [ek.Obstacle((0.6, 0.0), 0.3)]
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50, constraints=cons)
    assert linear_rows(pr, cons, 10) is None


def _both(pr: ek.Problem, yd: np.ndarray, c0: np.ndarray, monkeypatch: pytest.MonkeyPatch,
          **kw: object) -> tuple[ek.ConstrainedResult, ek.ConstrainedResult]:
    fast = ek.solve(pr, yd, c0, **kw)
    with monkeypatch.context() as mp:
        mp.setattr(constrained_module, "linear_run", lambda *a: None)
        slow = ek.solve(pr, yd, c0, **kw)
    return fast, slow


def test_arm_with_limits_agrees_with_the_general_path(monkeypatch: pytest.MonkeyPatch) -> None:
    pr = ek.Problem(planar_arm([1, 1, 1]), constraints=[ek.JointLimits(-1.2, 1.2)])
    rng = np.random.default_rng(0)
    c0 = np.full(3, 0.1)
    agreed = 0
    for _ in range(20):
        yd = planar_arm_point(rng)
        fast, slow = _both(pr, yd, c0, monkeypatch, kappa=0.05,
                           step=ek.AdaptiveStep(h0=1.0), max_iter=500)
        assert fast.status == slow.status
        if fast.status == ek.Status.CONVERGED:
            for res in (fast, slow):
                assert np.all(np.abs(res.c) <= 1.2 + 1e-9)
                assert np.linalg.norm(pr.kinematics(res.c) - yd) <= 1e-6
            agreed += 1
    assert agreed >= 10


def test_an_undecided_compiled_run_is_continued_where_it_stopped(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Targets out of the arm's reach within its limits: the compiled path stops undecided (a
    stall), the general path goes on from its point, and ends where the general path from the
    start ends (the same status, one iteration apart at most, c within 1e-8)."""
    pr = ek.Problem(planar_arm([1, 1, 1]), constraints=[ek.JointLimits(-1.2, 1.2)])
    rng = np.random.default_rng(0)
    c0 = np.full(3, 0.1)
    entered: list[np.ndarray] = []
    go_on = constrained_module.Iteration.go_on

    def spy(self: object, *args: object) -> None:
        entered.append(self.c.copy())  # type: ignore[attr-defined]
        go_on(self, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(constrained_module.Iteration, "go_on", spy)
    continued = 0
    for _ in range(12):
        a = np.cumsum(rng.uniform(-2.5, 2.5, 3))
        yd = np.array([np.cos(a).sum(), np.sin(a).sum()])
        before = len(entered)
        fast, slow = _both(pr, yd, c0, monkeypatch, kappa=0.05,
                           step=ek.AdaptiveStep(h0=1.0), max_iter=500)
        assert fast.status == slow.status
        if len(entered) > before:
            continued += 1
            assert not np.array_equal(entered[-1], c0)  # from the compiled run's point
            assert fast.status == ek.Status.LOCAL_MINIMUM
            assert abs(fast.iterations - slow.iterations) <= 1
            np.testing.assert_allclose(fast.c, slow.c, rtol=0, atol=1e-8)
    assert continued >= 6


def planar_arm_point(rng: np.random.Generator) -> np.ndarray:
    """A point of the 3R arm's workspace reached with joints within 1.5 (some need > 1.2)."""
    x = rng.uniform(-1.5, 1.5, 3)
    a = np.cumsum(x)
    return np.array([np.cos(a).sum(), np.sin(a).sum()])


def test_unicycle_motion_keeps_its_bounds_by_scipy(monkeypatch: pytest.MonkeyPatch) -> None:
    from scipy.integrate import solve_ivp

    pr, _ = _unicycle()
    rng = np.random.default_rng(4)
    c0 = np.zeros(pr.s)
    c0[pr.m * pr.b:] = 0.1
    checked = 0
    for _ in range(6):
        yd = pr.kinematics(0.6 * rng.standard_normal(pr.s))
        fast, slow = _both(pr, yd, c0, monkeypatch, kappa=0.05,
                           step=ek.AdaptiveStep(h0=1.0), max_iter=300)
        assert fast.status == slow.status
        if fast.status != ek.Status.CONVERGED:
            continue
        lam = fast.c[:pr.m * pr.b].reshape(pr.m, pr.b)
        ts = np.linspace(0.0, 1.0, 20001)
        u = pr.basis.values(ts) @ lam.T
        assert np.max(np.abs(u)) <= 1.5 + 1e-9
        def rhs(t: float, q: np.ndarray, lam: np.ndarray = lam) -> np.ndarray:
            v, w = lam @ pr.basis.values(np.array([t]))[0]
            return np.array([np.cos(q[2]) * v, np.sin(q[2]) * v, w])

        sol = solve_ivp(rhs, (0.0, 1.0), pr.q0, method="DOP853", rtol=1e-11, atol=1e-12,
                        dense_output=True)
        assert np.max(np.abs(sol.sol(ts)[2])) <= 0.6 + 1e-7
        assert np.linalg.norm(fast.error) <= 1e-6
        checked += 1
    assert checked >= 1


def test_sampled_max_and_a_lazy_evaluation_made_exact() -> None:
    """``sampled_max`` is the largest of the families' own rows at the samples; an exact
    evaluation at the ``c`` of a lazy one equals a fresh exact evaluation, bit for bit."""
    pr, cons = _unicycle()
    lr = linear_rows(pr, cons, 10)
    assert lr is not None
    rng = np.random.default_rng(5)
    for scale in (0.05, 0.3, 1.0, 3.0):
        c = scale * rng.standard_normal(pr.s)
        rows = lr.bc.rows(c, 1e300)  # every row, at the samples
        assert lr.sampled_max(c) == pytest.approx(float(np.max(rows.g)), abs=1e-12)
        top, at = (x.copy() for x in lr.evaluate(c))
        lr.sampled_max(c)  # the kept rows dropped: the next evaluations compute again
        lr.evaluate(c, exact=False)
        top2, at2 = lr.evaluate(c)
        np.testing.assert_array_equal(top2, top)
        np.testing.assert_array_equal(at2, at)


def test_solve_unless_is_solve_or_none() -> None:
    """``solve_unless``: the plain solve bit for bit where the loop's run is not rejected,
    None where it is (asked once, after the loop)."""
    from endoik.solver.options import Options
    from endoik.solver.solver import solve_unless

    pr, _ = _unicycle()
    free = pr._unconstrained()
    yd = pr.target(pr.kinematics(0.5 * np.ones(pr.s)))
    c0 = np.full(pr.s, 0.1)
    opts = Options(inverse=ek.SRI(0.05), step=ek.AdaptiveStep(h0=1.0), max_iter=300)
    asked: list[ek.Status] = []
    kept = solve_unless(free, yd, c0, opts, lambda run: asked.append(run.status) or False)
    plain = ek.solve(free, yd, c0, options=opts)
    assert kept is not None and asked == [ek.Status.CONVERGED]
    assert kept.status == plain.status and kept.iterations == plain.iterations
    np.testing.assert_array_equal(kept.c, plain.c)
    assert kept.discretisation_error == plain.discretisation_error
    assert solve_unless(free, yd, c0, opts, lambda run: True) is None


def test_tiago_with_its_limits_on_the_compiled_path() -> None:
    """TIAGo's pose task under its joint and velocity limits: the compiled task error is the
    NumPy formulas' (to rounding), and a target whose plain motion breaks the limits ends
    converged with every limit holding along the motion by the families' own check and the
    pose reached by the motion integrated independently (the verification's DOP853)."""
    from endoik.kernels.qp import task_step
    from endoik.solver.verify import integrated

    pr = ek.Problem(ek.models.get("tiago"), T=2.0)
    c0 = pr.default_start()
    rng = np.random.default_rng(3)
    for _ in range(3):
        c = c0 + 0.5 * rng.standard_normal(pr.s)
        yd = pr.target(pr.kinematics(c0 + 0.5 * rng.standard_normal(pr.s)))
        _, raw, J = pr.engine.forward(c, True)
        e_ref, Ey = pr.task.error_and_jacobian(raw, yd)
        e = np.empty(pr.dim)
        Je = task_step(pr.task.spec, pr.task.weights, raw, yd, J, e)
        np.testing.assert_allclose(e, e_ref, rtol=0, atol=1e-14)
        np.testing.assert_allclose(Je, Ey @ J, rtol=0, atol=1e-12)
    kw = dict(inverse=ek.SRI(1e-3), step=ek.AdaptiveStep(h0=1.0, h_max=1.0), tol=1e-6,
              max_iter=200)
    target = pr.kinematics(c0 + 0.5 * rng.standard_normal(pr.s))
    free = ek.solve(pr._unconstrained(), target, c0, **kw)
    cons = resolve(list(pr.constraints), pr.model)
    assert free.converged and np.max(ek.constraints.bind(pr, cons).check(free.c)[0]) > 1e-2
    res = ek.solve(pr, target, c0, **kw)
    assert res.status == ek.Status.CONVERGED, res.message
    assert np.max(ek.constraints.bind(pr, cons).check(res.c)[0]) <= 1e-9
    err, margin, _ = integrated(pr, res.c[None, :], pr.target(target)[None, :], 1e-6)
    assert err[0] + margin[0] <= 1e-6


def test_report_made_when_read_equals_the_families_check() -> None:
    """On the compiled path the report of a converged TIAGo solve is made when first read:
    its entries are those of the families' own check at ``c`` (to rounding), what the
    status and binding read of it (active, violated) is decided at solve time, and it
    pickles as the tuple it reads as."""
    import pickle

    from endoik._lazy import LazySequence

    pr = ek.Problem(ek.models.get("tiago"), T=2.0)
    c0 = pr.default_start()
    rng = np.random.default_rng(3)
    kw = dict(inverse=ek.SRI(1e-3), step=ek.AdaptiveStep(h0=1.0, h_max=1.0), tol=1e-6,
              max_iter=200)
    cons = resolve(list(pr.constraints), pr.model)
    bc = ek.constraints.bind(pr, cons)
    lazy = 0
    for _ in range(2):  # two targets the compiled path converges (the next two: minima)
        target = pr.kinematics(c0 + 0.5 * rng.standard_normal(pr.s))
        res = ek.solve(pr, target, c0, **kw)
        assert res.status == ek.Status.CONVERGED, res.message
        lazy += isinstance(res.report, LazySequence)
        ek.solve(pr, pr.kinematics(c0), c0, **kw)  # the kept rows now hold another c
        vals, ats = bc.check(res.c)
        assert len(res.report) == len(vals) == len(bc.labels)
        for entry, v, t, label in zip(res.report, vals, ats, bc.labels, strict=True):
            assert entry["label"] == label
            assert entry["max"] == pytest.approx(float(v), abs=1e-12)
            assert (entry["at"] is None) == (not np.isfinite(t))
            assert entry["active"] == bool(v > -constrained_module.ACTIVE_TOL)
        names = {b.split(" (")[0] for b in res.binding}
        assert names == {e["label"] for e in res.report if e["active"]}
        again = pickle.loads(pickle.dumps(res.report))
        assert isinstance(again, tuple) and again == res.report
    assert lazy == 2


def test_lazy_sequence_builds_once_and_reads_as_a_tuple() -> None:
    from endoik._lazy import LazySequence

    calls: list[int] = []

    def build() -> tuple[int, ...]:
        calls.append(1)
        return (3, 1, 2)

    seq = LazySequence(3, build)
    assert len(seq) == 3 and not calls
    assert list(seq) == [3, 1, 2] and seq[1] == 1 and seq[-1] == 2 and seq[:2] == (3, 1)
    assert seq == (3, 1, 2) and seq == [3, 1, 2] and seq != (3, 1) and repr(seq) == "(3, 1, 2)"
    assert len(calls) == 1
    with pytest.raises(RuntimeError, match="declared 4"):
        list(LazySequence(4, build))


def test_far_bounds_hold_and_the_step_does_not_depend_on_them() -> None:
    """A component ``evaluate(exact=False)`` leaves lazy holds by its bound: the bound is below
    zero and above its exact largest value along the motion, and each of its block bounds is
    above the exact ``g + margin`` of the block's samples. The step taken on such an
    evaluation is the step taken on the exact one, bit for bit."""
    from endoik.constraints.linear import BLOCK

    for pr, cons, scales in (_tiago(), (*_unicycle(), (0.05, 0.3, 1.0))):
        lr = linear_rows(pr, cons, 10)
        assert lr is not None
        rng = np.random.default_rng(11)
        seen = stepped = 0
        for scale in scales:
            c = (pr.default_start() if pr.model.robot is not None else 0.0) + \
                scale * rng.standard_normal(pr.s)
            lr.sampled_max(c)  # the kept rows dropped
            top, _ = lr.evaluate(c, exact=False)
            lazy, top, Bmax = lr.lazy.copy(), top.copy(), lr.Bmax.copy()
            B = rng.standard_normal((pr.s, pr.s))
            H = B @ B.T + 0.5 * np.eye(pr.s)
            f = 10.0 * scale * rng.standard_normal(pr.s)
            dc0 = -np.linalg.solve(H, f)
            lr.warm_k, lr.warm_j = np.zeros(0, np.int64), np.zeros(0, np.int64)
            first = lr.step(H, f, dc0, c)
            lr.sampled_max(c)
            exact, _ = lr.evaluate(c)
            lr.warm_k, lr.warm_j = np.zeros(0, np.int64), np.zeros(0, np.int64)
            second = lr.step(H, f, dc0, c)
            assert first[0] == second[0]
            stepped += first[0] == QP_OK and first[2].size > 0
            for a, b in zip(first[1:], second[1:], strict=True):
                np.testing.assert_array_equal(a, b)
            sizes = [lr.pack[6].shape[1] if kd == 0 else lr.pack[11].shape[1] if kd == 1
                     else 1 for kd in lr.pack[0]]
            for k in np.flatnonzero(lazy):
                assert exact[k] <= top[k] < 0.0
                v = lr.G[k, :sizes[k]] + lr.Mg[k, :sizes[k]]
                for blk in range(-(-sizes[k] // BLOCK)):
                    assert np.max(v[blk * BLOCK:(blk + 1) * BLOCK]) <= Bmax[k, blk]
                seen += 1
        assert seen >= 5 and stepped >= 1


def _tiago() -> tuple[ek.Problem, list, tuple[float, ...]]:
    pr = ek.Problem(ek.models.get("tiago"), T=2.0)
    return pr, resolve(list(pr.constraints), pr.model), (0.1, 0.3, 0.6)
