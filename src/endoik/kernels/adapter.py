"""The one adapter to the compiled engine: only this module knows the kernels' argument order.

A :class:`~endoik.problem.problem.Problem` owns one :class:`Engine`; every other module calls the
problem's methods (or this adapter's), never a kernel by position.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numba
import numpy as np
from numpy.typing import NDArray

from endoik._validate import own
from endoik.kernels.codegen import load_kernels, slp_vectorised

if TYPE_CHECKING:
    from endoik.problem.problem import Problem
    from endoik.problem.whitening import Whitening

__all__ = ["Engine", "LoopOptions", "compile_seconds"]

Array = NDArray[np.float64]

#: Field order of the compiled loop's integer and float option arrays (see engine.solve_loop).
_IOPT = ("inverse", "adaptive", "it0", "it_end", "max_iter", "record", "stall_window")
_FOPT = ("kappa", "h", "tol", "div_bound", "h_max", "grow", "shrink", "h_min", "rcond",
         "stall_sigma", "stall_progress")


class LoopOptions:
    """The compiled loop's options as two arrays, filled by name.

    Parameters
    ----------
    **values : float
        Options by name: the integer ones (``inverse``, ``adaptive``, ``it0``, ``it_end``,
        ``max_iter``, ``record``, ``stall_window``) go to ``iopt``, the others to ``fopt``.
    """

    def __init__(self, **values: float) -> None:
        self.iopt = np.zeros(len(_IOPT), dtype=np.int64)
        self.fopt = np.zeros(len(_FOPT), dtype=np.float64)
        for key, val in values.items():
            self[key] = val

    def __setitem__(self, key: str, value: float) -> None:
        if key in _IOPT:
            self.iopt[_IOPT.index(key)] = int(value)
        else:
            self.fopt[_FOPT.index(key)] = float(value)

    def __getitem__(self, key: str) -> float:
        if key in _IOPT:
            return int(self.iopt[_IOPT.index(key)])
        return float(self.fopt[_FOPT.index(key)])


def compiled(kernel: Any) -> Any:
    """The compiled function behind a Numba dispatcher with exactly one signature.

    Calling it skips the dispatcher's matching of the arguments' types: its callers pass
    exactly the types it was compiled for, C-contiguous writable float64 and int64 arrays (see
    :func:`endoik._validate.own`), as the one call through the dispatcher before it did.

    Parameters
    ----------
    kernel : object
        A Numba dispatcher (or any callable).

    Returns
    -------
    object
        The entry point of its one compiled signature, else ``kernel`` itself.
    """
    overloads = getattr(kernel, "overloads", None)
    if overloads is None or len(overloads) != 1:
        return kernel
    return next(iter(overloads.values())).entry_point


#: The type of a compiled function's entry point (a builtin function).
_ENTRY = type(len)
_empty = np.empty


@contextlib.contextmanager
def vectorised() -> Iterator[None]:
    """LLVM's SLP vectorizer on while endoik's kernels compile, unless ``NUMBA_SLP_VECTORIZE``
    says otherwise (:func:`endoik.kernels.codegen.slp_vectorised`; the kernel module's text records
    which, so that its cache entry is compiled one way). It packs the same operation on
    neighbouring sensitivity columns into one vector instruction, which shortens an iteration
    (Numba leaves it off by default). The numbers are the same: without fast-math LLVM neither
    reassociates nor contracts, so each lane does the scalar code's arithmetic. Numba reads
    the setting when it builds each compile's pass managers; it is restored afterwards.

    Returns
    -------
    contextlib.AbstractContextManager
        A context manager; the setting holds inside its block.
    """
    config: Any = numba.config
    old = config.SLP_VECTORIZE
    config.SLP_VECTORIZE = int(slp_vectorised())
    try:
        yield
    finally:
        config.SLP_VECTORIZE = old


def _call(kernel: Any, *args: Any) -> Any:
    """``kernel(*args)``: its first call in this process, which compiles it (or loads it from
    the cache), under :func:`vectorised`."""
    if type(kernel) is _ENTRY or getattr(kernel, "overloads", True):  # compiled, or no dispatcher
        return kernel(*args)
    with vectorised():
        return kernel(*args)


def metric_columns(Minv: Array) -> tuple[NDArray[np.int64], NDArray[np.int64], Array]:
    """``M^-1`` of the inner product (3) by columns, its nonzeros only, as the compiled
    ``J M^-1`` reads it.

    A metric of the inner product (3) is block diagonal (controls, joints), and with constant
    R and W a Kronecker product within the controls' block, so it is sparse for any basis but
    one whose Gram matrix is full.

    Parameters
    ----------
    Minv : ndarray, shape (s, s)
        ``M^-1``.

    Returns
    -------
    tuple of ndarray
        ``(mptr, mrow, mval)``: column ``j`` holds ``mval[mptr[j]:mptr[j + 1]]`` in the rows
        ``mrow[mptr[j]:mptr[j + 1]]``, ascending.
    """
    cols, rows = np.nonzero(Minv.T)  # by columns, rows ascending within each
    mptr = np.zeros(Minv.shape[1] + 1, dtype=np.int64)
    np.cumsum(np.bincount(cols, minlength=Minv.shape[1]), out=mptr[1:])
    return mptr, rows.astype(np.int64), np.ascontiguousarray(Minv[rows, cols], dtype=np.float64)


#: What the loop and the re-check return, without running, for a workspace too short.
_SHORT = -3


def _checked(code: int, kernel: str) -> int:
    """``code``, returned by ``kernel`` (the loop or the re-check), unless it says that the
    workspace the adapter gave was too short: an internal error, raised."""
    if code == _SHORT:
        raise RuntimeError(f"endoik: the compiled {kernel}'s workspace is too short (an "
                           "internal error)")
    return code


#: Where the loop's first iteration number lies in its integer options.
_IT0 = _IOPT.index("it0")


def _back(white: Whitening, c: Array, given: Array, unchanged: bool) -> None:
    """``c`` of a loop run in whitened coordinates back in the caller's: ``given`` itself
    when the loop accepted no step (so that a start that already solves the problem comes back
    bit for bit), else ``T^-1 c``."""
    if unchanged:
        c[...] = given
    else:
        white.colour(c)


#: The threads of :func:`_in_threads`, with the process and the count they were made for.
_POOL: tuple[int, int, ThreadPoolExecutor] | None = None


def _pool(threads: int) -> ThreadPoolExecutor:
    """A pool of ``threads`` threads, kept between batches (made anew in a forked child,
    which has none of its parent's threads)."""
    global _POOL
    if _POOL is None or _POOL[:2] != (os.getpid(), threads):
        if _POOL is not None and _POOL[0] == os.getpid():
            _POOL[2].shutdown(wait=False)
        _POOL = (os.getpid(), threads, ThreadPoolExecutor(threads, "endoik-batch"))
    return _POOL[2]


def set_threads(threads: int) -> None:
    """Run batches on at most ``threads`` threads.

    Parameters
    ----------
    threads : int
        The most threads; no more than Numba's ``NUMBA_NUM_THREADS`` (which Numba fixes from
        the environment at its import) and at least one are used.
    """
    # numba.config sets NUMBA_NUM_THREADS at import time, so the type checker cannot see it
    most = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
    numba.set_num_threads(max(1, min(threads, most)))


def _in_threads(run: Any, args: tuple, P: int, space: int, nopt: int) -> None:
    """``run(*args, lo, hi, fo, ws)`` over the rows ``0:P`` in ranges, on Numba's number of
    threads (one: here). A thread takes the next range when it is done with one (rows take
    different numbers of iterations), so there are four ranges per thread; each range gets a
    workspace ``ws`` of ``space`` numbers and an option buffer ``fo`` of ``nopt``."""
    threads = max(1, min(numba.get_num_threads(), P))
    if threads == 1:
        run(*args, 0, P, np.empty(nopt), np.empty(space))
        return
    chunk = -(-P // (4 * threads))

    def rows(lo: int) -> None:
        run(*args, lo, min(lo + chunk, P), np.empty(nopt), np.empty(space))

    for _ in _pool(threads).map(rows, range(0, P, chunk)):
        pass


class CompileTimer:
    """Seconds Numba spends compiling (or loading from its cache) while the timer is
    installed: the top-level spans of its ``numba:compile`` events, nested compiles (a kernel
    that calls another) counted once."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._depth = 0
        self._t0 = 0.0

    def on_start(self, _event: Any) -> None:
        if self._depth == 0:
            self._t0 = time.perf_counter()
        self._depth += 1

    def on_end(self, _event: Any) -> None:
        self._depth -= 1
        if self._depth == 0:
            self.seconds += time.perf_counter() - self._t0


#: The process's one compile timer, listening to Numba's compile events from its first use.
_TIMER: CompileTimer | None = None


def compile_seconds() -> float:
    """Seconds Numba has spent compiling (or loading from its cache) in this process since
    this function's first call, top-level spans only (see :class:`CompileTimer`).

    The listener is installed once, at the first call, and stays: a solve reads the total
    before and after instead of installing a listener of its own.

    Returns
    -------
    float
        The running total; the difference of two readings is the compiles between them.
    """
    timer = _TIMER
    if timer is None:
        timer = _install_timer()
    return timer.seconds


def _install_timer() -> CompileTimer:
    global _TIMER
    from numba.core import event

    timer = CompileTimer()

    class _Listener(event.Listener):  # type: ignore[misc]
        def on_start(self, ev: Any) -> None:
            timer.on_start(ev)

        def on_end(self, ev: Any) -> None:
            timer.on_end(ev)

    event.register("numba:compile", _Listener())
    _TIMER = timer
    return timer


class _Span:
    """The compile seconds since it was made (:func:`compile_timer`'s value)."""

    def __init__(self) -> None:
        self._start = compile_seconds()

    @property
    def seconds(self) -> float:
        return compile_seconds() - self._start


@contextlib.contextmanager
def compile_timer() -> Iterator[_Span]:
    """The compile seconds of the block: an object whose ``seconds`` counts the compiles
    since the block began (:func:`compile_seconds`).

    Returns
    -------
    contextlib.AbstractContextManager
        A context manager whose value has the attribute ``seconds``.
    """
    yield _Span()


class Engine:
    """Compiled kernels of one problem (its model, basis tables, grid and metric).

    Parameters
    ----------
    problem : Problem
        The problem; its kernel module is loaded on first use.
    """

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self._module: ModuleType | None = None
        #: Seconds spent generating or loading the module, not yet reported by a solve.
        self._unreported = 0.0
        #: The loop kernel and the problem's arguments to it, gathered on first use.
        self._loop_args: tuple | None = None
        #: The problem's whitening, read with the loop's arguments.
        self._white: Whitening | None = None
        #: ``(arguments, dim, r)``: the loop's arguments once its compiled entry is in them, for
        #: a problem without whitening (see :meth:`run_loop`).
        self._quick: tuple | None = None
        self._metric: tuple[NDArray[np.int64], NDArray[np.int64], Array] | None = None

    @property
    def module(self) -> ModuleType:
        """The compiled kernel module, specialised on the basis size or serving every one (see
        :func:`~endoik.kernels.codegen.load_kernels`; generated and cached on first use)."""
        if self._module is None:
            t0 = time.perf_counter()
            self._module = load_kernels(self.problem.model, self.problem.b)
            self._unreported += time.perf_counter() - t0
        return self._module

    def take_load_s(self) -> float:
        """Seconds spent generating (SymPy's code) or loading the kernel module that no solve
        reported yet (loading it now if needed); each second is reported once."""
        _ = self.module
        out, self._unreported = self._unreported, 0.0
        return out

    def _grid(self) -> tuple:
        p = self.problem
        return (p.q0, p.prm, p.tab1, p.tab2, p.tab4, p.ht, p.m, p.b)

    def forward(self, c: Array, want_J: bool) -> tuple[bool, Array, Array]:
        """``(finite, K(c), J(c))``, eqs. (2) and (5); ``J`` is (r, 0) unless wanted."""
        p = self.problem
        y = np.empty(p.r)
        J = np.empty((p.r, p.s if want_J else 0))
        ok = _call(self.module.forward, c, *self._grid(), p.r, want_J, y, J)
        return bool(ok), y, J

    def trajectory(self, c: Array) -> tuple[Array, Array]:
        """Postures (N+1, n) and outputs (N+1, r) on the RK4 grid."""
        p = self.problem
        N = p.steps if p.n else 0
        qs = np.zeros((N + 1, p.n))
        ys = np.zeros((N + 1, p.r))
        _call(self.module.trajectory, c, *self._grid(), p.r, qs, ys)
        return qs, ys

    def trajectory_sensitivities(self, c: Array) -> tuple[Array, Array]:
        """Postures (N+1, n) and sensitivities ``S_k = dq_k/dlambda`` (N+1, n, m b) at every
        grid point, from the RK4 pass of :meth:`forward` (for constraints along the motion)."""
        p = self.problem
        N = p.steps if p.n else 0
        qs = np.zeros((N + 1, p.n))
        Ss = np.zeros((N + 1, p.n, p.m * p.b))
        _call(self.module.trajectory_sens, own(np.asarray(c, dtype=np.float64)), *self._grid(),
              p.r, qs, Ss)
        return qs, Ss

    def direction(self, J: Array, e: Array, code: int, kappa: float, rcond: float
                  ) -> Array | None:
        """``J^# e`` for the inverse ``code`` (eqs. (8), (13)), or None if it does not exist."""
        p = self.problem
        d = np.empty(p.s)
        ok = _call(self.module.direction, J, e, *self.metric(), p.euclid, code, kappa, rcond, d)
        return d if ok else None

    def stationarity(self, J: Array, e: Array) -> float:
        """``||J* e||_M / (sqrt(tr D) ||e||)``, 0 at a stationary point of ``||e||^2``."""
        p = self.problem
        return float(_call(self.module.stationarity, J, e, *self.metric(), p.euclid))

    def metric(self) -> tuple[NDArray[np.int64], NDArray[np.int64], Array]:
        """The problem's ``M^-1`` by columns (see :func:`metric_columns`), kept."""
        if self._metric is None:
            p = self.problem
            self._metric = metric_columns(np.zeros((0, 0)) if p.euclid else p.Minv)
        return self._metric

    def _task(self) -> tuple:
        p = self.problem
        task = p.task
        if task is None:
            return np.zeros((0, 4), dtype=np.int64), np.zeros(0), False
        return task.spec, task.weights, True

    def solve_loop(self, c: Array, target: Array, iopt: NDArray[np.int64], fopt: Array,
                   errors: Array, stats: Array, e_out: Array, y_out: Array) -> int:
        """Run the compiled iteration (17) in place on ``c``; returns the status code, or a
        negative code when ``target`` or ``c`` is not finite (nothing is run then).

        ``target`` is the problem's flat target (see :meth:`Problem.target`), ``iopt`` and
        ``fopt`` the arrays of :class:`LoopOptions`; ``e_out`` (dim,) receives the final task
        error and ``y_out`` (r,) the final raw output."""
        args = self._loop_args
        if args is None or args[-1] is not self._module:
            args = self._arguments()
        kernel, pk, ipk, ht, m, b, euclid, ws, _ = args
        white = self._white
        if white is None and type(kernel) is _ENTRY:  # the common call: the compiled entry
            entry: Any = kernel
            code = entry(c, target, pk, ipk, ht, m, b, euclid, iopt, fopt, errors, stats,
                          e_out, y_out, ws)
            return code if code != _SHORT else _checked(code, "loop")
        if white is not None:
            given = c.copy()
            white.whiten(c)
        code = _checked(int(_call(kernel, c, target, pk, ipk, ht, m, b, euclid, iopt, fopt,
                                  errors, stats, e_out, y_out, ws)), "loop")
        if white is not None:
            _back(white, c, given, int(stats[1]) == int(iopt[_IT0]))
        if type(kernel) is not _ENTRY:  # after this first call, the compiled function itself
            args = self._loop_args = (compiled(kernel), *args[1:])
            if white is None and type(args[0]) is _ENTRY:
                self._quick = (args, self.problem.dim, self.problem.r)
        return code

    def run_loop(self, c0: Array, target: Array, iopt: NDArray[np.int64], fopt: Array,
                 stats0: Array, length: int
                 ) -> tuple[int, Array, Array, Array, Array, Array] | None:
        """:meth:`solve_loop` from a copy of ``c0`` on new buffers: the record of ``||e||`` of
        ``length``, the statistics copied from ``stats0``, the final error and output.

        Returns
        -------
        tuple or None
            ``(code, c, errors, stats, e, y)``; None, and nothing run, until a call of
            :meth:`solve_loop` has compiled the loop, for a problem with whitening, and while
            seconds of loading are not reported (:meth:`take_load_s`): no compile or load
            is then left to a call that returns a tuple.
        """
        quick, args = self._quick, self._loop_args
        if quick is None or quick[0] is not args or args[-1] is not self._module or \
                self._unreported:
            return None
        entry, pk, ipk, ht, m, b, euclid, ws, _ = args
        c, errors, stats, e, y = c0.copy(), _empty(length), stats0.copy(), _empty(quick[1]), \
            _empty(quick[2])
        code = entry(c, target, pk, ipk, ht, m, b, euclid, iopt, fopt, errors, stats, e, y, ws)
        if code == _SHORT:
            _checked(code, "loop")
        return code, c, errors, stats, e, y

    def _arguments(self) -> tuple:
        """The loop kernel and the problem's arguments to it, gathered once (until the
        problem or the module changes): the packs, the grid and the loop's workspace.

        One workspace serves every call of the loop on this problem: a call holds the GIL
        until it returns (the kernels do not release it), and it is scratch, read by nothing
        after the call. Its length is the module's ``_loop_space`` of the problem's sizes,
        evaluated as plain Python (the generated text has its helpers written in)."""
        args = self._loop_args
        if args is None or args[-1] is not self._module:
            p = self.problem
            module = self.module
            kernel = module.solve_loop_task if self._task()[2] else module.solve_loop
            space = module._loop_space.py_func(p.r, p.s, p.dim, p.n, p.m, p.b, p.tab1.shape[0])
            self._white = p.whitening
            args = self._loop_args = (kernel, *self.packs(), p.ht, p.m, p.b, p.euclid,
                                      np.empty(space), module)
        return args

    def packs(self) -> tuple[Array, NDArray[np.int64]]:
        """The problem's constant arrays for the compiled loop, packed into two (see
        ``engine._unpacked``): ``q0``, the parameters, the three basis tables, the nonzeros of
        ``M^-1`` by columns (none for M = I, which the loop never reads) and the task weights,
        flat in one float array; their sizes, the task spec and where the nonzeros lie in one
        int array. With a whitened metric (see :mod:`endoik.problem.whitening`) the tables and
        ``M^-1`` are those of the orthonormalised basis."""
        p = self.problem
        spec, weights, _use_task = self._task()
        tabs: tuple[Array, ...] = (p.tab1, p.tab2, p.tab4)
        if p.whitening is not None:  # the loop runs in the orthonormalised basis
            mptr, mrow, mval = metric_columns(p.whitening.Minv)
            tabs = p.white_tabs
        else:
            mptr, mrow, mval = self.metric()
        pk = np.concatenate([np.ravel(a) for a in (p.q0, p.prm, *tabs, mval, weights)],
                            dtype=np.float64)
        rows, cols = p.tab1.shape
        ipk = np.concatenate([[rows, cols, p.prm.size, mptr.size - 1, mrow.size, weights.size,
                               spec.shape[0]], np.ravel(spec), mptr, mrow], dtype=np.int64)
        return pk, ipk

    def solve_batch(self, C: Array, Y: Array, opts: LoopOptions, div_bounds: Array,
                    errors: Array, statuses: NDArray[np.int64], stats: Array, E: Array,
                    Yout: Array) -> None:
        """Run :meth:`solve_loop` on every row of ``C`` and ``Y``, in place, on Numba's number
        of threads (:func:`numba.get_num_threads`): the kernel releases the GIL, and each
        thread takes ranges of rows in turn with a workspace of its own."""
        _loop, pk, ipk, ht, m, b, euclid, ws, _ = self._arguments()
        kernel = self.module.solve_batch_task if self._task()[2] else self.module.solve_batch
        white = self.problem.whitening
        if white is not None:
            given = C.copy()
            for row in C:  # row by row: the very numbers of solve_loop's conversion
                white.whiten(row)
        args = (C, Y, pk, ipk, ht, m, b, euclid, opts.iopt, opts.fopt, div_bounds, errors,
                statuses, stats, E, Yout)
        _call(kernel, *args, 0, 0, np.empty_like(opts.fopt), ws)  # compiles; runs no row
        _in_threads(compiled(kernel), args, C.shape[0], ws.size, opts.fopt.size)
        if np.any(statuses == _SHORT):
            _checked(_SHORT, "loop")
        if white is not None:
            for row, old, st in zip(C, given, stats, strict=True):
                _back(white, row, old, int(st[1]) == int(opts.iopt[_IT0]))

    def recheck(self, C: Array, targets: Array, fine: Problem) -> Array:
        """Every row of ``C`` (P, s) re-evaluated from ``c`` alone against ``targets`` (P, t):
        an array (P, 2 + dim) of ``||e||`` on this problem's grid, the discretisation
        estimate against the grid of ``fine`` (twice as fine), and ``e``."""
        p = self.problem
        spec, weights, use_task = self._task()
        out = np.empty((C.shape[0], 2 + p.dim))
        module = self.module
        kernel = module.recheck_task if use_task else module.recheck
        ws = np.empty(module._recheck_space.py_func(p.r, p.dim, p.n,
                                                    max(p.tab1.shape[0], fine.tab1.shape[0])))
        _checked(_call(kernel, C, targets, p.q0, p.prm, p.tab1, p.tab2, p.tab4, p.ht, fine.tab1,
                       fine.tab2, fine.tab4, fine.ht, p.m, p.b, p.r, spec, weights, out, ws),
                 "re-check")
        return out
