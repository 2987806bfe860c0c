"""Compiled engine: RK4 with forward sensitivities, and the iteration (17), in Numba.

This file is a template. :mod:`endoik.kernels.codegen` appends it (with the two task variants below)
to the scalar model functions it generates (``model_stage``, ``model_f`` and ``model_dq`` for
one RK4 stage, ``model_out`` and ``model_k`` for the output and the Jacobian, all sparse in
A, G and C) and to the sizes the module is specialised on (``_N``, ``_M``, ``_P``, ``_R``,
``_B`` and ``_BLK``, literals; ``_B`` and ``_BLK`` are -1 when the basis size is known only at
run time), and the whole is imported as one module so that Numba caches it on disk, together
with the task errors of :mod:`endoik.kernels.task_engine` (``task_error``). It is not meant to be
called directly.

Cost: the basis values at the stage times are tabulated once per problem (``tab1``, ``tab2``,
``tab4``: t_k, t_k + h/2, t_k + h); the buffers of one RK4 pass are views of one flat
workspace, which the loop and the re-check take from their caller (the adapter allocates one
per problem) and the other entry points allocate (:func:`workspace`); the small model
functions are inlined into the RK4 loop. The
sensitivity columns are integrated in blocks of ``_BLK`` that keep the buffers in the L2 cache
(one block unless ``m b`` is very large); the posture is recomputed, identically, for each
block.

Compile cost (a cold start compiles this module): the helpers marked ``inline='always'`` are
written into their callers as text, before Numba sees the module
(:func:`endoik.kernels.inline.expand`;
each therefore ends in its only ``return``), and the functions called only from compiled code
are compiled without the wrappers that would let Python call them. Numba links the code of
a function compiled on its own into each caller's, where LLVM optimises it again and emits
it again: a thin function between two others (the forward pass around the sensitivity pass,
one RK4 step) is written into its callers, so that what it calls is not optimised once more
for it (with the basis size known only at run time, much of a cold solve).

The loop, the re-check and the functions they call are compiled without reference counting
(``_nrt=False``): they allocate nothing and work on views of their arguments (:func:`_view`),
and Numba writes no increment or decrement of an array, which was half of the loop's code.
The two exceptions allocate: the sensitivity pass its stage buffers (see
:func:`_propagate_sens`) and the rotation task its matrices. Each function says which it is:
one that does not would take the setting of the function compiled first that calls it.

The loop's tests that end it share one exit (``break``): Numba writes the clean-up of every
live variable at each exit of a loop.

Two entry points are written twice by :mod:`endoik.kernels.codegen`: ``solve_loop_task`` and
``recheck_task`` are the text of ``solve_loop`` and ``recheck`` with ``use_task = True``, so
that the task code compiles only where a task is used and neither loop is inlined into an
entry point (Numba's inlining of a function this size costs seconds of compile).

Status codes (``STATUS_*``) and inverse codes (``INV_*``) are defined once, by
:class:`endoik.Status` and the inverses' classes in :mod:`endoik.solver.strategies`;
:mod:`endoik.kernels.source` writes them at the top of the generated module, and writes the
inverses' directions with their dispatch ``_direction`` at the ``@directions`` marker below
(see :func:`endoik.kernels.codes.direction_source`).
"""

import math

import numpy as np
from numba import njit, types
from numba.extending import intrinsic
from numba.np.arrayobj import np_cfarray


@intrinsic
def _view(typingctx, arr, offset, shape):
    """A C-contiguous view of the flat array ``arr`` from element ``offset``, of ``shape`` (an
    integer or a tuple of them), that holds no reference to ``arr``: the owner must outlive
    it (the caller's array does).

    The loop and the re-check are compiled without reference counting (``_nrt=False``: Numba
    then writes no increment or decrement of any array, which in a function the size of the
    loop is about half of the code it generates) and work on such views of their arguments.
    Written as one intrinsic, so that no overload of ``carray`` is compiled for each kind of
    shape."""
    ndim = len(shape) if isinstance(shape, types.BaseTuple) else 1
    sig = types.Array(arr.dtype, ndim, "C")(arr, offset, shape)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        inner = signature.return_type(types.CPointer(arr.dtype), signature.args[2])
        return np_cfarray(context, builder, inner, [builder.gep(ary.data, [args[1]]), args[2]])

    return sig, codegen


@njit(cache=True, inline='always')
def _vector_at(buf, o, n):
    """A view of ``n`` elements of the flat ``buf`` from element ``o`` (see :func:`_view`),
    and the offset after it."""
    return _view(buf, o, n), o + n


@njit(cache=True, inline='always')
def _matrix_at(buf, o, rows, cols):
    """A (rows, cols) view of the flat ``buf`` from element ``o`` (see :func:`_view`), and the
    offset after it."""
    return _view(buf, o, (rows, cols)), o + rows * cols


#: Types of the loop's flags, counters and scalars, declared: a variable first bound to a
#: literal (``status = STATUS_RUNNING``, ``ok = False``) and later to a computed value would
#: cost Numba's type inference another pass over the whole loop, and one more for what
#: depends on it.
_LOOP_TYPES = {"status": types.int64, "evaluated": types.boolean, "ok": types.boolean,
               "okt": types.boolean, "it": types.int64,
               "evals": types.int64, "it_best": types.int64, "it_best_any": types.int64,
               "h": types.float64, "sigma": types.float64, "err": types.float64,
               "errt": types.float64, "best": types.float64, "best_any": types.float64,
               "div_bound": types.float64}
