"""The constraints that are linear in ``c``, packed for the compiled step of eq. (12).

Bounds on static joints (``x`` is part of ``c``), control bounds at the check times (``u(t) =
P(t) lambda``) and bounds on a posture whose rate row of ``G`` is constant (a driven arm
joint, ``q_a(t) = q_a(0) + sum_i G_ai int u_i``, on the check grid exactly the RK4
quadrature of the engine) have rows ``g(c) = A c - b`` with a fixed ``A``. :func:`linear_rows`
recognises a bound list made only of those and packs its rows for
:mod:`endoik.kernels.qp`; their values, between-sample margins and checks are the families'
own (:class:`~endoik.constraints.control_bounds.ControlRows`,
:class:`~endoik.constraints.states.MotionFunctions` with the margins of
:class:`~endoik.constraints.speed.Speed`, :class:`~endoik.constraints.joint_limits.StaticJoints`),
computed in compiled code.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik._kept import kept_with
from endoik.constraints.base import Array
from endoik.constraints.bound import BoundConstraints
from endoik.constraints.control_bounds import ControlRows
from endoik.constraints.joint_limits import StaticJoints
from endoik.constraints.states import MotionFunctions

__all__ = ["LinearRows", "linear_rows"]

#: The largest working set of the compiled step's QP.
CAPACITY = 512
#: The samples per block of the rows' screen (:func:`endoik.kernels.qp.screen`).
BLOCK = 16



class LinearRows:
    """The rows of a bound list linear in ``c``, packed (see :mod:`endoik.kernels.qp`).

    Parameters
    ----------
    bc : BoundConstraints
        The bound list (every family linear).
    pack : tuple of ndarray
        The packed description.
    """

    def __init__(self, bc: BoundConstraints, pack: tuple[Array, ...]) -> None:
        self.bc = bc
        self.pack = pack
        pr = bc.problem
        self.b = int(pr.b) if pr.m else 0
        K = len(bc.labels)
        width = max(pack[6].shape[1], pack[11].shape[1], 1)
        self.G = np.zeros((K, width))
        self.Mg = np.zeros((K, width))
        self.Bmax = np.zeros((K, -(-width // BLOCK)))
        self.top_g = -np.inf
        self._at: Array | None = None
        self.lazy = np.zeros(K, np.bool_)
        self.want = np.zeros(K, np.bool_)
        self.exact = True
        self.blocks = self._blocks()
        self.top = np.zeros(K)
        self.at = np.zeros(K)
        self.warm_k = np.zeros(0, np.int64)
        self.warm_j = np.zeros(0, np.int64)
        # the working set's QP rows (capacity, s), built by :meth:`_step`
        self._rows = np.empty((CAPACITY, int(pr.s)))
        self._rhs = np.empty(CAPACITY)

    def evaluate(self, c: Array, exact: bool = True,
                 floor: float = math.inf) -> tuple[Array, Array]:
        """The rows' values and margins at ``c`` (kept for :meth:`step`); returns the largest
        value of each component along the motion (a bound between samples) and where. With
        ``exact`` False a component that holds by a cheap bound (:func:`endoik.kernels.qp.far`)
        at most ``floor`` keeps that bound as its largest value (no place; marked in
        :attr:`lazy`, its rows' values and margins not computed): an upper bound, exact again
        where a step comes near it."""
        from endoik.kernels.qp import block_max, far, margins, values

        if self._at is not None and np.array_equal(c, self._at):
            if exact:
                self._refine(self.lazy.copy())  # the same c: only the bounded components
        else:
            if exact:
                values(c, self.pack, self.b, self.G)
                margins(c, self.pack, self.b, self.G, self.Mg, self.top, self.at)
                self.lazy[:] = False
                self.top_g = float(block_max(self.pack, self.G, self.Mg, BLOCK, self.Bmax,
                                             self.lazy))
            else:
                self.top_g = float(far(c, self.pack, self.b, self.blocks, self.G, self.Mg,
                                       self.top, self.at))
            self.exact = exact or not self.lazy.any()
            self._at = c.copy()
        if not self.exact and floor < math.inf:
            self._refine(self.lazy & (self.top > floor))
        return self.top, self.at

    def sampled_max(self, c: Array) -> float:
        """The largest row value at the samples at ``c`` (no margin): exact, and at most the
        largest value along the motion."""
        from endoik.kernels.qp import sampled_max, values

        self._at = None  # the rows kept are overwritten
        values(c, self.pack, self.b, self.G)
        return float(sampled_max(self.pack, self.G))

    def largest_rows(self, c: Array) -> tuple[Array, Array]:
        """Per component its largest row value at the samples at ``c`` (no margin) and that
        row's gradient, as :func:`endoik.solver.stationary.settle` reads the constraints (a
        posture bound's sample at t = 0 left out, as the families leave it out: no choice of
        ``c`` moves it).

        Parameters
        ----------
        c : ndarray, shape (s,)
            The configuration.

        Returns
        -------
        g : ndarray, shape (K,)
            The values.
        G : ndarray, shape (K, s)
            Their gradients.
        """
        from endoik.kernels.qp import gradient, values

        self._at = None  # the rows kept are overwritten
        values(c, self.pack, self.b, self.G)
        kind = self.pack[0]
        n = np.where(kind == 0, self.pack[6].shape[1], np.where(kind == 1,
                                                                 self.pack[11].shape[1], 1))
        g, G = np.empty(kind.size), np.zeros((kind.size, c.size))
        for k in range(kind.size):
            lo = 1 if kind[k] == 1 and n[k] > 1 else 0  # a posture's t = 0: fixed, no row
            j = lo + int(np.argmax(self.G[k, lo:n[k]]))
            g[k] = self.G[k, j]
            gradient(self.pack, k, j, self.b, c.size, G[k])
        return g, G

    def max_value(self) -> float:
        """The largest row value at the last :meth:`evaluate` (no margin)."""
        return self.top_g

    def _blocks(self) -> tuple[Any, ...]:
        """The block bounds of :func:`endoik.kernels.qp.screen`: the block maxima (filled by
        :meth:`evaluate`), the control and check grids' table deviations per block and their
        reach (:func:`endoik.kernels.qp.reach`), and what :func:`endoik.kernels.qp.far` reads
        of the problem alone (:func:`endoik.kernels.qp.constants`)."""
        from endoik.kernels.qp import constants, deviations, reach

        Pdev, Pmid = deviations(self.pack[6], BLOCK)
        Sdev, Smid = deviations(self.pack[11], BLOCK)
        return (self.Bmax, Pdev, Pmid, Sdev, Smid, BLOCK, self.lazy, self.want,
                reach(self.pack[6], Pdev, Pmid), reach(self.pack[11], Sdev, Smid),
                *constants(self.pack, self.b))

    def step(self, H: Array, f: Array, dc0: Array, c: Array) -> tuple[int, Array,
                                                                       NDArray[np.int64],
                                                                       NDArray[np.int64]]:
        """The QP step ``min dc'H dc/2 + f'dc`` s.t. ``g(c + dc) + margin(c) <= 0`` over every
        row, from the free minimiser ``dc0`` at the ``c`` last evaluated: its code (``QP_*``
        of :mod:`endoik.kernels.qp`), the step, and the active rows (component, sample), which
        start the next step's QP. The working set starts from the rows active at the last
        step and those ``dc0`` violates and grows by the rows each solution violates until
        none is; each QP is solved by DAQP, warm-started from the last one's active rows."""
        if self.warm_k.size:  # the last step's rows: their margins exact
            mine = np.zeros(self.lazy.size, np.bool_)
            mine[self.warm_k] = True
            self._refine(mine)
        return self._step(H, f, dc0, c)

    def _refine(self, mine: NDArray[np.bool_]) -> None:
        """The values and margins of the components ``mine`` marks computed where
        :meth:`evaluate` only bounded them."""
        from endoik.kernels.qp import block_max, margins_where, values_where

        mine &= self.lazy
        if not mine.any():
            return
        skip = ~mine
        assert self._at is not None
        values_where(self._at, self.pack, self.b, self.G, skip)
        margins_where(self._at, self.pack, self.b, self.G, self.Mg, self.top, self.at, skip)
        block_max(self.pack, self.G, self.Mg, BLOCK, self.Bmax, skip)
        self.lazy[mine] = False
        self.exact = not self.lazy.any()

    def _screened(self, x: Array, thr: float, wk: NDArray[np.int64], wj: NDArray[np.int64],
                  nw: int) -> tuple[int, int]:
        """:func:`endoik.kernels.qp.screen` of ``x`` after the working set's first ``nw``
        rows; where ``x`` comes near components whose margins are only bounded (marked in
        :attr:`want`), their margins made exact and ``x`` screened again."""
        from endoik.kernels.qp import screen

        while True:
            n_new, hit = screen(x, self.pack, self.b, self.blocks, self.G, self.Mg, thr, wk,
                                wj, nw)
            if n_new != -3:
                return n_new, hit
            if not (self.want & self.lazy).any():
                return -2, hit  # nothing left to make exact: no step
            self._refine(self.want.copy())

    def _step(self, H: Array, f: Array, dc0: Array, c: Array) -> tuple[int, Array,
                                                                        NDArray[np.int64],
                                                                        NDArray[np.int64]]:
        """:meth:`step` on the rows last evaluated."""
        from endoik.kernels.qp import QP_FAILED, QP_OK, ldp_factor

        none = np.zeros(0, np.int64)
        wk = np.empty(CAPACITY, np.int64)
        wj = np.empty(CAPACITY, np.int64)
        n_warm = min(self.warm_k.size, CAPACITY)
        wk[:n_warm], wj[:n_warm] = self.warm_k[:n_warm], self.warm_j[:n_warm]
        nw, hit = self._screened(dc0, 1e-12, wk, wj, n_warm)
        if nw < 0:
            return _failed(nw), dc0, none, none
        if hit == 0:
            return QP_OK, dc0.copy(), none, none
        sense = np.zeros(CAPACITY, np.int32)
        sense[:n_warm] = 1
        if self._rows.shape[1] != c.size:
            self._rows = np.empty((CAPACITY, c.size))
        qp = _Working(self, H, f, *ldp_factor(H, f))
        for _ in range(50):
            code, x, mu = qp.solve(wk, wj, nw, sense[:nw])
            if code != QP_OK:
                return code, dc0, none, none
            n_new, _ = self._screened(x, 1e-9, wk, wj, nw)
            if n_new < 0:
                return _failed(n_new), dc0, none, none
            if n_new == nw:
                act = mu > 1e-9 * max(1.0, float(np.max(np.abs(mu))))
                return QP_OK, x, wk[:nw][act].copy(), wj[:nw][act].copy()
            sense[:nw] = mu > 0.0
            nw = n_new
        return QP_FAILED, dc0, none, none

    def times(self, k: NDArray[np.int64], j: NDArray[np.int64]) -> Array:
        """The time of each row (component ``k``, sample ``j``; NaN for a static joint)."""
        kind, ctime, ftime = self.pack[0], self.pack[8], self.pack[18]
        which = kind[k]
        out = np.full(k.size, np.nan)
        out[which == 0] = ctime[j[which == 0]]
        out[which == 1] = ftime[j[which == 1]]
        return out


