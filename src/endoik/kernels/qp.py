"""Compiled constrained step: the rows of eq. (12)'s constraints linear in ``c``.

For the constraints that are linear in the unknowns (bounds on static joints, control bounds
at sample times, bounds on postures whose rate ``G`` row is constant, such as driven arm
joints), the rows ``g(c) <= 0`` on the check grid are ``g = A c - b`` with a fixed ``A``;
only the between-sample margins depend on ``c``. This module evaluates those rows and their
margins from a packed description (:func:`values`, :func:`margins`, written by
:mod:`endoik.constraints.linear`), bounds them cheaply where they are far from binding
(:func:`far`: from the blocks' centre samples, without the samples' values), finds the rows
a trial step violates block by block (:func:`screen`: a block of samples whose bound holds
is not evaluated) and builds the rows of the step's quadratic programme
(:func:`working_rows`), solved by DAQP in :mod:`endoik.constraints.linear`.

Packed description ``D`` (a tuple of arrays, in this order), per component ``k`` (``K`` of
them): ``kind`` (0 control bound, 1 posture bound, 2 static joint), ``ctrl`` (the control of a
control bound, the column of a static joint), ``sign``, ``bound``, ``offset`` (the posture's
start value), ``W`` (K, m) the posture's constant rate row ``G_a``; the control grid's basis
values ``Pc'`` (b, Kc) with their norms per sample ``Pcn``, times ``ctime``, spacing ``cdt``
(1,) and the bounds ``d2`` of ``|phi_j''|``; the check grid's quadrature ``Sq'`` (b, N+1)
(``q_a(t_j) = q_a(0) + sum_i G_ai Sq_j lambda_i``) with its norms ``Sqn``, basis values
``P'`` (b, N+1), interval maxima ``Phi'`` (b, N), variation bounds ``Dphi'`` (b, N),
spacings ``dtf`` (N,); a slot (1,) not read (the speed bound needs no slack); and the times
``ftime`` (N+1,). Tables are stored transposed (basis function by sample) so that the products run
along the samples.
"""

import math

import numpy as np
from numba import njit

from endoik.kernels.task_engine import task_error

#: Outcomes of the step's QP (:meth:`endoik.constraints.linear.LinearRows.step`).
QP_OK = 0
QP_INFEASIBLE = 1
QP_FAILED = 2
#: The least diagonal of the Cholesky factor of a step's ``H``, relative to its largest, for
#: which the step's QPs are solved in least-distance form (:func:`ldp_factor`).
LDP_SPREAD = 1e-3


@njit(cache=True)
def _sizes(D):
    """The samples per component: the control grid, the check grid, one (static)."""
    kind = D[0]
    Kc = D[6].shape[1]
    Nf = D[11].shape[1]
    out = np.empty(kind.size, np.int64)
    for k in range(kind.size):
        out[k] = Kc if kind[k] == 0 else (Nf if kind[k] == 1 else 1)
    return out


@njit(cache=True)
def _products(T, c, b, need):
    """``V[i] = T' lambda_i`` (samples,) for each control ``i`` with ``need[i]`` (``T`` the
    table (b, samples)); the rows of the others are left unset."""
    m = need.size
    n = T.shape[1]
    V = np.empty((m, n))
    for i in range(m):
        if need[i]:
            row = V[i]
            row[:] = 0.0
            for l in range(b):
                a = c[i * b + l]
                if a != 0.0:
                    tl = T[l]
                    for j in range(n):
                        row[j] += a * tl[j]
    return V


@njit(cache=True)
def values(c, D, b, G):
    """The rows' values ``g`` at ``c`` into ``G`` (K, samples): linear in ``c``."""
    values_where(c, D, b, G, np.zeros(D[0].size, np.bool_))


