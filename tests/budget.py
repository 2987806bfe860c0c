"""A guard against unbounded work in tests of hostile input, in CPU time, not wall time.

Some inputs (towers of exponents, huge tables, deep nesting) could keep SymPy, mpmath or an
allocation busy for minutes; the tests check that they are refused first. They bound the
process's CPU time with ten times the expected margin, so a loaded machine (which stretches
wall time, not CPU time) does not fail them; a regression to minutes of work still does.
Speed itself is measured in ``benchmarks/``.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator


@contextlib.contextmanager
def bounded_work(seconds: float, what: str = "") -> Iterator[None]:
    """Fail when the block uses more than ``seconds`` of this process's CPU time."""
    t0 = time.process_time()
    yield
    used = time.process_time() - t0
    assert used < seconds, f"{what}: {used:.1f} s of CPU, expected a refusal before any work"