_RECHECK_TYPES = {"ok": types.boolean}


@njit(cache=True, inline='always')
def _max(a, b):
    """``max(a, b)`` as Numba computes it (``b`` if ``b > a``, else ``a``), written into its
    callers (see :func:`endoik.kernels.inline.expand`), so that no overload of the builtin is
    compiled on a cold start."""
    return b if b > a else a


@njit(cache=True, inline='always')
def _min(a, b):
    """``min(a, b)`` as Numba computes it (``b`` if ``b < a``, else ``a``); see :func:`_max`."""
    return b if b < a else a


@njit(cache=True, inline='always')
def _basis_size(b):
    """``b`` basis functions per control: the module's literal when it has one."""
    return _B if _B >= 0 else b


@njit(cache=True, inline='always')
def _configuration_size(c, mb):
    """``s = m b + p`` of ``c``: the module's literal when it knows ``p``, else the length of
    ``c`` (a module of a chain's numbers serves every number of static joints)."""
    return mb + _P if _P >= 0 else c.shape[0]


@njit(cache=True, inline='always')
def _block(mb):
    """Sensitivity columns per block: the module's literal when it has one."""
    blk = _BLK
    if _BLK < 0:
        if _N == 0 or 32 * _N * mb <= _BLOCK_ABOVE:  # as codegen.block_columns
            blk = _max(mb, 1)
        else:
            blk = _max(8, _BLOCK_BYTES // (32 * _N) // 8 * 8)
    return blk


@njit(cache=True, inline='always')
def _columns(mb):
    """Columns of the final sensitivity ``ST``: the ``m b`` of the basis rounded up to whole
    blocks (:func:`_block`)."""
    blk = _block(mb)
    return (mb + blk - 1) // blk * blk


@njit(cache=True, inline='always')
def _control_steps(n, N):
    """Steps of the stage controls ``U`` (N, 3, m): none without a platform (n = 0)."""
    return N if n > 0 else 0


@njit(cache=True, inline='always')
def _controls_at(buf, o, N):
    """The stage controls ``U`` of an N-step grid as a view of the flat ``buf`` from element
    ``o`` (see :func:`_view`), and the offset after it."""
    steps = _control_steps(_N, N)
    return _view(buf, o, (steps, 3, _M)), o + steps * 3 * _M


@njit(cache=True, inline='always')
def workspace(n, m, b, N):
    """Outputs of one RK4 pass, allocated once per solve: ``qT`` (n,) the final posture, ``ST``
    (n, m b rounded up to whole blocks) the final sensitivity, ``U`` (N, 3, m) the controls at
    the stage times of an N-step grid. (The posture itself travels as a tuple, and the
    sensitivity's stage buffers are allocated by the pass with the block's literal shape.)
    For the entry points called from Python other than the loop and the re-check, which take
    the same buffers as views of one flat workspace (see :func:`_loop_space`)."""
    cols = _columns(m * _basis_size(b))
    steps = _control_steps(n, N)
    return np.empty(n), np.empty((n, cols)), np.empty((steps, 3, _M))


@njit(cache=True, inline='always')
def _recheck_space(r, dim, n, N):
    """Length of the flat workspace of :func:`recheck` on grids of at most N steps (evaluated
    by the adapter as :func:`_loop_space` is)."""
    return n + _control_steps(n, N) * 3 * _M + r + 2 * dim + dim * r


@njit(cache=True, inline='always')
def _loop_space(r, s, dim, n, m, b, N):
    """Length of the flat workspace of :func:`solve_loop`: its vectors and matrices (see
    there) and the buffers of :func:`workspace` for an N-step grid. The adapter evaluates it
    as plain Python, helpers written in, to allocate the workspace."""
    cols = _columns(m * _basis_size(b))
    return (2 * r + 2 * r * s + 2 * dim + 2 * s + 2 * dim * r + 2 * dim * s + 2 * dim * dim
            + dim + n + n * cols + _control_steps(n, N) * 3 * _M)


@njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True, _nrt=False)
def _stage_controls(lam, tab1, tab2, tab4, m, b, U):
    """Controls at every stage time, ``U[k] = (u(t_k), u(t_k + h/2), u(t_k + h))`` (N, 3, m)
    for the N steps of the tables, from ``u = P(t) lam``."""
    b = _basis_size(b)
    for k in range(tab1.shape[0]):
        for i in range(_M):
            a1 = 0.0
            a2 = 0.0
            a4 = 0.0
            for j in range(b):
                lj = lam[i * b + j]
                a1 += lj * tab1[k, j]
                a2 += lj * tab2[k, j]
                a4 += lj * tab4[k, j]
            U[k, 0, i] = a1
            U[k, 1, i] = a2
            U[k, 2, i] = a4


