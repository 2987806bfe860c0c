"""The speeds behind the between-sample margins are bounds: on dense samples of random motions
(integrated by SciPy's DOP853 from SymPy's G, none of endoik's kernels), no posture leaves its
interval's Picard box, no state moves faster than :meth:`Speed.rates` allows, no point of
``Model.points`` faster than :meth:`Speed.point_speed`, and no point of a collision body
(random points of its bounding sphere, moved by the body's pose, differenced in time) faster
than the geometry's bound (TIAGo on a unicycle with a prismatic torso, the UR5 on a car, the
planar 2R arm on a unicycle with its capsules).
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import endoik as ek
from endoik.constraints import PointFunctions, Speed, bind
from endoik.constraints.enclosure import Enclosure
from endoik.geometry import Collision, Scene
from endoik.geometry.capsules import CapsuleGeometry
from endoik.models import unicycle_2r

INTERVALS = 12
DENSE = 40  # samples inside each interval


def _motion(pr: ek.Problem, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples ``t`` (INTERVALS+1,), dense times (INTERVALS, DENSE) and the postures at both,
    with the controls at the dense times."""
    model = pr.model
    Gf = sp.lambdify(list(model.q), model.G.subs(model.params), "numpy")
    L = lam.reshape(pr.m, pr.b)

    def rhs(t: float, q: np.ndarray) -> np.ndarray:
        return np.asarray(Gf(*q), float) @ (L @ pr.basis.values(np.array([t]))[0])

    t = np.linspace(0.0, pr.T, INTERVALS + 1)
    frac = np.linspace(0.0, 1.0, DENSE)
    td = t[:-1, None] + np.diff(t)[:, None] * frac[None, :]
    allt = np.unique(np.concatenate([t, td.ravel()]))
    sol = solve_ivp(rhs, (0.0, pr.T), pr.q0, t_eval=allt, rtol=1e-11, atol=1e-12,
                    method="DOP853", dense_output=True)
    assert sol.success
    return t, td, sol.sol


def _cases() -> list[tuple[str, ek.Problem, float]]:
    return [("tiago", ek.Problem(ek.models.get("tiago"), ek.Basis.fourier(2, T=2.0), steps=20,
                                 velocity=False), 0.6),
            ("ur5-car", ek.Problem(ek.models.get("ur5-car"), ek.Basis.fourier(2, T=2.0),
                                   steps=20, velocity=False), 0.4),
            ("unicycle-2r", ek.Problem(unicycle_2r(), ek.Basis.fourier(2, T=1.0), steps=20),
             1.5)]


# TIAGo's case in the full suite only (the fast tier keeps the UR5 car's and the arm's)
@pytest.fixture(scope="module", ids=lambda c: c[0], params=[
    pytest.param(c, marks=pytest.mark.slow) if c[0] == "tiago" else c for c in _cases()])
def case(request: pytest.FixtureRequest) -> tuple[str, ek.Problem, float]:
    return request.param


@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow),
                                  pytest.param(2, marks=pytest.mark.slow)])
def test_speed_bounds_hold_on_dense_samples(case: tuple[str, ek.Problem, float],
                                            seed: int) -> None:
    name, pr, scale = case
    rng = np.random.default_rng(seed)
    lam = scale * rng.normal(size=pr.m * pr.b)
    model = pr.model
    t, td, sol = _motion(pr, lam)
    q = sol(t).T
    speed = Speed(pr, t)
    rates = speed.rates(q, lam)
    assert rates is not None
    Gf = sp.lambdify(list(model.q), model.G.subs(model.params), "numpy")
    L = lam.reshape(pr.m, pr.b)
    x = np.zeros(pr.p)
    pts = {k: PointFunctions(model, sp.Matrix(v).reshape(len(v), 1))
           for k, v in (model.points or {}).items()}
    pbound = {k: speed.point_speed(rates, f, x) for k, f in pts.items()}
    state = rates.state()
    for k in range(INTERVALS):
        qd = sol(td[k]).T
        assert np.all(qd >= rates.lo[k] - 1e-9) and np.all(qd <= rates.hi[k] + 1e-9)
        u = pr.basis.values(td[k]) @ L.T  # (DENSE, m)
        qdot = np.array([np.asarray(Gf(*qq), float) @ uu for qq, uu in zip(qd, u, strict=True)])
        assert np.all(np.abs(qdot) <= state[k] + 1e-9)
        for key, f in pts.items():
            _, Dq, _ = f(qd, x)
            v = np.linalg.norm(np.einsum("jda,ja->jd", Dq, qdot), axis=1)
            assert v.max() <= pbound[key][k] + 1e-9, (name, key, k, v.max(), pbound[key][k])