@njit(cache=True)
def values_where(c, D, b, G, skip):
    """:func:`values` of the components not marked in ``skip``."""
    kind, ctrl, sign, bound, offset, W = D[0], D[1], D[2], D[3], D[4], D[5]
    m = W.shape[1]
    needc = np.zeros(m, np.bool_)
    needq = np.zeros(m, np.bool_)
    for k in range(kind.size):
        if skip[k]:
            continue
        if kind[k] == 0:
            needc[ctrl[k]] = True
        elif kind[k] == 1:
            for i in range(m):
                if W[k, i] != 0.0:
                    needq[i] = True
    Vc = _products(D[6], c, b, needc)
    Vq = _products(D[11], c, b, needq)
    Kc, Nq = Vc.shape[1], Vq.shape[1]
    for k in range(kind.size):
        if skip[k]:
            continue
        sg = sign[k]
        if kind[k] == 0:
            v = Vc[ctrl[k]]
            bd = bound[k]
            for j in range(Kc):
                G[k, j] = sg * (v[j] - bd)
        elif kind[k] == 1:
            base = sg * (offset[k] - bound[k])
            for j in range(Nq):
                G[k, j] = base
            for i in range(m):
                wi = sg * W[k, i]
                if wi != 0.0:
                    v = Vq[i]
                    for j in range(Nq):
                        G[k, j] += wi * v[j]
        else:
            G[k, 0] = sg * (c[ctrl[k]] - bound[k])


@njit(cache=True)
def _centres(T, dev, mid, c, b, m):
    """Per control ``i`` and block of the table ``T`` (b, samples): ``T[:, centre] .
    lambda_i`` and ``sum_l |lambda_il| dev[l, B]`` (:func:`deviations`), so that every sample
    ``j`` of the block has ``|T[:, j] . lambda_i - T[:, centre] . lambda_i|`` at most the
    second."""
    nb = mid.size
    val = np.zeros((m, nb))
    wid = np.zeros((m, nb))
    if T.shape[1] == 0:
        return val, wid
    Tc = np.empty((b, nb))
    for l in range(b):
        for B in range(nb):
            Tc[l, B] = T[l, mid[B]]
    for i in range(m):
        vi, wi = val[i], wid[i]
        for l in range(b):
            a = c[i * b + l]
            if a != 0.0:
                aa = abs(a)
                tl, dl = Tc[l], dev[l]
                for B in range(nb):
                    vi[B] += a * tl[B]
                    wi[B] += aa * dl[B]
    return val, wid


@njit(cache=True)
def task_step(spec, weights, y, target, J, e):
    """The task error ``e`` (dim,) of the raw outputs ``y`` against the flat ``target``
    (:func:`endoik.kernels.task_engine.task_error`) into ``e``, and its Jacobian in ``c``,
    ``de/dy J`` (dim, s)."""
    Ey = np.empty((e.size, y.size))
    task_error(spec, y, target, weights, e, Ey)
    return Ey @ J


@njit(cache=True)
def sampled_max(D, G):
    """The largest of the values ``G`` over every component's samples (-inf without rows)."""
    n_k = _sizes(D)
    top = -math.inf
    for k in range(n_k.size):
        for j in range(n_k[k]):
            if G[k, j] > top:
                top = G[k, j]
    return top


@njit(cache=True)
def _rise(g, n, curv, out):
    """:func:`endoik.constraints.speed.rise` of ``g[:n]`` with one curvature, into ``out``."""
    for j in range(n):
        out[j] = 0.0
    if curv <= 0.0:
        return
    for j in range(n - 1):
        sl = max(0.0, 0.5 * curv - abs(g[j + 1] - g[j]))
        per = sl * sl / (2.0 * curv)
        out[j] = max(out[j], per)
        out[j + 1] = max(out[j + 1], per)


@njit(cache=True)
def _speed_terms(c, D, b, skip):
    """Per check interval ``max |u_i|`` (m, N), ``max |u_i(t) - u_i(end)|`` (m, N), and the
    controls at the samples (m, N+1) (see :class:`endoik.constraints.speed.Speed`), for the
    controls in the rate rows of the posture bounds not marked in ``skip`` (the others'
    rows zero)."""
    kind, W = D[0], D[5]
    m = W.shape[1]
    absc = np.abs(c)
    need = np.zeros(m, np.bool_)
    for k in range(kind.size):
        if kind[k] == 1 and not skip[k]:
            for i in range(m):
                if W[k, i] != 0.0:
                    need[i] = True
    mx = _products(D[14], absc, b, need)
    Dm = _products(D[15], absc, b, need)
    u = _products(D[13], c, b, need)
    return mx, Dm, u