@njit(cache=True, inline='always')
def _rk4_step(U, k, prm, ht, q):
    """Step k of RK4 for ``q' = G(q) u`` with the stage controls ``U[k]``: the posture ``q``
    (an n-tuple) advanced; the same arithmetic as the posture part of :func:`_sens_step`."""
    h2 = 0.5 * ht
    kq = model_f(q, U[k, 0], prm)
    acc = kq
    Y = _vec_axpy(q, h2, kq)
    kq = model_f(Y, U[k, 1], prm)
    acc = _vec_axpy(acc, 2.0, kq)
    Y = _vec_axpy(q, h2, kq)
    kq = model_f(Y, U[k, 1], prm)
    acc = _vec_axpy(acc, 2.0, kq)
    Y = _vec_axpy(q, ht, kq)
    kq = model_f(Y, U[k, 2], prm)
    return _vec_axpy(q, ht / 6.0, _vec_axpy(acc, 1.0, kq))


@njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True, _nrt=False)
def _propagate(lam, q0, prm, tab1, tab2, tab4, ht, m, b, qT, U):
    """RK4 of ``q' = G(q) P(t) lam`` over the grid of the tables; the final posture is left in
    ``qT`` (n,) (``U`` holds at least as many steps as the tables)."""
    q = _vec_load(q0)
    if _N > 0:
        _stage_controls(lam, tab1, tab2, tab4, m, b, U)
        for k in range(tab1.shape[0]):
            q = _rk4_step(U, k, prm, ht, q)
    _vec_store(q, qT)


@njit(cache=True, inline='always')
def _sens_step(q, S, U, k, tab1, tab2, tab4, b, prm, ht, dY, dk, accS, c0, c1):
    """Step k of RK4 for the posture ``q`` (an n-tuple, returned advanced) and columns
    ``c0:c1`` of its sensitivity, held in ``S`` (n, c1 - c0) and advanced in place by the same
    stages (eq. 6), with the stage controls ``U[k]`` and the buffers ``dY``, ``dk``, ``accS``
    like ``S``. Of ``dY``, the stage's sensitivity, only the rows ``model_stage`` reads are
    written (see ``model_dq``). The first stage writes its derivative into ``accS`` itself,
    where the weighted sum of the four starts (the same numbers as a copy of it; without the
    copy, LLVM packs the paper's chained form's step into about three quarters of the time).
    A module that learns the basis size at run time calls ``model_sens_step`` in its place
    (:mod:`endoik.kernels.step_source`: the same arithmetic, column by column)."""
    n = _N
    h2 = 0.5 * ht
    kq = model_stage(q, S, U[k, 0], tab1, k, b, prm, accS, c0, c1)  # the sum starts as k1
    acc = kq
    Y = _vec_axpy(q, h2, kq)
    model_dq(dY, S, accS, h2, c1 - c0)
    for w in (h2, ht):  # the two stages at t_k + h/2; the next at t_k + w
        kq = model_stage(Y, dY, U[k, 1], tab2, k, b, prm, dk, c0, c1)
        acc = _vec_axpy(acc, 2.0, kq)
        Y = _vec_axpy(q, w, kq)
        for a in range(n):
            for col in range(c1 - c0):
                accS[a, col] += 2.0 * dk[a, col]
        model_dq(dY, S, dk, w, c1 - c0)
    kq = model_stage(Y, dY, U[k, 2], tab4, k, b, prm, dk, c0, c1)
    h6 = ht / 6.0
    for a in range(n):
        for col in range(c1 - c0):
            S[a, col] += h6 * (accS[a, col] + dk[a, col])
    return _vec_axpy(q, h6, _vec_axpy(acc, 1.0, kq))


@njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True, _nrt=True)
def _propagate_sens(lam, q0, prm, tab1, tab2, tab4, ht, m, b, qT, ST, U):
    """RK4 of ``q' = G(q) P(t) lam`` together with the sensitivity ``S' = A S + B P(t)``,
    ``S(0) = 0`` (eq. 6), on the same stages: ``S`` is the exact derivative of the RK4 map.
    The final posture is left in ``qT`` (n,), ``S(T)`` in ``ST`` (n, m b rounded up to whole
    blocks). The columns go in blocks of :func:`_block` (each column's arithmetic is the same
    in any block); the columns that pad the last block stay zero (no basis function drives
    them). The stage buffers of a block are allocated here, with the block's literal shape,
    so that the compiler knows every stride (the only function of the loop compiled with
    reference counting, for this allocation): as views of the caller's workspace, a pass of
    the unicycle + 2R's 128 columns took 1.5x as long, by turns in separate processes, though
    its machine code is vectorised alike."""
    if _N == 0:
        return
    mb = _M * _basis_size(b)
    blk = _block(mb)
    B = np.empty((4, _N, blk))
    S, dY, dk, accS = B[0], B[1], B[2], B[3]
    _stage_controls(lam, tab1, tab2, tab4, m, b, U)
    q = _vec_load(q0)  # stays q0 without controls (m b = 0: q' = G(q) u = 0)
    for c0 in range(0, mb, blk):
        q = _vec_load(q0)  # the posture, recomputed identically for each block
        for a in range(_N):
            for col in range(blk):
                S[a, col] = 0.0
        for k in range(tab1.shape[0]):
            q = _sens_step(q, S, U, k, tab1, tab2, tab4, b, prm, ht, dY, dk, accS, c0,
                           c0 + blk)
        for a in range(_N):
            for col in range(blk):
                ST[a, c0 + col] = S[a, col]
    _vec_store(q, qT)