class _Working:
    """The QPs of one step over its growing working set, their rows built once each: in the
    least-distance form of :func:`endoik.kernels.qp.ldp_factor` where ``H`` is positive
    definite and well conditioned (DAQP then solves ``min ||u||^2 / 2``, which spares it
    factoring ``H`` and transforming every row at each QP), else as they are."""

    def __init__(self, lr: LinearRows, H: Array, f: Array, ok: bool, Li: Array,
                 v: Array) -> None:
        self.lr, self.H, self.f, self.ok, self.Li, self.v = lr, H, f, ok, Li, v
        self.built = 0  # the working set only grows: its rows built so far are kept
        if ok:
            s = f.size
            self.eye, self.zero = np.eye(s), np.zeros(s)

    def solve(self, wk: NDArray[np.int64], wj: NDArray[np.int64], nw: int,
              sense: NDArray[np.int32]) -> tuple[int, Array, Array]:
        """The QP over the working set's first ``nw`` rows, started from ``sense``: its code,
        the step and the multipliers."""
        from endoik.kernels.qp import QP_OK, ldp_rows, ldp_step, working_rows

        lr = self.lr
        A, r = lr._rows, lr._rhs
        if self.ok:
            ldp_rows(lr.pack, lr.b, lr.G, lr.Mg, wk, wj, self.built, nw, self.Li, self.v, A, r)
            self.built = nw
            code, u, mu = _qp(self.eye, self.zero, A[:nw], r[:nw], sense)
            return code, (ldp_step(self.Li, self.v, u) if code == QP_OK else u), mu
        working_rows(lr.pack, lr.b, lr.G, lr.Mg, wk, wj, self.built, nw, A, r)
        self.built = nw
        return _qp(self.H, self.f, A[:nw], r[:nw], sense)


