"""What a computation keeps on the object it computed it for, dropped with that object.

A table keyed by an object in a weak dictionary lives as long as the object does only where
the table does not refer to the object; bound constraints and packed rows refer to their
problem, so they are kept on the problem itself (:func:`kept_with`), where the collector drops
them together with it.
"""

from __future__ import annotations

from typing import Any

__all__ = ["KEPT", "kept_with"]

#: The attribute of the owner that holds what is kept (its pickled state leaves it out).
KEPT = "_kept"


def kept_with(owner: Any, name: str) -> dict[Any, Any]:
    """The table ``name`` kept on ``owner`` (made empty on first use): a copy of ``owner``
    (``copy.copy`` shares its attributes) starts with tables of its own.

    Parameters
    ----------
    owner : object
        The object the table belongs to (one with a ``__dict__``).
    name : str
        The table's name.

    Returns
    -------
    dict
        The table.

    Examples
    --------
    >>> class Owner:
    ...     pass
    >>> a = Owner()
    >>> kept_with(a, "rows")["key"] = 1
    >>> kept_with(a, "rows")
    {'key': 1}
    """
    held = owner.__dict__.get(KEPT)
    if held is None or held[0] != id(owner):
        held = owner.__dict__[KEPT] = (id(owner), {})
    return held[1].setdefault(name, {})