@njit(cache=True, inline='always')
def _finite(y, J, want_J, r, s):
    """Whether ``y`` (r,) (and, if wanted, ``J`` (r, s)) holds only finite numbers."""
    ok = True
    for i in range(r):
        if not math.isfinite(y[i]):
            ok = False
        if want_J:
            for col in range(s):
                if not math.isfinite(J[i, col]):
                    ok = False
    return ok


@njit(cache=True, inline='always')
def _forward_sens(c, q0, prm, tab1, tab2, tab4, ht, m, b, y, J, qT, ST, U):
    """Kinematics (2) at ``c = (lambda, x)`` into ``y`` and the Jacobian (5) into ``J``, with
    the buffers of :func:`workspace`; False if a value was not finite."""
    mb = _M * _basis_size(b)
    _propagate_sens(c[:mb], q0, prm, tab1, tab2, tab4, ht, m, b, qT, ST, U)
    model_out(qT, c[mb:], ST, prm, mb, y, J)
    return _finite(y, J, True, _R, _configuration_size(c, mb))


@njit(cache=True, inline='always')
def _forward_plain(c, q0, prm, tab1, tab2, tab4, ht, m, b, y, qT, U):
    """Kinematics (2) at ``c = (lambda, x)`` into ``y`` (no Jacobian); False if a value was not
    finite."""
    mb = _M * _basis_size(b)
    _propagate(c[:mb], q0, prm, tab1, tab2, tab4, ht, m, b, qT, U)
    model_k(qT, c[mb:], prm, y)
    return _finite(y, y, False, _R, 0)


@njit(cache=True, _nrt=True)
def forward(c, q0, prm, tab1, tab2, tab4, ht, m, b, r, want_J, y, J):
    """Kinematics (2) at ``c = (lambda, x)`` into ``y`` (r,), and if wanted the Jacobian (5)
    into ``J`` (r, s), exact for the RK4 map. Returns False if a value was not finite."""
    qT, ST, U = workspace(q0.shape[0], m, b, tab1.shape[0])
    if want_J:
        return _forward_sens(c, q0, prm, tab1, tab2, tab4, ht, m, b, y, J, qT, ST, U)
    return _forward_plain(c, q0, prm, tab1, tab2, tab4, ht, m, b, y, qT, U)


@njit(cache=True, _nrt=True)
def trajectory(c, q0, prm, tab1, tab2, tab4, ht, m, b, r, qs, ys):
    """Platform posture ``qs`` (N+1, n) and end-effector position ``ys`` (N+1, r) on the grid."""
    n = q0.shape[0]
    mb = m * _basis_size(b)
    lam = c[:mb]
    x = c[mb:]
    _qT, _ST, U = workspace(n, m, b, tab1.shape[0])
    q = _vec_load(q0)
    _vec_store(q, qs[0])
    yk = np.empty(r)
    model_k(q, x, prm, yk)
    ys[0, :] = yk
    if n > 0:
        _stage_controls(lam, tab1, tab2, tab4, m, b, U)
    for k in range(tab1.shape[0]):
        if n > 0:
            q = _rk4_step(U, k, prm, ht, q)
            _vec_store(q, qs[k + 1])
        model_k(q, x, prm, yk)
        ys[k + 1, :] = yk


@njit(cache=True, inline='always')
def _chol_solve(Dk, e, z, L, rcond, r):
    """Solve ``Dk z = e`` (r, r) for a small symmetric positive semi-definite ``Dk`` by its
    factorisation ``Dk = L D L'`` (``L`` unit lower triangular, ``D`` diagonal: Cholesky
    without its square roots, one division per pivot). ``L`` (r, r) is a buffer: its lower
    triangle receives ``L``, its diagonal ``1 / D``, its upper triangle ``(L D)'``.

    Returns False when a pivot falls below ``rcond`` times the largest diagonal entry."""
    dmax = 0.0
    for i in range(r):
        dmax = _max(dmax, abs(Dk[i, i]))
    ok = dmax != 0.0
    if ok:
        for j in range(r):
            s = Dk[j, j]
            for k in range(j):
                s -= L[j, k] * L[k, j]
            if not (s > rcond * dmax):
                ok = False
                break
            inv = 1.0 / s
            L[j, j] = inv
            for i in range(j + 1, r):
                w = Dk[i, j]
                for k in range(j):
                    w -= L[i, k] * L[k, j]
                L[j, i] = w
                L[i, j] = w * inv
    if ok:
        for i in range(r):
            s = e[i]
            for k in range(i):
                s -= L[i, k] * z[k]
            z[i] = s
        for i in range(r - 1, -1, -1):
            s = z[i] * L[i, i]
            for k in range(i + 1, r):
                s -= L[k, i] * z[k]
            z[i] = s
    return ok


@njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True, _nrt=False)
def _times(J, mptr, mrow, mval, JM):
    """``JM = J M^-1`` (r, s) over the nonzeros of ``M^-1`` only, held by columns: column
    ``col`` has the values ``mval[mptr[col]:mptr[col + 1]]`` in the rows ``mrow[...]``, rows
    ascending (see :func:`endoik.kernels.adapter.metric_columns`). That is O(r nnz): O(r s) for a
    diagonal ``M^-1`` (an orthogonal or whitened basis, R and W diagonal), O(r (m^2 b + p^2))
    for constant R and W of any kind. Each entry adds its terms from 0 in the order of the
    rows, as the dense product would, less the zero terms."""
    r = J.shape[0]
    s = mptr.shape[0] - 1
    for i in range(r):
        for col in range(s):
            acc = 0.0
            for idx in range(mptr[col], mptr[col + 1]):
                acc += J[i, mrow[idx]] * mval[idx]
            JM[i, col] = acc


