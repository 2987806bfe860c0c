"""Independent peers for the constrained solves: the true motion by SciPy, and the same NLP in
CasADi solved by IPOPT.

``min ||c - c_ref||_W^2`` s.t. ``K(c) = y_d`` (the problem's RK4 map, rebuilt in CasADi from the
model's SymPy ``G`` and ``k``: no endoik kernel is used) and the constraints on a check grid
``factor`` times finer than the RK4 grid (controls ``u = P(t) lambda``, states and points of
the motion by a second RK4 chain on that grid). Used by the tests and by
``benchmarks/bench_constraints.py``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

import endoik as ek
from endoik.constraints import ControlBounds, JointLimits, Obstacle, StateBounds


class TrueMotion:
    """The motion of ``c`` by ``solve_ivp`` (DOP853, rtol 1e-11) on a grid ``finer`` times
    finer than the RK4 grid: ``t``, ``q``, ``u``, ``x`` and the end point ``y_T``; G, k and the
    basis functions are lambdified from SymPy (no endoik kernel)."""

    def __init__(self, pr: ek.Problem, c: np.ndarray, finer: int = 20) -> None:
        model = pr.model
        prm = dict(model.params)
        lam, self.x = pr.split(c)
        self.t = np.linspace(0.0, pr.T, finer * pr.steps + 1) if pr.n else np.zeros(1)
        tt = sp.Symbol("t", real=True)
        if pr.n:
            funcs = [f.subs({f.free_symbols.pop(): tt}) if f.free_symbols else f
                     for f in pr.basis.functions]
            phi = sp.lambdify(tt, funcs, "numpy")
            Gf = sp.lambdify(list(model.q), model.G.subs(prm), "numpy")
            L = lam.reshape(pr.m, pr.b)
            self.u_of = lambda t: L @ np.array(phi(t), dtype=float).reshape(-1)
            sol = solve_ivp(lambda t, q: np.asarray(Gf(*q), dtype=float) @ self.u_of(t),
                            (0.0, pr.T), pr.q0, t_eval=self.t, rtol=1e-11, atol=1e-12,
                            method="DOP853")
            assert sol.success
            self.q = sol.y.T
            self.u = np.array([self.u_of(t) for t in self.t])
        else:
            self.q = np.zeros((1, 0))
            self.u = np.zeros((1, 0))
        kf = sp.lambdify([*model.q, *model.x], list(model.k.subs(prm)), "numpy")
        self.y_T = np.array(kf(*self.q[-1], *self.x), dtype=float)
        self.k_of = kf


def _casadi_fn(ca: Any, args: list[sp.Symbol], exprs: list[sp.Expr]) -> Any:
    names = {"sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "sqrt": ca.sqrt, "exp": ca.exp,
             "log": ca.log, "atan2": ca.atan2, "Abs": ca.fabs, "pi": math.pi}
    return sp.lambdify(args, exprs, modules=[names, "math"])


def _point(model: ek.Model, on: str, d: int) -> sp.Matrix:
    points = dict(getattr(model, "points", None) or {})
    if on in points:
        return sp.Matrix(points[on])
    if points:
        return sp.Matrix(list(points.values())[0 if on == "platform" else -1])
    return sp.Matrix(model.q[:d]) if on == "platform" else sp.Matrix(model.k[:d, 0])


class CasadiNLP:
    """The NLP of one problem, target-independent (``y_d`` is a parameter)."""

    def __init__(self, problem: ek.Problem, constraints: list[Any], *, ref: Any = None,
                 weight: Any = None, factor: int = 10) -> None:
        import casadi as ca

        self.ca = ca
        pr = problem
        model = pr.model
        self.pr = pr
        s, n, m, b, p = pr.s, pr.n, pr.m, pr.b, pr.p
        mb = m * b
        prm = {sym: val for sym, val in model.params.items()}
        G = model.G.subs(prm) if n else None
        k = model.k.subs(prm)
        qs, xs = list(model.q), list(model.x)
        f_G = _casadi_fn(ca, qs, list(G)) if n else None
        f_k = _casadi_fn(ca, qs + xs, list(k))
        c = ca.MX.sym("c", s)
        lam, x = c[:mb], c[mb:]

        def rk4_chain(tab1: np.ndarray, tab2: np.ndarray, tab4: np.ndarray, ht: float) -> Any:
            """All postures (n, N+1) of the RK4 chain with these tabulated basis values."""
            qq = ca.SX.sym("q", n)
            ll = ca.SX.sym("l", mb)
            t1, t2, t4 = (ca.SX.sym(nm, b) for nm in ("t1", "t2", "t4"))

            def f(qv: Any, tab: Any) -> Any:
                u = [ca.dot(ll[i * b:(i + 1) * b], tab) for i in range(m)]
                Gv = f_G(*[qv[a] for a in range(n)])
                return ca.vertcat(*[sum(Gv[a * m + i] * u[i] for i in range(m))
                                    for a in range(n)])

            k1 = f(qq, t1)
            k2 = f(qq + 0.5 * ht * k1, t2)
            k3 = f(qq + 0.5 * ht * k2, t2)
            k4 = f(qq + ht * k3, t4)
            step = ca.Function("step", [qq, ll, t1, t2, t4],
                               [qq + ht / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)])
            N = tab1.shape[0]
            acc = step.mapaccum("chain", N)
            Q = acc(ca.DM(pr.q0), ca.repmat(lam, 1, N), ca.DM(tab1.T), ca.DM(tab2.T),
                    ca.DM(tab4.T))
            return ca.horzcat(ca.DM(pr.q0), Q)

        if n:
            Q = rk4_chain(pr.tab1, pr.tab2, pr.tab4, pr.ht)
            qT = Q[:, -1]
        else:
            qT = ca.MX(0, 1)
        y = ca.vertcat(*f_k(*([qT[a] for a in range(n)] + [x[j] for j in range(p)])))
        self.K = ca.Function("K", [c], [y])
        g_list: list[Any] = []
        lo: list[np.ndarray] = []
        hi: list[np.ndarray] = []
        fine = None
        if n and any(isinstance(cn, (StateBounds, Obstacle)) or
                     (isinstance(cn, JointLimits) and cn.joints and
                      any(j in map(str, qs) for j in cn.joints)) for cn in constraints):
            fine = ek.Problem(model, pr.basis, q0=pr.q0, steps=factor * pr.steps)
            QF = rk4_chain(fine.tab1, fine.tab2, fine.tab4, fine.ht)
        for cn in constraints:
            if isinstance(cn, ControlBounds):
                ts = np.linspace(0.0, pr.T, factor * pr.steps + 1)
                P = pr.basis.values(ts)
                lo_b = np.broadcast_to(np.array(cn.lower, dtype=float), (m,))
                hi_b = np.broadcast_to(np.array(cn.upper, dtype=float), (m,))
                for i in range(m):
                    g_list.append(ca.mtimes(ca.DM(P), lam[i * b:(i + 1) * b]))
                    lo.append(np.full(ts.size, lo_b[i]))
                    hi.append(np.full(ts.size, hi_b[i]))
            elif isinstance(cn, JointLimits):
                names = list(cn.joints) if cn.joints is not None else list(map(str, xs))
                lo_b = np.broadcast_to(np.array(cn.lower, dtype=float), (len(names),))
                hi_b = np.broadcast_to(np.array(cn.upper, dtype=float), (len(names),))
                for j, name in enumerate(names):
                    if name in map(str, xs):
                        g_list.append(x[list(map(str, xs)).index(name)])
                        lo.append(np.array([lo_b[j]]))
                        hi.append(np.array([hi_b[j]]))
                    else:
                        a = list(map(str, qs)).index(name)
                        g_list.append(QF[a, :].T)
                        lo.append(np.full(QF.shape[1], lo_b[j]))
                        hi.append(np.full(QF.shape[1], hi_b[j]))
            elif isinstance(cn, StateBounds):
                a = cn.state if isinstance(cn.state, int) else list(map(str, qs)).index(cn.state)
                g_list.append(QF[a, :].T)
                lo.append(np.full(QF.shape[1], cn.lower))
                hi.append(np.full(QF.shape[1], cn.upper))
            elif isinstance(cn, Obstacle):
                center = np.array(cn.center)
                pt = _point(model, cn.on, center.size).subs(prm)
                f_p = _casadi_fn(ca, qs + xs, list(pt))
                N1 = QF.shape[1] if fine is not None else 1
                d2 = []
                for j in range(N1):
                    qj = [QF[a, j] for a in range(n)] if n else []
                    pv = f_p(*(qj + [x[jj] for jj in range(p)]))
                    d2.append(sum((pv[i] - center[i]) ** 2 for i in range(center.size)))
                g_list.append(ca.vertcat(*d2))
                lo.append(np.full(N1, cn.radius ** 2))
                hi.append(np.full(N1, np.inf))
        self.G = ca.Function("g", [c], [ca.vertcat(*g_list)]) if g_list else None
        yd = ca.MX.sym("yd", pr.r)
        ref_v = np.zeros(s) if ref is None else np.asarray(ref, dtype=float)
        W = np.asarray(pr.M if weight is None else weight, dtype=float)
        z = c - ca.DM(ref_v)
        obj = ca.mtimes([z.T, ca.DM(W), z])
        g_all = ca.vertcat(y - yd, *g_list)
        self.lbg = np.concatenate([np.zeros(pr.r), *lo]) if lo else np.zeros(pr.r)
        self.ubg = np.concatenate([np.zeros(pr.r), *hi]) if hi else np.zeros(pr.r)
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-12,
                "ipopt.constr_viol_tol": 1e-10, "ipopt.max_iter": 3000,
                "ipopt.sb": "yes", "expand": True}
        self.solver = ca.nlpsol("peer", "ipopt", {"x": c, "p": yd, "f": obj, "g": g_all}, opts)

    def solve(self, target: Any, c0: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """IPOPT from ``c0``: the minimiser and ``{"success", "iterations", "status"}``."""
        sol = self.solver(x0=np.asarray(c0, dtype=float), p=np.asarray(target, dtype=float),
                          lbg=self.lbg, ubg=self.ubg)
        st = self.solver.stats()
        return np.array(sol["x"]).ravel(), {"success": bool(st["success"]),
                                            "iterations": int(st["iter_count"]),
                                            "status": st["return_status"]}


def max_violation(pr: ek.Problem, constraints: list[Any], mo: TrueMotion) -> float:
    """The largest ``g`` (> 0: violated) of ``constraints`` along the true motion ``mo``."""
    model = pr.model
    qs, xs = [str(a) for a in model.q], [str(a) for a in model.x]
    worst = -math.inf
    for cn in constraints:
        if isinstance(cn, ControlBounds):
            lo = np.broadcast_to(np.array(cn.lower, dtype=float), (pr.m,))
            hi = np.broadcast_to(np.array(cn.upper, dtype=float), (pr.m,))
            worst = max(worst, float(np.max(mo.u - hi)), float(np.max(lo - mo.u)))
        elif isinstance(cn, (JointLimits, StateBounds)):
            if isinstance(cn, StateBounds):
                names = [cn.state if isinstance(cn.state, str) else qs[cn.state]]
            else:
                names = list(cn.joints) if cn.joints is not None else xs
            lo = np.broadcast_to(np.array(cn.lower, dtype=float), (len(names),))
            hi = np.broadcast_to(np.array(cn.upper, dtype=float), (len(names),))
            for j, name in enumerate(names):
                val = mo.x[xs.index(name)] if name in xs else mo.q[:, qs.index(name)]
                worst = max(worst, float(np.max(val - hi[j])), float(np.max(lo[j] - val)))
        elif isinstance(cn, Obstacle):
            center = np.array(cn.center)
            pt = _point(model, cn.on, center.size).subs(dict(model.params))
            f = sp.lambdify([*model.q, *model.x], list(pt), "numpy")
            P = np.array([np.broadcast_to(np.asarray(val, dtype=float), (mo.q.shape[0],))
                          for val in f(*mo.q.T, *mo.x)]).T
            worst = max(worst, float(cn.radius - np.min(np.linalg.norm(P - center, axis=1))))
    return worst