@pytest.mark.parametrize("seed", [0, 1])
def test_collision_body_speeds_are_bounds(case: tuple[str, ek.Problem, float],
                                          seed: int) -> None:
    """Every point of every body (200 random points of each bounding sphere, fixed to the
    body) moves no faster than the bound on its interval (central differences on the dense
    samples, step 1e-6 s)."""
    name, pr, scale = case
    rng = np.random.default_rng(10 + seed)
    lam = scale * rng.normal(size=pr.m * pr.b)
    t, td, sol = _motion(pr, lam)
    fam = bind(pr, [Collision(Scene())], factor=1).families[0]
    speed = Speed(pr, t)
    rates = speed.rates(sol(t).T, lam)
    assert rates is not None
    x = np.zeros(pr.p)
    gains = fam.bound.speeds(speed, rates, x, fam.bound.evaluate(sol(t).T, x))
    bound = np.einsum("kbm,km->kb", gains, rates.umax)  # (INTERVALS, B)
    B = bound.shape[1]
    h = 1e-6
    for k in range(INTERVALS):
        tt = np.clip(td[k], h, pr.T - h)
        pp = fam.bound.evaluate(sol(tt + h).T, x)
        pm = fam.bound.evaluate(sol(tt - h).T, x)
        for b in range(B):
            v = _point_speeds(fam.geo, pp, pm, b, rng) / (2 * h)
            assert v.max() <= bound[k, b] * (1 + 1e-6) + 1e-6, (name, fam.geo.names[b], k)


def _point_speeds(geo: object, pp: object, pm: object, b: int, rng: np.random.Generator
                  ) -> np.ndarray:
    """How far 200 points of body ``b`` move between the poses ``pm`` and ``pp``: for a rigid
    body, random points of its bounding sphere fixed to it; for a capsule (a segment grown by
    its radius, whose distances change no faster than the segment moves), points of its
    segment."""
    if isinstance(geo, CapsuleGeometry):
        a, e = geo.ends[0][b], geo.ends[1][b]
        s = rng.random(200)[None, :, None]
        wp = (1 - s) * pp.P[:, a, None] + s * pp.P[:, e, None]
        wm = (1 - s) * pm.P[:, a, None] + s * pm.P[:, e, None]
        return np.linalg.norm(wp - wm, axis=2)
    r = geo.radii[b]
    dirs = rng.normal(size=(200, 3))
    offs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True) * \
        (r * rng.random((200, 1)) ** (1 / 3))
    cen = pp.centres()
    # the same body-fixed points at both times: the centre's offset in the body frame
    c_loc = np.einsum("nji,nj->ni", pp.R[:, b], cen[:, b] - pp.p[:, b])
    loc = c_loc[:, None, :] + offs[None]  # (DENSE, 200, 3)
    wp = pp.p[:, b, None] + np.einsum("nij,nkj->nki", pp.R[:, b], loc)
    wm = pm.p[:, b, None] + np.einsum("nij,nkj->nki", pm.R[:, b], loc)
    return np.linalg.norm(wp - wm, axis=2)


def test_enclosures_contain_the_values_on_their_boxes() -> None:
    """Random boxes: every value of each expression at random points of the box lies in its
    enclosure (sums, products, powers, sin, cos, tan, sqrt)."""
    a, b = sp.symbols("a b", real=True)
    exprs = [sp.sin(a) * b + b ** 2, sp.tan(a) / 3, sp.sqrt(b ** 2 + 1) * sp.cos(a - b),
             a ** 3 - 2 * a * b, 1 / (b ** 2 + 1)]
    enc = Enclosure([a, b], exprs)
    f = sp.lambdify([a, b], exprs, "numpy")
    rng = np.random.default_rng(3)
    lo = 3 * rng.normal(size=(300, 2))
    hi = lo + 4 * rng.random((300, 2))
    elo, ehi = enc(lo, hi)
    for k in range(300):
        p = lo[k] + rng.random((500, 2)) * (hi[k] - lo[k])
        vals = np.array([np.broadcast_to(np.asarray(v, float), (500,))
                         for v in f(p[:, 0], p[:, 1])]).T
        assert np.all(vals >= elo[k]) and np.all(vals <= ehi[k])