@njit(cache=True, _nrt=True)
def direction(J, e, mptr, mrow, mval, euclid, inverse, kappa, rcond, d):
    """:func:`_direction`, for callers outside the compiled loop (``M^-1`` by columns, as
    :func:`_times` reads it)."""
    r, s = J.shape
    if euclid:
        JM = J
    else:
        JM = np.empty((r, s))
        _times(J, mptr, mrow, mval, JM)
    return _direction(J, JM, e, r, s, inverse, kappa, rcond, d, np.empty((r, r)),
                      np.empty((r, r)), np.empty(r))


@njit(cache=True, inline='always')
def _dexterity_direction(J, JM, e, r, s, kap, rc, d, Dk, L, z):
    """``d = M^-1 J' (kap I + J M^-1 J')^-1 e`` with ``JM = J M^-1`` (r, s), through the
    factorisation of the dexterity matrix plus ``kap I`` (:func:`_chol_solve`, pivots below
    ``rc`` times the largest diagonal entry refused): the SRI (13) with ``kap = kappa`` and
    ``rc = 0``, the pseudo-inverse with ``kap = 0`` and ``rc = rcond``. ``Dk``, ``L`` (r, r)
    and ``z`` (r,) are buffers. Returns False if the factorisation fails."""
    for i in range(r):
        for j in range(i + 1):
            acc = 0.0
            for col in range(s):
                acc += JM[i, col] * J[j, col]
            Dk[i, j] = acc
            Dk[j, i] = acc
    for i in range(r):
        Dk[i, i] += kap
    ok = _chol_solve(Dk, e, z, L, rc, r)
    if ok:
        for col in range(s):
            acc = 0.0
            for i in range(r):
                acc += JM[i, col] * z[i]
            d[col] = acc
    return ok


# @directions: the compiled inverses' _direction_<name> and the dispatch _direction(J, JM, e,
# r, s, inverse, kappa, rcond, d, Dk, L, z), written here by endoik.kernels.source from the
# declarations of endoik.kernels.codes


@njit(cache=True, _nrt=True)
def stationarity(J, e, mptr, mrow, mval, euclid):
    """:func:`_stationarity`, for callers outside the compiled loop (``M^-1`` by columns, as
    :func:`_times` reads it)."""
    r, s = J.shape
    if euclid:
        return _stationarity(J, J, e, r, s)
    JM = np.empty((r, s))
    _times(J, mptr, mrow, mval, JM)
    return _stationarity(J, JM, e, r, s)


@njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True, _nrt=False)
def _stationarity(J, JM, e, r, s):
    """``sigma = ||J* e||_M / (sqrt(tr D) ||e||)`` with ``D = J M^-1 J'``, eqs. (8), (9);
    ``JM = J M^-1`` (``J`` itself for M = I), both (r, s).

    sigma is 0 exactly at a stationary point of ``||e||^2`` with e != 0 (the gradient
    ``2 J' e`` vanishes) and is bounded below by ``sqrt(lambda_min(D) / tr D)`` otherwise."""
    num = 0.0
    tr = 0.0
    ee = 0.0
    for i in range(r):
        ee += e[i] * e[i]
    for col in range(s):
        g = 0.0
        gm = 0.0
        for i in range(r):
            g += J[i, col] * e[i]
            gm += JM[i, col] * e[i]
            tr += JM[i, col] * J[i, col]
        num += g * gm
    sigma = 0.0
    if tr > 0.0 and ee > 0.0:
        sigma = math.sqrt(_max(num, 0.0) / (tr * ee))
    return sigma


@njit(cache=True, inline='always')
def _norm(e, r):
    acc = 0.0
    for i in range(r):
        acc += e[i] * e[i]
    return math.sqrt(acc)


@njit(cache=True, inline='always')
def _residual(y, target, spec, weights, use_task, e, Ey):
    """Task error ``e`` of the raw output ``y`` (eq. 10) and ``Ey = de/dy`` (with a task, see
    ``task_error``); without one ``e = y - y_d`` and ``Ey`` is left alone. Inlined with a
    literal ``use_task``, so that the task code compiles only where a task is used."""
    if use_task:
        task_error(spec, y, target, weights, e, Ey)
    else:
        for i in range(_R):
            e[i] = y[i] - target[i]


@njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True, _nrt=False)
def _chain(Ey, J, Je):
    """``Je = Ey J``: the Jacobian of the task error, (dim, s)."""
    for i in range(Je.shape[0]):
        for col in range(Je.shape[1]):
            acc = 0.0
            for k in range(J.shape[0]):
                acc += Ey[i, k] * J[k, col]
            Je[i, col] = acc


