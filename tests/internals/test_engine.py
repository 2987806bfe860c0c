"""The generated kernels against the NumPy reference, finite differences and closed forms."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numba
import numpy as np
import pytest
from reference import ReferenceKernels

import endoik as ek
from endoik.kernels.codegen import kernel_source, output_functions, stage_functions
from endoik.models import CATALOGUE
from endoik.problem.robot import DEFAULT_REST_ORDER
from endoik.solver.options import prepared


def _problem(name: str, *, steps: int = 40) -> ek.Problem:
    model = CATALOGUE[name].factory()
    if model.n == 0:
        return ek.Problem(model)
    q0 = np.linspace(0.1, 0.3, model.n)
    if model.robot is not None:
        # a robot at the size of its default rest-to-rest basis, whose kernels the tests of
        # its defaults (the command line, the collision scenes) compile as well
        return ek.Problem(model, ek.Basis.at_rest(DEFAULT_REST_ORDER, T=2.0), steps=steps,
                          q0=q0)
    return ek.Problem(model, ek.Basis.fourier(1, T=2.0), steps=steps, q0=q0)


@pytest.mark.parametrize("name", sorted(CATALOGUE))
@pytest.mark.slow
def test_kernels_match_numpy_reference(name: str) -> None:
    """K and J of the sparse generated kernels equal the dense NumPy reference (random c)."""
    pr = _problem(name)
    ref = ReferenceKernels(pr)
    rng = np.random.default_rng(7)
    for _ in range(3):
        c = rng.uniform(-0.8, 0.8, pr.s)
        y, J = pr.kinematics_and_jacobian(c)
        yr, Jr = ref.kinematics_and_jacobian(c)
        np.testing.assert_allclose(y, yr, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(J, Jr, rtol=1e-11, atol=1e-12)
        np.testing.assert_array_equal(pr.kinematics(c), y)


@pytest.mark.parametrize("name", sorted(CATALOGUE))
@pytest.mark.slow
def test_trajectory_matches_reference(name: str) -> None:
    pr = _problem(name)
    c = np.random.default_rng(3).uniform(-0.5, 0.5, pr.s)
    tr = pr.trajectory(c)
    Q, Y = ReferenceKernels(pr).trajectory(c)
    np.testing.assert_allclose(tr.q, Q, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(tr.y, Y, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(tr.y[-1], pr.kinematics(c), rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("name", sorted(CATALOGUE))
def test_jacobian_is_derivative_of_rk4_map(name: str) -> None:
    """J is the derivative of the discrete map itself: central differences agree to ~1e-8."""
    pr = _problem(name)
    c = np.random.default_rng(11).uniform(-0.6, 0.6, pr.s)
    J = pr.jacobian(c)
    eps = 1e-6
    Jfd = np.column_stack([(pr.kinematics(c + eps * e) - pr.kinematics(c - eps * e)) / (2 * eps)
                           for e in np.eye(pr.s)])
    np.testing.assert_allclose(J, Jfd, rtol=1e-7, atol=1e-7)


def test_chained_form_closed_form(chained: ek.Problem) -> None:
    """Section 5.2: K = 2 pi (l1, l3, pi l1 l3 - l2 l3 + l1 l4) and its Jacobian (RK4 error)."""
    rng = np.random.default_rng(5)
    for _ in range(5):
        l1, l2, l3, l4 = lam = rng.uniform(-1.5, 1.5, 4)
        y, J = chained.kinematics_and_jacobian(lam)
        K = 2 * math.pi * np.array([l1, l3, math.pi * l1 * l3 - l2 * l3 + l1 * l4])
        Jc = 2 * math.pi * np.array([[1, 0, 0, 0], [0, 0, 1, 0],
                                     [math.pi * l3 + l4, -l3, math.pi * l1 - l2, l1]])
        np.testing.assert_allclose(y, K, atol=1e-7)
        np.testing.assert_allclose(J, Jc, atol=1e-7)
    # the singular start lambda = 0: the third row vanishes
    J0 = chained.jacobian(np.zeros(4))
    np.testing.assert_allclose(J0[2], 0.0, atol=1e-14)


def test_planar_arm_closed_form(arm3r: ek.Problem) -> None:
    x = np.array([0.3, -0.7, 1.1])
    s = np.cumsum(x)
    y, J = arm3r.kinematics_and_jacobian(x)
    np.testing.assert_allclose(y, [np.cos(s).sum(), np.sin(s).sum()], rtol=1e-14)
    Jc = np.array([[-np.sin(s[i:]).sum() for i in range(3)],
                   [np.cos(s[i:]).sum() for i in range(3)]])
    np.testing.assert_allclose(J, Jc, rtol=1e-14, atol=1e-15)


def test_stage_kernel_uses_only_nonzero_entries() -> None:
    """The chained form's A has one non-zero entry (u1 at (3, 2)); no dense product remains."""
    model = CATALOGUE["chained-form"].factory()
    src = stage_functions(model)
    assert "1 non-zero entries of A" in src
    assert "dk[2, j] = _u0 * dq[1, j]" in src
    assert "dk[0, j] = 0.0" in src
    out = output_functions(model)
    assert "J[0, col] = S[0, col]" in out
    full = kernel_source(model)
    assert "def model_stage(" in full and "def model_out(" in full


