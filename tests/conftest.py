"""Shared fixtures: the paper's problems, built once per session."""

from __future__ import annotations

import os
import tempfile

import matplotlib
import numpy as np
import pytest
import sympy as sp

matplotlib.use("Agg")
os.environ.setdefault("ENDOIK_CACHE_DIR", os.path.join(tempfile.gettempdir(), "endoik-test-cache"))
# Numba's own cache for the functions the suite compiles outside endoik's kernel modules (the
# task-error template imported on its own, the benchmarks' peers): not beside the sources
os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(tempfile.gettempdir(), "endoik-test-numba"))

import endoik as ek
from endoik.models import chained_form, planar_arm

PAPER_TARGETS = [(1.0, 1.0, 1.0), (-1.0, 1.0, -1.0), (2.0, 3.0, 4.0)]
PAPER_E0 = [0.959413, 2.055071, 4.686812]
PAPER_LAMBDA0 = (0.1, 0.1, 0.1, 0.1)
#: Iterations of SRI (kappa = 0.5, h = 0.1) from PAPER_LAMBDA0 to ||e|| <= 1e-6 on the paper's
#: three problems (Section 5.2: chained form, basis {1, sin t}, T = 2 pi, 200 RK4 steps).
#: Measured with endoik, not quoted: the paper plots the errors (its Figs. 3-5) but states no
#: tolerance and no iteration count; tol = 1e-6 is endoik's default.
PAPER_ITERATIONS = (185, 176, 155)


@pytest.fixture(scope="module")
def generic_kernels():
    """Kernel modules that serve every basis size (``ENDOIK_SPECIALISE=0``, the default), for
    the modules of tests that draw many basis sizes, whatever the environment running the
    suite sets: one compile per model there, not one per model and size."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ENDOIK_SPECIALISE", "0")
        yield


@pytest.fixture(autouse=True)
def _strict_numerics():
    """Floating-point faults in NumPy code raise instead of passing silently."""
    with np.errstate(invalid="raise", divide="raise", over="raise"):
        yield


def paper_basis() -> ek.Basis:
    t = sp.Symbol("t")
    return ek.Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi)


@pytest.fixture(scope="session")
def chained() -> ek.Problem:
    """Section 5.2: chained form, basis {1, sin t}, T = 2 pi, q0 = 0, 200 RK4 steps, M = I."""
    return ek.Problem(chained_form(), paper_basis())


@pytest.fixture(scope="session")
def arm3r() -> ek.Problem:
    """Section 5.1: planar 3R arm with unit links."""
    return ek.Problem(planar_arm([1, 1, 1]))



#: The tiers by folder: ``tests/unit`` (no kernel compiled), ``tests/integration``,
#: ``tests/cli`` (the command line) and ``tests/internals`` (the kernels' cache, inlining and
#: compile-time guards); each test of a tier folder carries the tier's marker.
TIERS = ("unit", "integration", "cli", "internals")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark each test with the tier of its folder (``-m unit``, ``-m internals``, ...)."""
    for item in items:
        tier = item.path.parent.name
        if tier in TIERS:
            item.add_marker(getattr(pytest.mark, tier))


@pytest.fixture(autouse=True)
def _unit_tier(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    """Tests marked ``unit`` may not reach the compiled kernels (those are the other tiers'
    business): loading a kernel module there fails the test, naming it."""
    if request.node.get_closest_marker("unit") is None:
        yield
        return
    from endoik.kernels import adapter as _adapter
    from endoik.kernels import codegen

    def load(*_: object, **__: object) -> None:
        raise AssertionError(f"{request.node.nodeid} is marked unit but loads compiled kernels")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(codegen, "load_kernels", load)
        mp.setattr(_adapter, "load_kernels", load)
        yield