@njit(cache=True, inline='always')
def _unpacked(pk, ipk):
    """The problem's constant arrays as views (see :func:`_view`) of its two packs,
    written by :meth:`endoik.kernels.adapter.Engine.packs`: ``pk`` (float64) holds ``q0`` (n),
    ``prm``, ``tab1``, ``tab2``, ``tab4`` (N, b each), the nonzeros of ``M^-1`` by columns
    (none for M = I) and the task weights, flat and in that order; ``ipk`` (int64) their sizes
    ``(N, b, len(prm), rows of M^-1, its nonzeros, len(weights), rows of spec)``, the task spec
    (rows, 4), the column starts of ``M^-1`` (rows + 1) and the row of each nonzero (see
    :func:`_times`). One argument for ten: each array argument of a compiled function costs
    its call about 50 ns."""
    N, bt, npr, nM, nnz, nw, ns = ipk[0], ipk[1], ipk[2], ipk[3], ipk[4], ipk[5], ipk[6]
    q0, o = _vector_at(pk, 0, _N)
    prm, o = _vector_at(pk, o, npr)
    tab1, o = _matrix_at(pk, o, N, bt)
    tab2, o = _matrix_at(pk, o, N, bt)
    tab4, o = _matrix_at(pk, o, N, bt)
    mval, o = _vector_at(pk, o, nnz)
    weights, o = _vector_at(pk, o, nw)
    spec, o = _matrix_at(ipk, 7, ns, 4)
    mptr, o = _vector_at(ipk, o, nM + 1)
    mrow, o = _vector_at(ipk, o, nnz)
    return q0, prm, tab1, tab2, tab4, mptr, mrow, mval, spec, weights


@njit(cache=True, locals=_LOOP_TYPES, _nrt=False)
def solve_loop(c, target, pk, ipk, ht, m, b, euclid, iopt, fopt, errors, stats, e_out, y_out,
               ws):
    """Iteration (17) ``c <- c - h J^#(c) e`` in place, from iteration ``iopt[2]`` up to
    ``iopt[3]``, with ``e = K(c) - y_d`` (dim = r; the task's spec and weights unused). The
    problem's grid, tables and metric come packed in ``pk`` and ``ipk`` (see :func:`_unpacked`).

    ``iopt`` (int64): inverse code, adaptive (0/1), first iteration, last iteration of this
    call, max_iter, record (0/1), stall window W. ``fopt`` (float64): kappa, h, tol, div_bound
    (< 0: ``1e8 max(1, ||e0||)``), h_max, grow, shrink, h_min, rcond, stall sigma, stall
    progress. ``errors[k]`` receives ``||e_k||`` when recording; ``e_out`` (dim,) the final error
    and ``y_out`` (r,) the final raw output ``K(c)``. ``stats`` (6,) holds on return: the
    current step h, the iteration count, the kinematics evaluations (added to), the final
    error norm, the divergence bound used, the stationarity of the last iterate. ``ws`` is
    the loop's workspace, flat, of at least :func:`_loop_space` numbers: every vector and
    matrix of the loop is a view of it (compiled without reference counting, the loop
    allocates nothing). Returns a ``STATUS_*`` code (``STATUS_RUNNING`` when the last
    iteration of this call is reached first), or, without running, -1 (-2) when ``target``
    (``c``) is not finite and -3 when ``ws`` is too short.

    Stalled: ``||e||`` stopped decreasing. Either the stationarity (see
    :func:`stationarity`) is exactly 0 (a stationary point of ``||e||^2``); or it is below
    ``fopt[9]`` and the best ``||e||`` has not improved by the relative margin ``fopt[10]``
    for W iterations (a stationary point approached); or the best ``||e||`` has not improved
    at all (relative 1e-12) for 20 W iterations (a cycle). The caller tells them apart by the
    stationarity left in ``stats[5]``.

    ``solve_loop_task`` is the same loop with the task error ``task_error(spec, y, y_d,
    weights)`` (dim,) and its Jacobian ``Ey J``."""
    use_task = False  # solve_loop_task: the same text with True (written by codegen)
    r = _R  # literals (s too, when the module is specialised on the basis size)
    s = _configuration_size(c, _M * _basis_size(b))
    dim = e_out.shape[0] if use_task else _R
    inverse = iopt[0]
    adaptive = iopt[1] != 0
    it0 = iopt[2]
    it_end = iopt[3]
    max_iter = iopt[4]
    record = iopt[5] != 0
    W = iopt[6]
    kappa = fopt[0]
    h = fopt[1]
    tol = fopt[2]
    div_bound = fopt[3]
    h_max = fopt[4]
    grow = fopt[5]
    shrink = fopt[6]
    h_min = fopt[7]
    rcond = fopt[8]
    stall_sigma = fopt[9]
    stall_progress = fopt[10]
    for i in range(target.shape[0]):
        if not math.isfinite(target[i]):
            return -1  # the caller's checks name the parameter
    for col in range(s):
        if not math.isfinite(c[col]):
            return -2
    N = ipk[0]
    cols = _columns(m * _basis_size(b))
    space = _loop_space(r, s, dim, _N, m, b, N)  # a call of its own is written out
    if ws.shape[0] < space:
        return -3
    y, o = _vector_at(ws, 0, r)
    yt, o = _vector_at(ws, o, r)
    J, o = _matrix_at(ws, o, r, s)
    Jt, o = _matrix_at(ws, o, r, s)
    e, o = _vector_at(ws, o, dim)
    et, o = _vector_at(ws, o, dim)
    d, o = _vector_at(ws, o, s)
    ct, o = _vector_at(ws, o, s)
    Ey, o = _matrix_at(ws, o, dim, r)
    Eyt, o = _matrix_at(ws, o, dim, r)
    Je, o = _matrix_at(ws, o, dim, s)
    JM, o = _matrix_at(ws, o, dim, s)
    Dk, o = _matrix_at(ws, o, dim, dim)
    L, o = _matrix_at(ws, o, dim, dim)
    z, o = _vector_at(ws, o, dim)
    qT, o = _vector_at(ws, o, _N)
    ST, o = _matrix_at(ws, o, _N, cols)
    U, o = _controls_at(ws, o, N)
    q0, prm, tab1, tab2, tab4, mptr, mrow, mval, spec, weights = _unpacked(pk, ipk)
    evals = 0
    for col in range(s):
        ct[col] = c[col]
    evaluated = False  # whether c has been evaluated in this call
    status = STATUS_RUNNING
    it = it0
    sigma = 1.0
    best = math.inf
    it_best = it0
    best_any = math.inf
    it_best_any = it0
    err = math.inf
    ok = False
    while True:
        # the one evaluation: of c itself first, then of each trial c - h d
        okt = _forward_sens(ct, q0, prm, tab1, tab2, tab4, ht, m, b, yt, Jt, qT, ST, U)
        evals += 1
        _residual(yt, target, spec, weights, use_task, et, Eyt)
        errt = _norm(et, dim)
        if evaluated:
            if adaptive and not (okt and errt < err):
                h *= shrink
                if h < h_min:
                    # no step lowers ||e||: at a stationary point that is a stall
                    if W > 0 and sigma < stall_sigma:
                        status = STATUS_STALLED
                    else:
                        status = STATUS_STEP_UNDERFLOW
                    break
                for col in range(s):
                    ct[col] = c[col] - h * d[col]
                continue
            it += 1
            if record:
                errors[it] = errt
            if adaptive:
                h = _min(h * grow, h_max)
        # accept the evaluated point (the buffers change roles; no copies)
        for col in range(s):
            c[col] = ct[col]
        y, yt = yt, y
        J, Jt = Jt, J
        e, et = et, e
        Ey, Eyt = Eyt, Ey
        ok = okt
        err = errt
        if use_task:
            _chain(Ey, J, Je)
            G = Je
        else:
            G = J
        if not evaluated:
            evaluated = True
            if record and it0 == 0:
                errors[0] = err
            if div_bound < 0.0:
                div_bound = 1e8 * _max(1.0, err) if math.isfinite(err) else math.inf
        # the tests in their order, each ending the loop with its status; one exit for all
        # (each exit of a loop costs the compile a copy of the clean-up of every live variable)
        if not ok or not math.isfinite(err):
            status = STATUS_NON_FINITE
        elif err <= tol:
            status = STATUS_CONVERGED
        elif err > div_bound:
            status = STATUS_DIVERGED
        else:
            if euclid:
                GM = G
            else:
                _times(G, mptr, mrow, mval, JM)
                GM = JM
            if W > 0:
                sigma = _stationarity(G, GM, e, dim, s)
                if sigma == 0.0:
                    status = STATUS_STALLED
                else:
                    if err < best * (1.0 - stall_progress):
                        best = err
                        it_best = it
                    if err < best_any * (1.0 - 1e-12):
                        best_any = err
                        it_best_any = it
                    if ((sigma < stall_sigma and it - it_best >= W)
                            or it - it_best_any >= 20 * W):
                        status = STATUS_STALLED
            if status == STATUS_RUNNING:
                if it >= max_iter:
                    status = STATUS_MAX_ITER
                elif it < it_end:  # noqa: SIM102 (a call in a condition stays a call)
                    if not _direction(G, GM, e, dim, s, inverse, kappa, rcond, d, Dk, L, z):
                        status = STATUS_SINGULAR
        if status != STATUS_RUNNING or it >= it_end:
            break
        for col in range(s):
            ct[col] = c[col] - h * d[col]
    for i in range(dim):
        e_out[i] = e[i]
    for i in range(r):
        y_out[i] = y[i]
    stats[0] = h
    stats[1] = it
    stats[2] += evals
    stats[3] = err
    stats[4] = div_bound
    stats[5] = sigma
    return status