def _failed(code: int) -> int:
    """The step's code for a screen's negative size."""
    from endoik.kernels.qp import QP_FAILED, QP_INFEASIBLE

    return QP_INFEASIBLE if code == -1 else QP_FAILED


def _qp(H: Array, f: Array, A: Array, r: Array, sense: NDArray[np.int32]
        ) -> tuple[int, Array, Array]:
    """``min x'Hx/2 + f'x`` s.t. ``A x <= r`` by DAQP, started from the rows ``sense`` marks
    active (1) and, where that start fails, from none: the ``QP_*`` code, ``x`` and the
    multipliers."""
    import daqp

    from endoik.kernels.qp import QP_FAILED, QP_INFEASIBLE, QP_OK

    lower = np.full(r.size, -1e30)
    start = sense
    for _ in range(2):
        x, _, flag, info = daqp.solve(H, f, A, r, lower, start.copy(), primal_tol=1e-12)
        if flag == 1:
            return QP_OK, np.asarray(x, dtype=np.float64), np.asarray(info["lam"])
        if flag == -1:
            return QP_INFEASIBLE, np.zeros(f.size), np.zeros(r.size)
        if not sense.any():
            break
        start = np.zeros_like(sense)
    return QP_FAILED, np.zeros(f.size), np.zeros(r.size)