@njit(cache=True)
def _slopes(k, D, mx, Dm, u, lo, hi):
    """:meth:`Speed.state_slopes` of a posture bound with a constant ``w = sign G_a``: within
    ``+- sum_i |G_ai| max|u_i|``, and within ``w . u_e +- sum_i |G_ai| max|u_i(t) - u_i(e)|``
    from either end ``e`` (``G_a`` constant: its enclosure has no width)."""
    sign, W = D[2], D[5]
    nz = np.nonzero(W[k])[0]
    N = mx.shape[1]
    for q in range(N):
        simple = 0.0
        va = 0.0
        wa = 0.0
        wb = 0.0
        for i in nz:
            aw = abs(W[k, i])
            simple += aw * mx[i, q]
            va += aw * Dm[i, q]
            wa += sign[k] * W[k, i] * u[i, q]
            wb += sign[k] * W[k, i] * u[i, q + 1]
        lo[q] = max(-simple, max(wa - va, wb - va))
        hi[q] = min(simple, min(wa + va, wb + va))


@njit(cache=True)
def margins(c, D, b, G, Mg, top, at):
    """From the values ``G`` at ``c``: the rows' between-sample margins into ``Mg`` and, per
    component, the bound on its largest value along the motion (``top``) and where (``at``),
    as the families of :mod:`endoik.constraints` compute them."""
    margins_where(c, D, b, G, Mg, top, at, np.zeros(D[0].size, np.bool_))


@njit(cache=True)
def far(c, D, b, blocks, G, Mg, top, at):
    """The components that hold along the motion by a cheap bound (``lazy`` of ``blocks``,
    True): each block's largest value bounded from its centre sample and the table's
    deviations (:func:`_centres`), without the samples' values, and the margins bounded as
    well: a control bound's margin is at most ``1.05 curv dt^2 / 8 + 1e-13`` (:func:`_rise`),
    a posture bound's at most ``gain ||w|| U dt`` with ``U`` bounded by the largest interval
    maxima of the basis (:func:`_slopes`, :func:`_posture_check`). Their largest values and
    block maxima (``Bmax`` of ``blocks``) are those bounds, their values and margins left
    unset (read nowhere: :func:`screen` stops at a block of theirs that may be violated);
    the others' values and margins by :func:`values_where` and :func:`margins_where`.
    ``blocks`` also holds what these bounds read of the problem alone (:func:`constants`).
    Returns the largest ``g`` over every row, a lazy component's its bound (below zero)."""
    Bmax, Pdev, Pmid, Sdev, Smid, size, lazy = blocks[:7]
    Preach, Sreach, pmax, wn = blocks[8], blocks[9], blocks[10], blocks[11]
    kind, ctrl, sign, bound, offset = D[0], D[1], D[2], D[3], D[4]
    d2, W = D[10], D[5]
    cdt, gain, dmax = D[9][0], D[17][0], blocks[12][0]
    n_k = _sizes(D)
    m = W.shape[1]
    Ub = 0.0
    for i in range(m):
        acc = 0.0
        for l in range(b):
            acc += abs(c[i * b + l]) * pmax[l]
        Ub += acc * acc
    Ub = math.sqrt(Ub)
    cv, cw = _centres(D[6], Pdev, Pmid, c, b, m)
    qv, qw = _centres(D[11], Sdev, Smid, c, b, m)
    vb = np.empty(Bmax.shape[1])
    top_g = -math.inf
    for k in range(kind.size):
        lazy[k] = False
        if kind[k] == 2:
            continue
        sg = sign[k]
        scale = abs(bound[k]) + abs(offset[k])
        if kind[k] == 0:
            i = ctrl[k]
            curv = 0.0
            for l in range(b):
                curv += abs(c[i * b + l]) * d2[l]
                scale += abs(c[i * b + l]) * Preach[l]
            rmax = curv * cdt * cdt / 8.0
            mg, tp = 1.05 * rmax + 1e-13, rmax
        else:
            for i in range(m):
                if W[k, i] != 0.0:
                    for l in range(b):
                        scale += abs(W[k, i] * c[i * b + l]) * Sreach[l]
            mg = gain * wn[k] * Ub * dmax
            tp = mg
        guard = 1e-12 * scale  # the rounding of the samples' values and of the bound
        nb = (n_k[k] + size - 1) // size
        if kind[k] == 0:
            i = ctrl[k]
            for B in range(nb):
                vb[B] = sg * (cv[i, B] - bound[k]) + cw[i, B]
        else:
            base = sg * (offset[k] - bound[k])
            for B in range(nb):
                vb[B] = base
            for i in range(m):
                if W[k, i] != 0.0:
                    wi, aw = sg * W[k, i], abs(W[k, i])
                    for B in range(nb):
                        vb[B] += wi * qv[i, B] + aw * qw[i, B]
        worst = -math.inf
        for B in range(nb):
            v = vb[B] + guard
            Bmax[k, B] = v + mg
            worst = max(worst, v)
        if worst + max(mg, tp) < 0.0:
            lazy[k] = True
            top[k] = worst + tp
            at[k] = np.nan
            top_g = max(top_g, worst)
    values_where(c, D, b, G, lazy)
    margins_where(c, D, b, G, Mg, top, at, lazy)
    return max(top_g, block_max(D, G, Mg, size, Bmax, lazy))