@njit(cache=True, inline='always')
def _batch(C, targets, pk, ipk, ht, m, b, euclid, iopt, fopt, div_bounds, errors, statuses,
           stats, E, Yout, lo, hi, fo, ws, use_task):
    for i in range(lo, hi):
        for k in range(fopt.shape[0]):
            fo[k] = fopt[k]
        fo[3] = div_bounds[i]
        stats[i, 0] = fopt[1]
        stats[i, 2] = 0.0
        if use_task:
            statuses[i] = solve_loop_task(C[i], targets[i], pk, ipk, ht, m, b, euclid, iopt, fo,
                                          errors[i], stats[i], E[i], Yout[i], ws)
        else:
            statuses[i] = solve_loop(C[i], targets[i], pk, ipk, ht, m, b, euclid, iopt, fo,
                                     errors[i], stats[i], E[i], Yout[i], ws)


@njit(cache=True, nogil=True, _nrt=False)
def solve_batch(C, targets, pk, ipk, ht, m, b, euclid, iopt, fopt, div_bounds, errors,
                statuses, stats, E, Yout, lo, hi, fo, ws):
    """Independent solves of the rows ``lo`` to ``hi - 1`` of ``C`` and ``targets``, each as
    :func:`solve_loop` from iteration 0 to the limit with the divergence bound
    ``div_bounds[i]``; ``C`` is updated in place, ``E`` (P, dim) receives the final errors and
    ``Yout`` (P, r) the final raw outputs. ``fo`` (as ``fopt``) and ``ws`` (see
    :func:`solve_loop`) are the caller's scratch. Releases the GIL: the adapter runs ranges of
    rows on threads, each with its own ``fo`` and ``ws`` (a plain loop: with Numba's
    ``parallel=True`` the first batch of a model compiled for seconds longer)."""
    _batch(C, targets, pk, ipk, ht, m, b, euclid, iopt, fopt, div_bounds, errors, statuses,
           stats, E, Yout, lo, hi, fo, ws, False)