def test_an_enclosure_rebuilt_from_its_plan_gives_the_same_bounds() -> None:
    """An enclosure's plan, through JSON, rebuilds it without SymPy: the same bounds, bit for
    bit, on random boxes (every operation a plan holds); a malformed plan is refused."""
    import json

    from endoik.constraints.enclosure import UnsupportedError

    a, b = sp.symbols("a b", real=True)
    exprs = [sp.sin(a) * b + b ** 2, sp.tan(a) / 3, sp.sqrt(b ** 2 + 1) * sp.cos(a - b),
             sp.exp(a) - sp.atan(b), sp.Abs(a * b) + sp.pi, 1 / (b ** 2 + 1), sp.Integer(2)]
    enc = Enclosure([a, b], exprs)
    again = Enclosure.from_plan(json.loads(json.dumps(enc.plan)))
    rng = np.random.default_rng(5)
    lo = 3 * rng.normal(size=(200, 2))
    hi = lo + 4 * rng.random((200, 2)) * rng.integers(0, 2, (200, 1))
    for x, y in zip(enc(lo, hi), again(lo, hi), strict=True):
        assert np.array_equal(x, y, equal_nan=True)
    assert np.array_equal(enc.constants()[1], again.constants()[1], equal_nan=True)
    for bad in ({"variables": 1, "subs": [], "outs": [["cosh", ["v", 0]]]},
                {"variables": 1, "subs": [], "outs": [["+"]]}, {"outs": []},
                {"variables": 1, "subs": [], "outs": [["v", 1]]}):
        with pytest.raises(UnsupportedError):
            Enclosure.from_plan(bad)


@pytest.mark.parametrize("name", ["unicycle", "kinematic-car", "chained-form", "unicycle-3r"])
def test_a_models_rates_from_its_record_are_those_from_sympy(name: str) -> None:
    """What the speed bounds read of ``G`` (its values, enclosure and constant entries), from
    the record a recalled model carries, is what SymPy's ``G`` gives, bit for bit."""
    from endoik.constraints.rates import _from_record, _from_sympy, rates_record

    model = ek.models.get(name)
    record = rates_record(model)
    assert record is not None
    usual, again = _from_sympy(model)[0], _from_record(model, record)
    assert again is not None and again.constants == usual.constants
    G = sp.Matrix(model.G).subs(model.params)
    assert usual.constants == [None if e.free_symbols else float(e) for e in G]
    rng = np.random.default_rng(1)
    q = rng.uniform(-3, 3, (50, model.n))
    assert np.array_equal(again.call(50, *q.T), usual.call(50, *q.T))
    f = sp.lambdify(list(model.q), list(G), "numpy")
    want = np.array([np.broadcast_to(np.asarray(v, float), (50,)) for v in f(*q.T)]).T
    assert np.array_equal(usual.call(50, *q.T), want)
    assert usual.enc is not None and again.enc is not None
    for x, y in zip(usual.enc(q - 0.5, q + 0.5), again.enc(q - 0.5, q + 0.5), strict=True):
        assert np.array_equal(x, y)


def test_a_user_function_of_the_motion_is_labelled_an_estimate() -> None:
    """A function of the motion without a state's or a point's structure gets the estimate
    of Speed.slopes, and its label says so."""
    from endoik.constraints import ESTIMATE
    from endoik.constraints.states import MotionFunctions

    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=10)
    bc = bind(pr, [])
    fam = MotionFunctions(0, pr.s, pr.m * pr.b, [("mine", lambda q, x: (
        q[:, 0] ** 2, np.column_stack([2 * q[:, 0], np.zeros((q.shape[0], pr.n - 1))]),
        np.zeros((q.shape[0], pr.p))))], bc.speed())
    assert fam.labels == ["mine" + ESTIMATE]
