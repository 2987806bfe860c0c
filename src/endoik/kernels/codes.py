"""The integer codes the compiled engine branches on, and the directions of compiled inverses.

A status's code is :attr:`endoik.Status.code`. An inverse compiled into the loop is declared
once, by its class in :mod:`endoik.solver.strategies` (its ``code`` and ``engine`` text, handed
to :func:`declare_inverse`); from those declarations this module writes the ``INV_<NAME>``
constants (:func:`engine_constants`) and the engine's ``_direction`` dispatch with the
inverses' direction functions (:func:`direction_source`), so that the engine's branch and the
class cannot disagree.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass

from endoik.status import RUNNING, Status

__all__ = ["DIRECTION_ARGS", "CompiledInverse", "compiled_inverses", "declare_inverse",
           "direction_source", "engine_constants", "inverse_codes"]

#: Arguments of every compiled direction ``_direction_<name>``: the Jacobian ``J`` and
#: ``JM = J M^-1`` (r, s), the error ``e`` (r,), the sizes, the inverse's ``kappa`` and
#: ``rcond``, the direction ``d`` (s,) it writes, and buffers ``Dk``, ``L`` (r, r), ``z`` (r,).
DIRECTION_ARGS = ("J", "JM", "e", "r", "s", "kappa", "rcond", "d", "Dk", "L", "z")
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


@dataclass(frozen=True)
class CompiledInverse:
    """An inverse compiled into the solve loop, eqs. (8), (9), (13).

    Parameters
    ----------
    name : str
        Lower-case name: the engine's constant is ``INV_<NAME>``, its function
        ``_direction_<name>``.
    code : int
        The integer the loop branches on.
    engine : str
        Numba source of ``_direction_<name>(J, JM, e, r, s, kappa, rcond, d, Dk, L, z)``
        (:data:`DIRECTION_ARGS`), decorated ``@njit(cache=True, inline='always')``: it writes
        ``d = J^# e`` and returns False when the inverse does not exist.
    """

    name: str
    code: int
    engine: str


_DECLARED: dict[str, CompiledInverse] = {}


def _checked(inverse: CompiledInverse) -> CompiledInverse:
    """``inverse`` after the checks of :func:`declare_inverse`."""
    if not isinstance(inverse.name, str) or not _NAME.match(inverse.name):
        raise ValueError(f"compiled inverse name {inverse.name!r}: expected lower-case "
                         "letters, digits and underscores")
    if isinstance(inverse.code, bool) or not isinstance(inverse.code, int) or inverse.code < 0:
        raise ValueError(f"compiled inverse {inverse.name!r}: code {inverse.code!r} is not an "
                         "integer >= 0")
    func = f"_direction_{inverse.name}"
    try:
        tree = ast.parse(inverse.engine)
    except (SyntaxError, TypeError, ValueError) as exc:
        raise ValueError(f"compiled inverse {inverse.name!r}: engine text does not parse "
                         f"({exc})") from None
    defs = [n for n in tree.body if isinstance(n, ast.FunctionDef)]
    if len(tree.body) != 1 or len(defs) != 1 or defs[0].name != func or \
            tuple(a.arg for a in defs[0].args.args) != DIRECTION_ARGS:
        raise ValueError(f"compiled inverse {inverse.name!r}: engine text must define one "
                         f"function {func}({', '.join(DIRECTION_ARGS)})")
    if "inline='always'" not in inverse.engine.split("\ndef ")[0]:
        raise ValueError(f"compiled inverse {inverse.name!r}: {func} must be decorated "
                         "@njit(cache=True, inline='always')")
    return inverse


def declare_inverse(name: str, code: int, engine: str) -> CompiledInverse:
    """Declare an inverse compiled into the loop (again with the same text: nothing changes).

    Kernel modules generated afterwards branch on ``code`` to ``engine``; the declarations
    enter the text of the module and so its cache key.

    Parameters
    ----------
    name : str
        Lower-case name (``INV_<NAME>``, ``_direction_<name>``).
    code : int
        The integer the loop branches on, >= 0, unused by another inverse.
    engine : str
        Numba source of ``_direction_<name>`` (see :class:`CompiledInverse`).

    Returns
    -------
    CompiledInverse
        The declaration.

    Raises
    ------
    ValueError
        When the name, the code or the text is malformed, or the name or the code is
        declared already with another declaration.
    """
    inverse = _checked(CompiledInverse(name, code, engine.strip("\n") + "\n"))
    known = _DECLARED.get(name)
    if known is not None:
        if known != inverse:
            raise ValueError(f"compiled inverse {name!r} is declared already (code "
                             f"{known.code}) with another text or code")
        return known
    for other in _DECLARED.values():
        if other.code == code:
            raise ValueError(f"compiled inverse {name!r}: code {code} belongs to {other.name!r}")
    _DECLARED[name] = inverse
    return inverse


def compiled_inverses() -> tuple[CompiledInverse, ...]:
    """The declared compiled inverses, by code.

    Returns
    -------
    tuple of CompiledInverse
    """
    return tuple(sorted(_DECLARED.values(), key=lambda inv: inv.code))


def inverse_codes() -> dict[str, int]:
    """The compiled inverses' codes by name.

    Returns
    -------
    dict of str to int

    Examples
    --------
    >>> inverse_codes()["sri"]
    0
    """
    return {inv.name: inv.code for inv in compiled_inverses()}


def engine_constants() -> str:
    """Python source binding ``STATUS_<NAME>`` and ``INV_<NAME>`` to their codes, for the engine.

    Returns
    -------
    str
        Assignments, one a line, written at the top of the generated kernel module.

    Examples
    --------
    >>> "INV_SRI = 0" in engine_constants()
    True
    """
    lines = [f"STATUS_RUNNING = {RUNNING}"]
    lines += [f"STATUS_{s.name} = {s.code}" for s in Status]
    lines += [f"INV_{inv.name.upper()} = {inv.code}" for inv in compiled_inverses()]
    return "\n".join(lines) + "\n"


def direction_source() -> str:
    """Source of the compiled inverses' directions and of the engine's ``_direction``.

    ``_direction(J, JM, e, r, s, inverse, kappa, rcond, d, Dk, L, z)`` branches on the code
    ``inverse`` to the direction function that its declaration gives, and returns False for
    a code that none declares.

    Returns
    -------
    str
        The functions' text, written into the engine in place of its marker.
    """
    args = ", ".join(DIRECTION_ARGS)
    parts = [inv.engine for inv in compiled_inverses()]
    body = ["    ok = False"]
    for k, inv in enumerate(compiled_inverses()):
        body.append(f"    {'if' if k == 0 else 'elif'} inverse == INV_{inv.name.upper()}:")
        body.append(f"        ok = _direction_{inv.name}({args})")
    body.append("    return ok")
    parts.append("\n".join([
        "@njit(cache=True, inline='always')",
        "def _direction(J, JM, e, r, s, inverse, kappa, rcond, d, Dk, L, z):",
        '    """Step direction ``d = J^#(c) e`` of the inverse ``inverse`` (its code), eqs. (8),',
        "    (9), (13), with ``JM = J M^-1`` (``J`` itself for M = I), both (r, s): the direction",
        "    of the compiled inverse of that code. ``Dk``, ``L`` (r, r) and ``z`` (r,) are",
        '    buffers. Returns False if the inverse does not exist (or no inverse has the code)."""',
        *body]) + "\n")
    return "\n\n".join(parts)
