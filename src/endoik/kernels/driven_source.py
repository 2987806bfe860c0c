"""The text of the kernels of a chain with driven joints, whose number they read at run time.

A chain's driven joints (``arm="driven"``) are postures ``q[n0 + j]`` after the platform's
``n0``, each moved by its own rate control ``u[m0 + j]``: ``G`` is block-diagonal, the
platform's ``G(q)`` (``n0 x m0``) and the identity, and ``A`` is zero on the joints' rows and
columns. The kernel module of such a model holds only the platform's part as printed text
(the posture a tuple of the platform's ``n0`` states, as :mod:`endoik.kernels.engine` carries
a posture) and takes the joints through loops over their number ``p = m - m0``, read from the
number of controls the engine is called with: one module serves every number of driven joints
on the same platform, for the same task and mode.

:func:`platform_part` is what the platform's functions are printed from,
:func:`joint_functions` the joints' postures (RK4 of ``q_j' = u_j``, the arithmetic the
posture's tuple does), :func:`joint_column_lines` the joints' columns of the column step
(:mod:`endoik.kernels.step_source`), and :func:`driven_engine` the engine's text with the
number of states and controls read at run time.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from types import SimpleNamespace
from typing import TYPE_CHECKING, cast

from endoik.errors import ModelError
from endoik.kernels.printing import emit_function

if TYPE_CHECKING:
    from endoik.problem.model import Model

__all__ = ["driven_chain", "driven_engine", "joint_column_lines", "joint_functions",
           "platform_part"]


def driven_chain(model: Model) -> bool:
    """Whether ``model`` is a chain with driven joints (``Model.kinematics`` with
    ``arm="driven"``), whose kernels read the number of joints at run time.

    Parameters
    ----------
    model : Model
        The model.

    Returns
    -------
    bool
    """
    kin = getattr(model, "kinematics", None)
    return kin is not None and kin.arm == "driven"


def platform_part(model: Model) -> Model:
    """The platform's part of a chain model with driven joints: its ``n0`` states, ``m0``
    controls, ``f``, ``A`` and ``G`` restricted to them, the parameters of the model (what
    :func:`endoik.kernels.source.stage_functions` and
    :func:`endoik.kernels.step_source.column_step_functions` print).

    Parameters
    ----------
    model : Model
        A model of :func:`driven_chain`.

    Returns
    -------
    Model
        A view with the attributes those printers read (``n, m, f, A, G, q, u, x,
        param_symbols``).
    """
    n0 = model.kinematics.n0
    m0 = model.m - model.kinematics.p
    view = SimpleNamespace(n=n0, m=m0, f=model.f[:n0, :], A=model.A[:n0, :n0],
                           G=model.G[:n0, :m0], q=list(model.q[:n0]), u=list(model.u[:m0]),
                           x=list(model.x), param_symbols=model.param_symbols)
    return cast("Model", view)


def joint_functions(n0: int, m0: int) -> str:
    """Source of the joints' postures: ``model_joint_start(q0, v)`` copies the joints of
    ``q0`` into ``v``, ``model_joint_step(v0, U, k, ht, v1)`` writes into ``v1`` the joints of
    ``v0`` after step ``k`` of RK4 (their rates the stage controls ``U[k, :, m0 + j]``), and
    ``model_joints(q0, U, N, ht, v)`` the joints after ``N`` steps.

    Parameters
    ----------
    n0, m0 : int
        The platform's states and controls.

    Returns
    -------
    str
        The three functions' text.

    Notes
    -----
    Each joint's step is that of its entry of the posture's tuple in the engine's RK4
    (``acc = k1``, ``acc + 2 k2``, ``acc + 2 k3``, ``q + h/6 (acc + 1 k4)``), operation for
    operation, so the postures are the same bit for bit.
    """
    step = [f"    i = {m0} + j",
            "    acc = U[k, 0, i]",
            "    acc = acc + 2.0 * U[k, 1, i]",
            "    acc = acc + 2.0 * U[k, 1, i]"]
    start = emit_function("model_joint_start", "q0, v", f"v[{n0}:] = q0[{n0}:], the joints.",
                          [f"for a in range({n0}, q0.shape[0]):", "    v[a] = q0[a]"])
    one = emit_function(
        "model_joint_step", "v0, U, k, ht, v1",
        f"The joints v1[{n0}:] after RK4 step k from v0[{n0}:] (q_j' = u[{m0} + j]).",
        ["h6 = ht / 6.0", f"for j in range(U.shape[2] - {m0}):", *step,
         f"    v1[{n0} + j] = v0[{n0} + j] + h6 * (acc + 1.0 * U[k, 2, i])"])
    # step by step, the joints side by side (each joint's sum is a chain of dependent adds)
    every = emit_function(
        "model_joints", "q0, U, N, ht, v",
        f"The joints v[{n0}:] after N steps of RK4 from q0[{n0}:] (q_j' = u[{m0} + j]).",
        ["h6 = ht / 6.0", f"for a in range({n0}, q0.shape[0]):", "    v[a] = q0[a]",
         "for k in range(N):", f"    for j in range(q0.shape[0] - {n0}):",
         *("    " + line for line in step),
         f"        v[{n0} + j] = v[{n0} + j] + h6 * (acc + 1.0 * U[k, 2, i])"])
    return start + "\n" + one + "\n" + every


def joint_column_lines(n0: int, m0: int) -> list[str]:
    """Lines of ``model_sens_step`` (:mod:`endoik.kernels.step_source`) over the joints'
    columns: joint ``j``'s control ``m0 + j`` moves the sensitivity's row ``n0 + j`` alone,
    by the arithmetic its printed loop would do (``A`` is zero there, ``G`` one).

    Parameters
    ----------
    n0, m0 : int
        The platform's states and controls.

    Returns
    -------
    list of str
        The lines, unindented.

    Notes
    -----
    The step adds to the entry of column ``i b + t`` of joint ``j`` (``i = m0 + j``) the
    increment ``h/6 (((0 + p1) + 2 (0 + p2)) + 2 (0 + p2) + (0 + p4))`` of the basis values
    ``p1, p2, p4`` of function ``t`` at the stage times, the same for every joint: it is
    computed once per function and step, with the operations of the printed loop.
    """
    return ["for t in range(b):", *(f"    p{t} = tab{t}[k, t]" for t in (1, 2, 4)),
            "    dj = 0.0 + p1", "    aj = dj",
            "    dj = 0.0 + p2", "    aj = aj + 2.0 * dj",
            "    dj = 0.0 + p2", "    aj = aj + 2.0 * dj",
            "    dj = 0.0 + p4", "    inc = h6 * (aj + dj)",  # aj: the posture's sum is acc
            f"    for jj in range(S.shape[0] - {n0}):", f"        col = ({m0} + jj) * b + t",
            "        if col >= c0 and col < c1:",
            f"            S[{n0} + jj, col - c0] = S[{n0} + jj, col - c0] + inc"]


#: The engine's text for a module of driven joints, each replacement made exactly as often as
#: given: ``(old, new, count)``, in order. The helpers that read the number of states or
#: controls take the controls' number ``m`` from their callers (all of which hold it); the
#: posture's tuple holds the platform's states, and the joints' postures follow it in the
#: arrays (:func:`joint_functions`).
_REPLACEMENTS = (
    ("return n + _control_steps(n, N) * 3 * _M + r", "return n + _control_steps(n, N) * 3 * "
     "(n - _DN) + r", 1),
    ("def _block(mb):", "def _block(mb, m):", 1),
    ("_block(mb)", "_block(mb, m)", 2),
    ("def _columns(mb):", "def _columns(mb, m):", 1),
    ("_columns(m * _basis_size(b))", "_columns(m * _basis_size(b), m)", 3),
    ("def _controls_at(buf, o, N):", "def _controls_at(buf, o, N, m):", 1),
    ("_controls_at(ws, o, N)", "_controls_at(ws, o, N, m)", 2),
    ("def _unpacked(pk, ipk):", "def _unpacked(pk, ipk, m):", 1),
    ("= _unpacked(pk, ipk)", "= _unpacked(pk, ipk, m)", 1),
    ("    _vec_store(q, qT)\n", "    _vec_store(q, qT)\n    model_joints(q0, U, tab1.shape[0], "
     "ht, qT)\n", 2),
    ("    _vec_store(q, qs[0])\n    yk = np.empty(r)\n    model_k(q, x, prm, yk)\n",
     "    _vec_store(q, qs[0])\n    model_joint_start(q0, qs[0])\n    yk = np.empty(r)\n"
     "    model_k(qs[0], x, prm, yk)\n", 1),
    ("            _vec_store(q, qs[k + 1])\n        model_k(q, x, prm, yk)\n",
     "            _vec_store(q, qs[k + 1])\n            model_joint_step(qs[k], U, k, ht, "
     "qs[k + 1])\n        model_k(qs[k + 1], x, prm, yk)\n", 1),
    ("    _vec_store(q, qs[0])\n    for a in range(n):",
     "    _vec_store(q, qs[0])\n    model_joint_start(q0, qs[0])\n    for a in range(n):", 1),
    ("        _vec_store(q, qs[k + 1])\n        for a in range(n):",
     "        _vec_store(q, qs[k + 1])\n        model_joint_step(qs[k], U, k, ht, qs[k + 1])\n"
     "        for a in range(n):", 1),
)


def driven_engine(text: str) -> str:
    """The engine's text ``text`` (its sensitivity passes stepping column by column) for a
    module of driven joints: the states ``_N`` and controls ``_M`` read as ``m + _DN`` and
    ``m`` from the controls' number ``m`` its functions are called with (``_DN = n0 - m0``),
    and the joints' postures carried by :func:`joint_functions`.

    Parameters
    ----------
    text : str
        The engine's text (:func:`endoik.kernels.source.engine_source` before its task
        variants are written).

    Returns
    -------
    str

    Raises
    ------
    ModelError
        When the template does not hold one of the texts replaced as often as expected.
    """
    for old, new, count in _REPLACEMENTS:
        if text.count(old) != count:
            raise ModelError(f"engine template: expected {count} of {old!r}, found "
                             f"{text.count(old)}")
        text = text.replace(old, new)
    return _outside_docstrings(text, lambda line: re.sub(
        r"\b_M\b", "m", re.sub(r"\b_N\b", "(m + _DN)", line)))


def _outside_docstrings(text: str, change: Callable[[str], str]) -> str:
    """``text`` with ``change`` applied to each line outside its triple-quoted strings."""
    out, inside = [], False
    for line in text.split("\n"):
        quotes = line.count('"""')
        out.append(line if inside or quotes else change(line))
        if quotes % 2:
            inside = not inside
    return "\n".join(out)