def test_stage_sensitivity_only_on_the_rows_A_reads() -> None:
    """The stage's dq is written only on the states G(q) depends on (A's non-zero columns):
    the heading of the unicycle, heading and steering of the car; the Jacobian is unchanged."""
    for name, rows, n in (("unicycle-2r", [2], 3), ("kinematic-car", [2, 3], 4)):
        model = CATALOGUE[name].factory()
        src = stage_functions(model)
        body = src[src.index("def model_dq("):]
        body = body[: body.index("@njit")]
        written = sorted(int(a) for a in re.findall(r"dY\[(\d+), j\] =", body))
        assert written == rows and model.n == n, (name, written)
        pr = ek.Problem(model, ek.Basis.fourier(1, T=1.5), steps=30)  # the models' usual b
        c = np.random.default_rng(4).uniform(-1, 1, pr.s)
        y, J = pr.kinematics_and_jacobian(c)
        yr, Jr = ReferenceKernels(pr).kinematics_and_jacobian(c)
        np.testing.assert_allclose(y, yr, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(J, Jr, rtol=1e-11, atol=1e-12)
    arm = stage_functions(CATALOGUE["planar-arm"].factory())
    assert "def model_dq(dY, S, dk, w, ncol):" in arm and "dY[" not in arm


def test_larger_basis_and_piecewise_constant() -> None:
    """Wider bases and a piecewise-constant basis (jumps on the grid) against the reference
    (at the sizes of the other tests of this model, 7 and 3: no module of its own)."""
    model = CATALOGUE["unicycle-2r"].factory()
    for basis in (ek.Basis.legendre(6, T=1.5), ek.Basis.piecewise_constant(3, T=2.0)):
        pr = ek.Problem(model, basis, steps=24)
        c = np.random.default_rng(1).uniform(-1, 1, pr.s)
        y, J = pr.kinematics_and_jacobian(c)
        yr, Jr = ReferenceKernels(pr).kinematics_and_jacobian(c)
        np.testing.assert_allclose(y, yr, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(J, Jr, rtol=1e-11, atol=1e-12)


def test_paper_basis_chained_matches_reference(chained: ek.Problem) -> None:
    assert chained.basis is not None and chained.basis.size == 2
    c = np.array([0.4, -0.3, 0.2, 0.9])
    y, J = chained.kinematics_and_jacobian(c)
    yr, Jr = ReferenceKernels(chained).kinematics_and_jacobian(c)
    np.testing.assert_allclose(y, yr, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(J, Jr, rtol=1e-11, atol=1e-13)


def test_kernels_specialised_on_basis_size(monkeypatch: pytest.MonkeyPatch) -> None:
    """The generated module carries the sizes as literals, so each basis size has its own
    source (hence its own cache key) and two sizes of one model can be used side by side,
    giving the generic module's results bit for bit."""
    monkeypatch.setenv("ENDOIK_SPECIALISE", "1")
    model = CATALOGUE["unicycle-2r"].factory()
    s2, s3 = kernel_source(model, 2), kernel_source(model, 3)
    assert "_B = 2\n" in s2 and "_B = 3\n" in s3 and s2 != s3
    assert "for col in range(c0, _min(c1, 2)):" in stage_functions(model, 2)
    problems = [ek.Problem(model, basis, steps=12) for basis in
                (ek.Basis.fourier(1, T=1.0), ek.Basis.fourier(2, T=1.0))]
    assert problems[0].kernels is not problems[1].kernels
    for pr in problems:
        c = np.linspace(-0.4, 0.5, pr.s)
        y, J = pr.kinematics_and_jacobian(c)
        yr, Jr = ReferenceKernels(pr).kinematics_and_jacobian(c)
        np.testing.assert_allclose(y, yr, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(J, Jr, rtol=1e-11, atol=1e-12)
        monkeypatch.setenv("ENDOIK_SPECIALISE", "0")
        generic = ek.Problem(model, pr.basis, steps=12)
        with open(generic.kernels.__file__) as fh:  # loaded while generic
            assert "_B = -1\n" in fh.read()
        monkeypatch.setenv("ENDOIK_SPECIALISE", "1")
        yg, Jg = generic.kinematics_and_jacobian(c)
        np.testing.assert_array_equal(y, yg)
        np.testing.assert_array_equal(J, Jg)


def test_column_blocks_give_the_same_numbers(monkeypatch: pytest.MonkeyPatch) -> None:
    """Sensitivity columns integrated in blocks (here of 8, the last one padded) give the
    single block's kinematics and Jacobian bit for bit (the loop integrates them with the same
    compiled pass); the block layout is part of the module's source and of its cache key."""
    from endoik.kernels import source

    monkeypatch.setenv("ENDOIK_SPECIALISE", "1")  # the block size is then a literal
    model = CATALOGUE["unicycle-2r"].factory()
    basis = ek.Basis.fourier(3, T=1.0)  # m b = 14 columns: blocks of 8 and 6 (+2 padding)
    whole = ek.Problem(model, basis, steps=16)
    assert whole.kernels._BLK == 14  # loaded before the layout changes
    monkeypatch.setattr(source, "BLOCK_ABOVE", 0)
    monkeypatch.setattr(source, "BLOCK_BYTES", 32 * model.n * 8)
    blocked = ek.Problem(model, basis, steps=16)
    assert blocked.kernels._BLK == 8 and blocked.kernels is not whole.kernels
    monkeypatch.undo()
    for c in (np.linspace(-0.6, 0.7, whole.s), np.linspace(0.9, -0.3, whole.s)):
        _same_kinematics(blocked, whole, c)


def test_column_step_in_blocks_gives_the_staged_numbers(monkeypatch: pytest.MonkeyPatch) -> None:
    """Kernels that read the basis size at run time step the sensitivity column by column
    (:mod:`endoik.kernels.step_source`); in blocks of 8 columns (a block holding columns of
    both controls, the last one padded) they give the kinematics and Jacobian of the
    specialised kernels' single block, stage by stage, bit for bit."""
    from endoik.kernels import source

    model = CATALOGUE["unicycle-2r"].factory()
    basis = ek.Basis.fourier(3, T=1.0)  # m b = 14 columns: 0-6 and 7-13, blocks of 8 and 6
    monkeypatch.setenv("ENDOIK_SPECIALISE", "1")
    whole = ek.Problem(model, basis, steps=16)
    assert whole.kernels._BLK == 14 and whole.kernels._B == 7  # b = 7, a literal
    monkeypatch.setenv("ENDOIK_SPECIALISE", "0")
    monkeypatch.setattr(source, "BLOCK_ABOVE", 0)
    monkeypatch.setattr(source, "BLOCK_BYTES", 32 * model.n * 8)
    blocked = ek.Problem(model, basis, steps=16)
    assert blocked.kernels._B == -1 and blocked.kernels._BLOCK_ABOVE == 0
    assert hasattr(blocked.kernels, "model_sens_step")
    assert not hasattr(whole.kernels, "model_sens_step")
    monkeypatch.undo()
    for c in (np.linspace(-0.6, 0.7, whole.s), np.linspace(0.9, -0.3, whole.s)):
        _same_kinematics(blocked, whole, c)


def _same_kinematics(a: ek.Problem, b: ek.Problem, c: np.ndarray) -> None:
    """Two problems' kinematics and Jacobian (5) at ``c``, bit for bit."""
    for got, want in zip(a.kinematics_and_jacobian(c), b.kinematics_and_jacobian(c),
                         strict=True):
        np.testing.assert_array_equal(got, want)


_PRODUCTS = """
def products(a, b, out):
    x0 = a[0] * b[0]
    x1 = a[1] * b[1]
    x2 = a[2] * b[2]
    x3 = a[3] * b[3]
    out[0] = x0
    out[1] = x1
    out[2] = x2
    out[3] = x3
"""


def _packed_products(slp: str | None, monkeypatch: pytest.MonkeyPatch) -> int:
    """Packed multiplications in a fresh Numba function of four neighbouring products (all
    read before any is written, so that no store can alias a later load), compiled by the
    engine's first call (:func:`endoik.kernels.adapter._call`)."""
    import numba

    from endoik.kernels.adapter import _call

    if slp is None:
        monkeypatch.delenv("NUMBA_SLP_VECTORIZE", raising=False)
    else:
        monkeypatch.setenv("NUMBA_SLP_VECTORIZE", slp)
    namespace: dict = {}
    exec(_PRODUCTS, namespace)  # a new function each time: nothing cached
    fn = numba.njit(namespace["products"])
    a, b, out = np.arange(4.0), np.arange(4.0) + 1.0, np.zeros(4)
    _call(fn, a, b, out)
    np.testing.assert_array_equal(out, a * b)
    asm = fn.inspect_asm(next(iter(fn.overloads)))
    return len(re.findall(r"\bv?mulpd\b", asm))


def test_the_slp_vectorizer_packs_and_gives_the_same_numbers(
        chained: ek.Problem, monkeypatch: pytest.MonkeyPatch) -> None:
    """Kernels compile with LLVM's SLP vectorizer (Numba's default leaves it off) unless
    ``NUMBA_SLP_VECTORIZE=0``: neighbouring operations are packed only with it, the setting is
    restored after each compile and is part of the kernel module's text, and the paper's
    chained form gives the same kinematics and Jacobian (the sensitivity pass, where the
    packing is) with it and without it, bit for bit."""
    import numba

    from endoik.kernels import codegen

    assert _packed_products(None, monkeypatch) > 0
    assert _packed_products("0", monkeypatch) == 0
    assert numba.config.SLP_VECTORIZE == 0  # Numba's own setting, restored
    monkeypatch.delenv("NUMBA_SLP_VECTORIZE", raising=False)
    on = Path(chained.kernels.__file__).read_text()
    assert "LLVM's SLP vectorizer: on" in on
    monkeypatch.setenv("NUMBA_SLP_VECTORIZE", "0")
    for name in ("_LOADED", "_BY_MODEL"):
        monkeypatch.setattr(codegen, name, {})
    off = ek.Problem(chained.model, chained.basis)
    assert "LLVM's SLP vectorizer: off" in Path(off.kernels.__file__).read_text()
    assert off.kernels is not chained.kernels
    for c in (chained.default_start(), np.array([0.3, -0.1, 0.5, 0.3])):
        _same_kinematics(chained, off, c)


def test_the_loop_and_the_recheck_run_on_the_callers_workspace_only(
        chained: ek.Problem) -> None:
    """The loop and the re-check allocate nothing and count no references (compiled without
    Numba's reference counting): their buffers are views of the workspace the adapter passes,
    of the length the module's own sum gives. One number short, each returns
    -3 without running; at that length the loop gives :func:`endoik.solve`'s iterate, bit for
    bit, and the re-check its error."""
    target = np.array([2.0, 3.0, 4.0])
    want = ek.solve(chained, target, kappa=0.5, h=0.1)
    engine = chained.engine
    _kernel, pk, ipk, ht, m, b, euclid, ws, module = engine._arguments()
    opts = prepared(ek.Options(kappa=0.5, h=0.1))

    def run(space: int) -> tuple[int, np.ndarray]:
        c = chained.default_start()
        code = module.solve_loop(c, target, pk, ipk, ht, m, b, euclid, opts.iopt, opts.fopt,
                                 np.empty(10_001), opts.stats0.copy(), np.empty(3),
                                 np.empty(3), np.empty(space))
        return code, c

    code, c = run(ws.size - 1)
    assert code == -3 and np.array_equal(c, chained.default_start())
    code, c = run(ws.size)
    assert ek.Status.from_code(code) is ek.Status.CONVERGED
    np.testing.assert_array_equal(c, want.c)
    fine = chained.refined(2 * chained.steps)
    space = module._recheck_space.py_func(3, 3, chained.n, fine.tab1.shape[0])
    out = np.empty((1, 5))
    args = (c[None], target[None], chained.q0, chained.prm, chained.tab1, chained.tab2,
            chained.tab4, chained.ht, fine.tab1, fine.tab2, fine.tab4, fine.ht, m, b, 3,
            np.zeros((0, 4), dtype=np.int64), np.zeros(0), out)
    assert module.recheck(*args, np.empty(space - 1)) == -3
    assert module.recheck(*args, np.empty(space)) == 0
    assert out[0, 0] == want.final_error


def test_every_compiled_kernel_says_whether_it_counts_references() -> None:
    """A function that does not say would take the setting of whichever function compiled
    first calls it (Numba passes it down) and keep it in the cache: every kernel the module
    compiles on its own states ``_nrt``, and the loop, the re-check and what they call are
    compiled without reference counting, but for the two that allocate."""
    import ast

    tree = ast.parse(kernel_source(CATALOGUE["unicycle-2r"].factory(), 3))
    nrt = {}
    for fn in tree.body:
        if not isinstance(fn, ast.FunctionDef):
            continue
        for dec in fn.decorator_list:
            if isinstance(dec, ast.Call) and getattr(dec.func, "id", "") == "njit":
                kw = {k.arg: k.value.value for k in dec.keywords
                      if isinstance(k.value, ast.Constant)}
                if kw.get("inline") != "always":
                    assert "_nrt" in kw, fn.name
                    nrt[fn.name] = kw["_nrt"]
    off = {"solve_loop", "solve_loop_task", "recheck", "recheck_task", "_propagate",
           "_stage_controls", "_times", "_stationarity", "_chain", "task_error", "solve_batch",
           "solve_batch_task"}
    assert off <= set(nrt) and not any(nrt[name] for name in off)
    # those that allocate: the stage buffers of the sensitivity pass, the rotation's matrices
    assert nrt["_propagate_sens"] and nrt["_task_rotation"]


def test_a_batch_on_a_workspace_too_short_raises(chained: ek.Problem,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """The batch's threads size their workspaces as the loop's: one number short, every row
    returns -3 without running and :func:`endoik.solve_many` raises, on one thread or two."""
    engine = chained.engine
    args = engine._arguments()
    monkeypatch.setattr(engine, "_loop_args", (*args[:-2], np.empty(args[-2].size - 1),
                                               args[-1]))
    targets = np.array([[2.0, 3.0, 4.0], [1.0, 1.0, 1.0], [-1.0, 1.0, -1.0]])
    for threads in (1, 2):
        monkeypatch.setattr(numba, "get_num_threads", lambda t=threads: t)
        with pytest.raises(RuntimeError, match="workspace is too short"):
            ek.solve_many(chained, targets, kappa=0.5, h=0.1)
    monkeypatch.undo()
    engine._loop_args = None
    good = ek.solve_many(chained, targets, kappa=0.5, h=0.1)
    assert good.converged.all()
