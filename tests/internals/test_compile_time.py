"""compile_s: the seconds spent generating or loading a kernel module, reported once, and
Numba's compiles inside the solve, counted once however deeply they nest."""

from __future__ import annotations

import pytest
from conftest import paper_basis

import endoik as ek
from endoik.kernels import adapter as _adapter
from endoik.models import chained_form


@pytest.mark.unit
def test_compile_timer_counts_nested_compiles_once(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = iter([10.0, 13.5, 20.0, 21.25])       # the top-level starts and ends only
    monkeypatch.setattr(_adapter.time, "perf_counter", lambda: next(clock))
    timer = _adapter.CompileTimer()
    timer.on_start(None)                            # a kernel ...
    timer.on_start(None)                            # ... compiling another inside it
    timer.on_end(None)
    timer.on_end(None)
    timer.on_start(None)
    timer.on_end(None)
    assert timer.seconds == 3.5 + 1.25


def test_a_module_loaded_before_the_solve_is_reported_once(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The command line loads the kernels before it solves: that load is the first solve's
    compile_s (it was reported as 0 when the module was loaded already), and not again."""
    clock = iter(float(k) for k in range(1000))
    real = _adapter.time.perf_counter
    pr = ek.Problem(chained_form(), paper_basis())  # a new problem: its module not yet loaded
    monkeypatch.setattr(_adapter.time, "perf_counter", lambda: next(clock))
    pr.kernels  # noqa: B018  (load: one tick of the fake clock)
    monkeypatch.setattr(_adapter.time, "perf_counter", real)
    first = ek.solve(pr, (2.0, 3.0, 4.0), kappa=0.5, h=0.1)
    assert first.compile_s >= 1.0
    assert pr._engine.take_load_s() == 0.0
    again = ek.solve(pr, (1.0, 1.0, 1.0), kappa=0.5, h=0.1)
    assert again.compile_s < first.compile_s and again.iterations == 185