@njit(cache=True)
def constants(D, b):
    """What :func:`far` and :func:`screen` read of the packed rows alone, made once per
    problem: per basis function the largest ``|Phi|`` over the check intervals (b,), the
    norms of the rows of ``W`` (K,) and the largest check spacing (1,)."""
    Phi, dtf = D[14], D[16]
    pmax = np.zeros(max(b, 1))
    for l in range(b):
        for q in range(Phi.shape[1]):
            pmax[l] = max(pmax[l], abs(Phi[l, q]))
    dmax = 0.0
    for q in range(dtf.size):
        dmax = max(dmax, dtf[q])
    return pmax, _row_norms(D[5]), np.array([dmax])


@njit(cache=True)
def margins_where(c, D, b, G, Mg, top, at, skip):
    """:func:`margins` of the components not marked in ``skip``."""
    kind, ctrl, d2, ctime, ftime, dtf = D[0], D[1], D[10], D[8], D[18], D[16]
    cdt = D[9][0]
    n_k = _sizes(D)
    N = dtf.shape[0]
    lo = np.empty(N)
    hi = np.empty(N)
    r = np.empty(max(G.shape[1], 1))
    have_speed = False
    prev = -1  # the last posture bound whose slopes lo, hi hold
    mx = np.zeros((0, 0))
    Dm = np.zeros((0, 0))
    u = np.zeros((0, 0))
    for k in range(kind.size):
        n = n_k[k]
        if skip[k]:
            continue
        if kind[k] == 0:
            i = ctrl[k]
            curv = 0.0
            for l in range(b):
                curv += abs(c[i * b + l]) * d2[l]
            _rise(G[k], n, curv * cdt * cdt, r)
            best = -math.inf
            for j in range(n):
                Mg[k, j] = 1.05 * r[j] + 1e-13
                if G[k, j] + r[j] > best:
                    best = G[k, j] + r[j]
                    at[k] = ctime[j]
            top[k] = best
        elif kind[k] == 1:
            if not have_speed:
                mx, Dm, u = _speed_terms(c, D, b, skip)
                have_speed = True
            if prev >= 0 and _mirrored(D, prev, k):  # the other side of the same posture
                for q in range(N):
                    lo[q], hi[q] = -hi[q], -lo[q]
            else:
                _slopes(k, D, mx, Dm, u, lo, hi)
            prev = k
            _posture_check(G[k], n, lo, hi, dtf, ftime, Mg[k], top, at, k)
        else:
            Mg[k, 0] = 0.0
            top[k] = G[k, 0]
            at[k] = np.nan


