"""Start-up: what ``import endoik`` loads and leaves, each checked in a fresh interpreter.

SciPy's ``cython_blas`` is loaded on its own, so that Numba's BLAS check does not import
``scipy.linalg``; Numba's linear algebra still works, and a later ``import scipy.linalg`` finds
the same module bound to it. The collector is back on after the import, and for the
``endoik`` command only after :func:`endoik._startup.settle`; the command lets OpenBLAS's idle
threads sleep.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest


def fresh(code: str) -> dict:
    """Run ``code`` in a new interpreter; it prints one JSON object."""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_numba_finds_blas_without_scipy_linalg() -> None:
    got = fresh("import json, sys; import endoik; import numba.np.arraymath as am; "
                "print(json.dumps({'blas': am._HAVE_BLAS, "
                "'linalg': 'scipy.linalg' in sys.modules, "
                "'integrate': 'scipy.integrate' in sys.modules, "
                "'cython_blas': 'scipy.linalg.cython_blas' in sys.modules}))")
    assert got == {"blas": True, "linalg": False, "integrate": False, "cython_blas": True}


@pytest.mark.slow
def test_blas_loaded_early_serves_numba_and_scipy() -> None:
    got = fresh(
        "import json, sys; import endoik, numba, numpy as np\n"
        "dot = numba.njit(lambda a, b: np.dot(a, b))\n"
        "a = np.array([[1.0, 2.0], [3.0, 4.0]]); b = np.array([5.0, 7.0])\n"
        "v = dot(a, b).tolist()\n"
        "linalg_then = 'scipy.linalg' in sys.modules\n"
        "import scipy.linalg\n"
        "print(json.dumps({'dot': v, 'linalg_then': linalg_then,"
        " 'bound': scipy.linalg.cython_blas is sys.modules['scipy.linalg.cython_blas'],"
        " 'solve': scipy.linalg.solve(a, b).tolist()}))")
    assert got["dot"] == [19.0, 43.0]
    assert got["linalg_then"] is False
    assert got["bound"] is True
    assert got["solve"] == pytest.approx([-3.0, 4.0], abs=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize(("argv0", "after_import"), [("/usr/bin/endoik", False),
                                                     ("script.py", True), ("endoik.py", True)])
def test_collector_is_on_after_the_import_or_after_settle(argv0: str,
                                                          after_import: bool) -> None:
    got = fresh(f"import gc, json, sys; sys.argv = [{argv0!r}]; import endoik; "
                "on = gc.isenabled(); endoik._startup.settle(); "
                "print(json.dumps({'import': on, 'settle': gc.isenabled(), "
                "'frozen': gc.get_freeze_count() > 0}))")
    assert got == {"import": after_import, "settle": True, "frozen": True}


@pytest.mark.slow
def test_collector_stays_off_when_it_was_off() -> None:
    got = fresh("import gc, json, sys; gc.disable(); sys.argv = ['endoik']; import endoik; "
                "on = gc.isenabled(); endoik._startup.settle(); "
                "print(json.dumps([on, gc.isenabled()]))")
    assert got == [False, False]


@pytest.mark.slow
@pytest.mark.parametrize(("argv0", "preset", "expected"), [
    ("/usr/bin/endoik", None, "4"), ("/usr/bin/endoik", "9", "9"), ("script.py", None, None)])
def test_the_command_lets_openblas_threads_sleep_unless_told_otherwise(
        argv0: str, preset: str | None, expected: str | None) -> None:
    """The ``endoik`` command (only) sets ``OPENBLAS_THREAD_TIMEOUT=4`` before NumPy loads
    OpenBLAS, unless the user set it; a library import leaves the environment alone."""
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_THREAD_TIMEOUT"}
    if preset is not None:
        env["OPENBLAS_THREAD_TIMEOUT"] = preset
    code = (f"import json, os, sys; sys.argv = [{argv0!r}]; import endoik; "
            "print(json.dumps(os.environ.get('OPENBLAS_THREAD_TIMEOUT')))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=False, env=env)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == expected


@pytest.mark.slow
def test_reading_constraints_loads_the_geometry_only_for_a_collision() -> None:
    """The constraint kinds of endoik.constraints are read without importing endoik.geometry
    (its shapes, scenes and coal's bindings), which registers the collision kind when a table
    or a text names it (or names a kind not registered, so that the message lists it)."""
    got = fresh(
        "import json, sys\n"
        "import endoik as ek\n"
        "from endoik.io.config import _constraints\n"
        "m = ek.models.get('unicycle-2r')\n"
        "_constraints(['control-bounds lower=-1 upper=1'], m)\n"
        "_constraints({'state_bounds': {'state': 'theta', 'upper': 1}}, m)\n"
        "before = 'endoik.geometry' in sys.modules\n"
        "try:\n"
        "    _constraints(['half-plane normal=0,1'], m)\n"
        "except ek.InvalidInputError as exc:\n"
        "    listed = 'collision' in str(exc)\n"
        "print(json.dumps({'before': before, 'after': 'endoik.geometry' in sys.modules,"
        " 'listed': listed}))")
    assert got == {"before": False, "after": True, "listed": True}
