"""Tables kept on their owner (:func:`endoik._kept.kept_with`): one per owner and name, a copy
of the owner starting with its own."""

from __future__ import annotations

import copy
import gc
import weakref

from endoik._kept import KEPT, kept_with


class _Owner:
    pass


def test_a_table_is_kept_per_owner_and_name_and_a_copy_starts_empty() -> None:
    a = _Owner()
    kept_with(a, "rows")["k"] = 1
    assert kept_with(a, "rows") == {"k": 1}
    assert kept_with(a, "other") == {}
    b = copy.copy(a)  # shares a's attributes, its tables included
    assert getattr(b, KEPT) is getattr(a, KEPT)
    assert kept_with(b, "rows") == {}
    kept_with(b, "rows")["k"] = 2
    assert kept_with(a, "rows") == {"k": 1} and kept_with(b, "rows") == {"k": 2}


def test_a_table_that_refers_to_its_owner_goes_with_it() -> None:
    a = _Owner()
    kept_with(a, "rows")["self"] = a  # what a weak-keyed table could never drop
    gone = weakref.ref(a)
    del a
    gc.collect()
    assert gone() is None