@njit(cache=True)
def _mirrored(D, k0, k):
    """Whether posture bound ``k`` is ``k0``'s other side (the same rate row, the opposite
    sign): its slopes are ``k0``'s negated and swapped, exactly."""
    sign, W = D[2], D[5]
    if sign[k] != -sign[k0]:
        return False
    for i in range(W.shape[1]):  # noqa: SIM110 (a loop Numba compiles, no generator)
        if W[k, i] != W[k0, i]:
            return False
    return True


@njit(cache=True)
def _posture_check(g, n, lo, hi, dt, t, Mg, top, at, k):
    """:meth:`Speed.margin` into ``Mg`` and :meth:`Speed.peak`'s largest bound into
    ``top[k]``, ``at[k]`` for one posture bound's samples ``g``."""
    for j in range(n):
        Mg[j] = 0.0
    if n < 2:
        top[k] = g[0]
        at[k] = t[0]
        return
    best = -math.inf
    for q in range(n - 1):
        width = hi[q] - lo[q]
        Mq = 0.0
        if lo[q] < 0.0 and hi[q] > 0.0:
            Mq = hi[q] * (-lo[q]) * dt[q] / (width if width > 0.0 else 1.0)
        Mg[q] = max(Mg[q], Mq)
        Mg[q + 1] = max(Mg[q + 1], Mq)
        pa, pb = g[q], g[q + 1]
        if width > 0.0:
            ss = min(max((pb - pa - lo[q] * dt[q]) / width, 0.0), dt[q])
            tp = pa + hi[q] * ss
        else:
            tp = max(pa, pb)
        tp = max(tp, max(pa, pb))
        if tp > best:
            best = tp
            at[k] = t[q] if pa >= pb else t[q + 1]
    top[k] = best


@njit(cache=True)
def gradient(D, k, j, b, s, row):
    """The gradient ``dg/dc`` of sample ``j`` of component ``k`` into ``row``; returns its
    norm."""
    kind, ctrl, sign, W, PcT, SqT = D[0], D[1], D[2], D[5], D[6], D[11]
    m = W.shape[1]
    for a in range(s):
        row[a] = 0.0
    if kind[k] == 0:
        i = ctrl[k]
        for l in range(b):
            row[i * b + l] = sign[k] * PcT[l, j]
    elif kind[k] == 1:
        for i in range(m):
            if W[k, i] != 0.0:
                for l in range(b):
                    row[i * b + l] = sign[k] * W[k, i] * SqT[l, j]
    else:
        row[ctrl[k]] = sign[k]
    acc = 0.0
    for a in range(s):
        acc += row[a] * row[a]
    return math.sqrt(acc)


@njit(cache=True)
def _norm_at(D, k, j, wn):
    """``||dg/dc||`` of sample ``j`` of component ``k`` (``wn`` the norms of the rows of
    ``W``)."""
    kind, Pcn, Sqn = D[0], D[7], D[12]
    if kind[k] == 0:
        return Pcn[j]
    if kind[k] == 1:
        return wn[k] * Sqn[j]
    return 1.0


@njit(cache=True)
def _row_norms(W):
    """The norm of each row of ``W``."""
    out = np.empty(W.shape[0])
    for k in range(W.shape[0]):
        acc = 0.0
        for i in range(W.shape[1]):
            acc += W[k, i] * W[k, i]
        out[k] = math.sqrt(acc)
    return out


@njit(cache=True)
def _add(D, k, jj, lo, hi, wk, wj, nw, cap, wn):
    """Sample ``jj`` of component ``k`` into the working set when in ``[lo, hi)``, with a
    gradient, and not there yet; -2 past ``cap`` (and kept negative)."""
    if nw < 0 or jj < lo or jj >= hi or not _norm_at(D, k, jj, wn) > 0.0:
        return nw
    for q in range(nw):
        if wk[q] == k and wj[q] == jj:
            return nw
    if nw >= cap:
        return -2
    wk[nw] = k
    wj[nw] = jj
    return nw + 1