@njit(cache=True, nogil=True, _nrt=False)
def solve_batch_task(C, targets, pk, ipk, ht, m, b, euclid, iopt, fopt, div_bounds, errors,
                     statuses, stats, E, Yout, lo, hi, fo, ws):
    """:func:`solve_batch` with the task error (see :func:`solve_loop_task`)."""
    _batch(C, targets, pk, ipk, ht, m, b, euclid, iopt, fopt, div_bounds, errors, statuses,
           stats, E, Yout, lo, hi, fo, ws, True)


@njit(cache=True, locals=_RECHECK_TYPES, _nrt=False)
def recheck(C, targets, q0, prm, tab1, tab2, tab4, ht, tab1f, tab2f, tab4f, htf, m, b, r, spec,
            weights, out, ws):
    """The motion of every row of ``C`` re-evaluated from ``c`` alone: on the RK4 grid
    (``tab*``, ``ht``) and on a finer one (``tab*f``, ``htf``). ``out[i]`` (2 + dim) receives
    ``||e||`` on the grid, the discretisation estimate ``(16/15) ||e_N - e_fine||`` (RK4 is
    of order 4: the factor for a grid twice as fine) and ``e`` itself; infinity where a value
    is not finite. ``e = K(c) - y_d``; ``recheck_task`` uses the task error
    ``task_error(spec, y, y_d, weights)``. ``ws`` is the workspace, flat, of at least
    :func:`_recheck_space` numbers (compiled without reference counting, as the loop, this
    allocates nothing). Returns 0, or -3 without running when ``ws`` is too short."""
    use_task = False  # recheck_task: the same text with True (written by codegen)
    P = C.shape[0]
    dim = out.shape[1] - 2
    N = _max(tab1.shape[0], tab1f.shape[0])
    space = _recheck_space(r, dim, _N, N)
    if ws.shape[0] < space:
        return -3
    qT, o = _vector_at(ws, 0, _N)
    U, o = _controls_at(ws, o, N)
    y, o = _vector_at(ws, o, r)
    e, o = _vector_at(ws, o, dim)
    e2, o = _vector_at(ws, o, dim)
    Ey, o = _matrix_at(ws, o, dim, r)
    mb = _M * _basis_size(b)
    for i in range(P):
        lam = C[i, :mb]
        x = C[i, mb:]
        ok = True
        for g in range(2):
            if g == 0:
                _propagate(lam, q0, prm, tab1, tab2, tab4, ht, m, b, qT, U)
            else:
                _propagate(lam, q0, prm, tab1f, tab2f, tab4f, htf, m, b, qT, U)
            model_k(qT, x, prm, y)
            for k in range(r):
                if not math.isfinite(y[k]):
                    ok = False
            _residual(y, targets[i], spec, weights, use_task, e if g == 0 else e2, Ey)
        err = _norm(e, dim)
        acc = 0.0
        for k in range(dim):
            acc += (e[k] - e2[k]) * (e[k] - e2[k])
        delta = (16.0 / 15.0) * math.sqrt(acc)
        if not math.isfinite(err):
            err = math.inf
        if not ok or not math.isfinite(delta):
            delta = math.inf
        out[i, 0] = err
        out[i, 1] = delta
        for k in range(dim):
            out[i, 2 + k] = e[k]
    return 0


@njit(cache=True, _nrt=True)
def trajectory_sens(c, q0, prm, tab1, tab2, tab4, ht, m, b, r, qs, Ss):
    """Postures ``qs`` (N+1, n) and sensitivities ``Ss`` (N+1, n, m b), ``S_k = dq_k/dlambda``,
    at every grid point, from the RK4 pass of :func:`forward` (the same stages, so ``Ss[k]`` is
    the exact derivative of the discrete ``q_k``); linearises constraints along the motion."""
    n = q0.shape[0]
    mb = m * _basis_size(b)
    N = tab1.shape[0] if n > 0 else 0
    lam = c[:mb]
    _qT, _ST, U = workspace(n, m, b, N)
    B = np.empty((4, n, mb))
    S, dY, dk, accS = B[0], B[1], B[2], B[3]
    q = _vec_load(q0)
    _vec_store(q, qs[0])
    for a in range(n):
        for col in range(mb):
            S[a, col] = 0.0
            Ss[0, a, col] = 0.0
    if n > 0:
        _stage_controls(lam, tab1, tab2, tab4, m, b, U)
    for k in range(N):
        q = _sens_step(q, S, U, k, tab1, tab2, tab4, b, prm, ht, dY, dk, accS, 0, mb)
        _vec_store(q, qs[k + 1])
        for a in range(n):
            for col in range(mb):
                Ss[k + 1, a, col] = S[a, col]
