"""The integer codes the compiled engine branches on: statuses and inverses, declared once.

A status's code is :attr:`endoik.Status.code`; an inverse compiled into the loop declares its
code here (``INVERSE_CODES``), and its class in :mod:`endoik.solve.strategies` reads it from
here, so that the engine's branch and the class cannot disagree.
"""

from __future__ import annotations

from endoik.status import RUNNING, Status

__all__ = ["INVERSE_CODES", "engine_constants"]

#: The compiled inverses by name (``INV_<NAME>`` in the engine): the SRI (13), the
#: Moore-Penrose inverse and the transpose (the adjoint (8)).
INVERSE_CODES: dict[str, int] = {"sri": 0, "pinv": 1, "transpose": 2}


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
    lines += [f"INV_{name.upper()} = {code}" for name, code in INVERSE_CODES.items()]
    return "\n".join(lines) + "\n"