@njit(cache=True)
def free_step(J, e, h, kappa, M, Minv, inverse):
    """The free minimiser of (12), ``kappa ||dc||_M^2 + ||J dc + h e||^2`` (``inverse`` 0:
    SRI, 1: the pseudo-inverse, kappa 0; 2: the transpose, ``||dc + h M^-1 J' e||_M^2``),
    and the QP's ``H``, ``f`` of the step."""
    r = J.shape[0]
    if inverse == 2:
        dc = -h * (Minv @ (J.T @ e))
        return dc, 2.0 * M, -2.0 * (M @ dc)
    kap = 0.0 if inverse == 1 else kappa
    JMi = J @ Minv
    D = JMi @ J.T
    for a in range(r):
        D[a, a] += kap
    rhs = h * e
    z = np.linalg.lstsq(D, rhs)[0] if kap == 0.0 else np.linalg.solve(D, rhs)
    dc = -(JMi.T @ z)
    JtJ = J.T @ J
    kq = kap
    if kq <= 0.0:
        kq = 1e-10 * max(1.0, np.trace(JtJ))
    return dc, 2.0 * (kq * M + JtJ), 2.0 * h * (J.T @ e)


@njit(cache=True)
def deviations(T, size):
    """Per block of ``size`` consecutive samples of the table ``T`` (b, samples): its centre
    sample and ``max |T[l, j] - T[l, centre]|`` over the block (b, blocks), so that
    ``T[:, j] . y <= T[:, centre] . y + sum_l |y_l| dev[l]`` for every ``j`` of the block."""
    bw, n = T.shape
    nb = (n + size - 1) // size
    dev = np.zeros((bw, max(nb, 1)))
    centre = np.zeros(max(nb, 1), np.int64)
    for B in range(nb):
        j0 = B * size
        j1 = min(n, j0 + size)
        jc = (j0 + j1 - 1) // 2
        centre[B] = jc
        for l in range(bw):
            for j in range(j0, j1):
                dev[l, B] = max(dev[l, B], abs(T[l, j] - T[l, jc]))
    return dev, centre


@njit(cache=True)
def reach(T, dev, centre):
    """``max_B |T[l, centre_B]| + dev[l, B]`` per basis function ``l`` (b,): with the block
    maxima's largest, a bound on every block bound of :func:`screen` for one component."""
    bw = T.shape[0]
    out = np.zeros(bw)
    for l in range(bw):
        for B in range(centre.size):
            out[l] = max(out[l], abs(T[l, centre[B]]) + dev[l, B])
    return out