def linear_rows(problem: Any, cons: list[Any], factor: int) -> LinearRows | None:
    """The packed rows of ``cons`` on ``problem``, or None where one is not linear in ``c``
    (an obstacle, a bound on a posture whose rate depends on the posture); kept per problem.

    Parameters
    ----------
    problem : Problem
        The problem.
    cons : list of Constraint
        The constraints (resolved).
    factor : int
        The check grid's refinement.

    Returns
    -------
    LinearRows or None
        The rows.
    """
    from endoik.constraints.bound import bind

    key = (tuple(repr(cn) for cn in cons), int(factor))
    kept = kept_with(problem, "linear rows")
    if key not in kept:
        bc = bind(problem, cons, factor=factor)
        pack = _pack(bc)
        kept[key] = LinearRows(bc, pack) if pack is not None else None
    return kept[key]


def _pack(bc: BoundConstraints) -> tuple[Array, ...] | None:
    """The packed description of :mod:`endoik.kernels.qp`, or None."""
    pr = bc.problem
    m, b = pr.m, (pr.b if pr.m else 0)
    bw = max(b, 1)
    comps: list[tuple[int, int, float, float, float, Array]] = []
    control: ControlRows | None = None
    postures = False
    for fam in bc.families:
        if isinstance(fam, StaticJoints):
            comps += [(2, col, sg, bd, 0.0, np.zeros(m)) for col, sg, bd in fam.items]
        elif isinstance(fam, ControlRows):
            if control is not None and not (control.t.shape == fam.t.shape
                                            and np.array_equal(control.t, fam.t)):
                return None
            control = fam
            comps += [(0, i, sg, bd, 0.0, np.zeros(m)) for i, sg, bd in fam.items]
        elif isinstance(fam, MotionFunctions) and fam.speed is not None:
            for _, fn in fam.items:
                lin = getattr(fn, "linear", None)
                row = None if lin is None else _constant_rate(pr, lin[0])
                if lin is None or row is None:
                    return None
                comps.append((1, lin[0], lin[1], lin[2], float(pr.q0[lin[0]]), row))
                postures = True
        else:
            return None
    kind = [cp[0] for cp in comps]
    ctrl = [cp[1] for cp in comps]
    sign = [cp[2] for cp in comps]
    bound = [cp[3] for cp in comps]
    offset = [cp[4] for cp in comps]
    W = [cp[5] for cp in comps]
    K = len(kind)
    if control is not None:
        Pc, Pcn, ctime = control.P, control.Pn, control.t
        cdt, d2 = control.dt, control.d2
    else:
        Pc, Pcn, ctime, cdt, d2 = np.zeros((0, bw)), np.zeros(0), np.zeros(0), 0.0, np.zeros(bw)
    Sq, P, Phi, Dphi, dtf, ftime = (np.zeros((0, bw)), np.zeros((0, bw)), np.zeros((0, bw)),
                                    np.zeros((0, bw)), np.zeros(0), np.zeros(0))
    if postures:
        quad = _quadrature(bc, np.array(ctrl)[np.array(kind) == 1])
        if quad is None:
            return None
        sp = bc.speed()
        assert sp is not None
        Sq, P, Phi, Dphi, dtf, ftime = quad, sp.P, sp.Phi, sp.Dphi, sp.dt, sp.t
    Wm = np.array(W, dtype=np.float64).reshape(K, m) if m else np.zeros((K, 1))
    f8 = np.ascontiguousarray
    def table(a: Any) -> Array:  # (samples, b) -> (b, samples), contiguous
        return f8(np.asarray(a, dtype=np.float64).reshape(-1, bw).T)

    return (np.array(kind, np.int64), np.array(ctrl, np.int64), np.array(sign, np.float64),
            np.array(bound, np.float64), np.array(offset, np.float64), f8(Wm), table(Pc),
            f8(Pcn, dtype=np.float64), f8(ctime, dtype=np.float64), np.array([float(cdt)]),
            f8(d2, dtype=np.float64), table(Sq), np.sqrt(np.einsum("jl,jl->j", Sq, Sq)),
            table(P), table(Phi), table(Dphi), f8(dtf), np.ones(1), f8(ftime))


