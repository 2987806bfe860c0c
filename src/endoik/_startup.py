"""Start-up cost: the cyclic garbage collector is paused while :mod:`endoik` is imported.

Importing SymPy, Numba and NumPy creates about a million long-lived objects and almost no
garbage, so the collector's passes during the import only traverse them again and again.
:func:`resume` turns it back on (if it was on); :func:`settle` is for a process that endoik
owns, the command line: it moves everything alive after start-up out of the collector's
generations (:func:`gc.freeze`), so that later passes skip it.
"""

from __future__ import annotations

import gc

_WAS_ENABLED = gc.isenabled()
gc.disable()


def resume() -> None:
    """Turn the collector back on if it was on before the import."""
    if _WAS_ENABLED:
        gc.enable()


def settle() -> None:
    """Freeze what start-up left alive, for a process endoik owns (the command line)."""
    gc.freeze()