@njit(cache=True)
def block_max(D, G, Mg, size, out, skip):
    """Per component not marked in ``skip`` and block of ``size`` samples the largest ``g +
    margin`` (into ``out``); returns the largest ``g`` (no margin) over their rows, -inf
    without rows."""
    n_k = _sizes(D)
    top = -math.inf
    for k in range(n_k.size):
        if skip[k]:
            continue
        n = n_k[k]
        for B in range((n + size - 1) // size):
            best = -math.inf
            for j in range(B * size, min(n, (B + 1) * size)):
                v = G[k, j] + Mg[k, j]
                if v > best:
                    best = v
                if G[k, j] > top:
                    top = G[k, j]
            out[k, B] = best
    return top


@njit(cache=True)
def screen(x, D, b, blocks, G, Mg, thr, wk, wj, nw):
    """The rows ``g(c) + dg/dc x + margin(c)`` violates by more than ``thr`` relative to
    their gradient (``G``, ``Mg`` the values and margins at ``c``): per run of such samples of
    a component its largest, two samples either side and samples at 4, 8, 16, ... from it,
    appended to the working set ``wk``, ``wj`` (of ``nw``) unless there. A block of samples
    whose bound (``blocks``: :func:`block_max` at ``c``, the :func:`deviations` of the
    control and check grids' tables) is not positive holds no such row and is not
    evaluated, nor a component whose blocks' bounds are all below zero by their
    :func:`reach`. Returns the new size (-1 for a violated row without gradient, -2 past
    ``wk.size``, -3 for a block that may hold one in a component ``lazy`` marks, whose margins
    are only bounded: those components marked in ``want``) and the number of violated rows."""
    kind, ctrl, sign, W = D[0], D[1], D[2], D[5]
    Bmax, Pdev, Pmid, Sdev, Smid, size, lazy, want, Preach, Sreach = blocks[:10]
    wn = blocks[11]
    wanted = False
    n_k = _sizes(D)
    m = W.shape[1]
    y = np.zeros(max(b, 1))
    cap = wk.size
    count = 0
    for k in range(n_k.size):
        n = n_k[k]
        want[k] = False
        if kind[k] == 2:
            raw = G[k, 0] + Mg[k, 0] + sign[k] * x[ctrl[k]]
            if raw > thr:
                count += 1
                nw = _close(D, k, 0, 0, 1, wk, wj, nw, cap, wn)
            continue
        T, dev, mid, rch = (D[6], Pdev, Pmid, Preach) if kind[k] == 0 else \
            (D[11], Sdev, Smid, Sreach)
        for l in range(b):
            y[l] = 0.0
        if kind[k] == 0:
            for l in range(b):
                y[l] = sign[k] * x[ctrl[k] * b + l]
        else:
            for i in range(m):
                if W[k, i] != 0.0:
                    for l in range(b):
                        y[l] += sign[k] * W[k, i] * x[i * b + l]
        nb = (n + size - 1) // size
        # every block bound below zero by far more than their rounding: none is evaluated
        whole = -math.inf
        for B in range(nb):
            whole = max(whole, Bmax[k, B])
        spread = abs(whole)
        for l in range(b):
            whole += abs(y[l]) * rch[l]
            spread += abs(y[l]) * rch[l]
        if whole < -1e-12 * spread:
            continue
        j_best, j_first, v_best = -1, -1, thr
        for B in range(nb):
            j0, j1, jc = B * size, min(n, (B + 1) * size), mid[B]
            bound = Bmax[k, B]
            for l in range(b):
                bound += T[l, jc] * y[l] + abs(y[l]) * dev[l, B]
            if bound > 0.0 and lazy[k]:
                want[k] = True
                break
            if not bound > 0.0:
                if j_best >= 0:
                    nw = _close(D, k, j_best, j_first, j0, wk, wj, nw, cap, wn)
                j_best, j_first, v_best = -1, -1, thr
                continue
            for j in range(j0, j1):
                raw = G[k, j] + Mg[k, j]
                for l in range(b):
                    raw += T[l, j] * y[l]
                nrm = _norm_at(D, k, j, wn)
                v = raw / nrm if nrm > 0.0 else -math.inf
                if nrm <= 0.0 and raw > thr:
                    return -1, count + 1
                if v > thr:
                    count += 1
                    if j_first < 0:
                        j_first = j
                    if v > v_best:
                        v_best, j_best = v, j
                elif j_best >= 0:
                    nw = _close(D, k, j_best, j_first, j, wk, wj, nw, cap, wn)
                    j_best, j_first, v_best = -1, -1, thr
        wanted = wanted or want[k]
        if j_best >= 0:
            nw = _close(D, k, j_best, j_first, n, wk, wj, nw, cap, wn)
        if nw < 0:
            return nw, count
    return (-3 if wanted else nw), count


@njit(cache=True)
def _close(D, k, j_best, lo, hi, wk, wj, nw, cap, wn):
    """The run ``[lo, hi)`` of component ``k``, largest at ``j_best``, into the working set:
    two samples either side of ``j_best`` and samples at 4, 8, 16, ... from it."""
    for off in range(-2, 3):
        nw = _add(D, k, j_best + off, lo, hi, wk, wj, nw, cap, wn)
    step = 4
    while step < hi - lo:
        nw = _add(D, k, j_best + step, lo, hi, wk, wj, nw, cap, wn)
        nw = _add(D, k, j_best - step, lo, hi, wk, wj, nw, cap, wn)
        step *= 2
    return nw


@njit(cache=True)
def ldp_factor(H, f):
    """The step's QP ``min x'Hx/2 + f'x`` as a least-distance programme: with ``H = L L'``
    (Cholesky), ``u = L' x + v`` and ``v = L^-1 f`` it is ``min ||u||^2 / 2`` s.t. ``(A L^-T)
    u <= r + A L^-T v``, ``x = L^-T (u - v)``, the multipliers the same. Returns whether
    ``H`` is positive definite and well conditioned (the diagonal of ``L`` within
    :data:`LDP_SPREAD` of its largest: ``cond(H)`` below about ``LDP_SPREAD^-2``, so that
    the form's rounding stays that of the QP's own; a near-singular ``H``, as the
    pseudo-inverse's, keeps the QP as it is), ``L^-1`` (s, s) and ``v``; made once per step,
    whose QPs share ``H`` and ``f``. Written out in compiled code: at a step's sizes (tens
    of unknowns) a call of LAPACK's through NumPy or SciPy costs many times the factorisation
    in its own checks."""
    s = H.shape[0]
    L = np.zeros((s, s))
    Li = np.zeros((s, s))
    v = np.zeros(s)
    for j in range(s):
        d = H[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False, Li, v
        L[j, j] = math.sqrt(d)
        for i in range(j + 1, s):
            acc = H[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / L[j, j]
    top = 0.0
    low = math.inf
    for j in range(s):
        top = max(top, L[j, j])
        low = min(low, L[j, j])
    if s and not low >= LDP_SPREAD * top:
        return False, Li, v
    for c in range(s):  # L Li = I by forward substitution, column by column
        Li[c, c] = 1.0 / L[c, c]
        for i in range(c + 1, s):
            acc = 0.0
            for k in range(c, i):
                acc += L[i, k] * Li[k, c]
            Li[i, c] = -acc / L[i, i]
    for i in range(s):
        acc = 0.0
        for k in range(i + 1):
            acc += Li[i, k] * f[k]
        v[i] = acc
    return bool(np.all(np.isfinite(Li))), Li, v


@njit(cache=True)
def ldp_rows(D, b, G, Mg, wk, wj, lo, nw, Li, v, B, r):
    """:func:`working_rows` of the least-distance form (:func:`ldp_factor`): rows ``lo`` to
    ``nw`` of ``B = A L^-T`` and of ``r + B v``, from each unit row's nonzeros."""
    s = B.shape[1]
    row = np.empty(s)
    for q in range(lo, nw):
        nrm = gradient(D, wk[q], wj[q], b, s, row)
        for a in range(s):
            B[q, a] = 0.0
        for k in range(s):
            if row[k] != 0.0:
                ak = row[k] / nrm
                for a in range(k, s):
                    B[q, a] += ak * Li[a, k]
        acc = -(G[wk[q], wj[q]] + Mg[wk[q], wj[q]]) / nrm
        for a in range(s):
            acc += B[q, a] * v[a]
        r[q] = acc


@njit(cache=True)
def ldp_step(Li, v, u):
    """``x = L^-T (u - v)``: the step of a least-distance solution ``u`` (:func:`ldp_factor`)."""
    s = v.size
    x = np.zeros(s)
    for k in range(s):
        d = u[k] - v[k]
        for a in range(k + 1):
            x[a] += Li[k, a] * d
    return x


@njit(cache=True)
def working_rows(D, b, G, Mg, wk, wj, lo, nw, A, r):
    """The QP's rows ``A dc <= r`` of the working set's entries ``lo`` to ``nw`` (``G``,
    ``Mg`` the values and margins at ``c``), each scaled to a unit gradient, into rows ``lo``
    to ``nw`` of ``A`` (capacity, s) and ``r``: a working set that only grows keeps its rows
    built."""
    s = A.shape[1]
    row = np.empty(s)
    for q in range(lo, nw):
        nrm = gradient(D, wk[q], wj[q], b, s, row)
        for a in range(s):
            A[q, a] = row[a] / nrm
        r[q] = -(G[wk[q], wj[q]] + Mg[wk[q], wj[q]]) / nrm