def _constant_rate(problem: Any, a: int) -> Array | None:
    """Row ``a`` of ``G`` when it does not depend on the posture (else None)."""
    from endoik.constraints.rates import model_rates

    width = problem.model.m  # G is (n, m), its entries row-major
    row = model_rates(problem.model).constants[a * width:a * width + problem.m]
    if any(value is None for value in row):
        return None
    return np.array(row, dtype=np.float64)


def _quadrature(bc: BoundConstraints, postures: Array) -> Array | None:
    """``Sq`` (N+1, b) with ``q_a(t_j) = q_a(0) + sum_i G_ai Sq_j lambda_i`` on the check grid,
    from the engine's sensitivities there (the same for every bounded posture, else None)."""
    pr = bc.problem
    fine = bc.fine
    b = pr.b
    _, S = fine.engine.trajectory_sensitivities(np.zeros(pr.s))
    Sq: Array | None = None
    for a in postures:
        Wa = _constant_rate(pr, int(a))
        assert Wa is not None
        i = int(np.flatnonzero(Wa)[0]) if np.any(Wa) else -1
        if i < 0:
            continue
        cand = S[:, a, i * b:(i + 1) * b] / Wa[i]
        if Sq is None:
            Sq = cand
        want = np.einsum("i,jl->jil", Wa, Sq).reshape(S.shape[0], -1)
        if not np.allclose(S[:, a, :], want, rtol=1e-12, atol=1e-14):
            return None
    return np.ascontiguousarray(Sq) if Sq is not None else np.zeros((S.shape[0], b))
