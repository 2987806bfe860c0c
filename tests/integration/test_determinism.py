"""Determinism: the same inputs give bit-identical results, in one process and across processes,
and ``solve_many`` row i equals ``solve`` of row i bit for bit."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import endoik as ek

TARGETS = [(1.0, 1.0, 1.0), (-1.0, 1.0, -1.0), (2.0, 3.0, 4.0)]
SETTINGS = [
    {},
    {"step": "adaptive"},
    {"inverse": "pinv", "h": 0.5},
    {"inverse": "transpose", "h": 0.05, "max_iter": 400},
    {"kappa": 0.01, "h": 0.3},
]

SCRIPT = r"""
import json, sys
import numpy as np, sympy as sp
import endoik as ek
from endoik.models import chained_form
t = sp.Symbol("t")
P = ek.Problem(chained_form(), ek.Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi))
out = []
for options in json.loads(sys.argv[1]):
    for y in json.loads(sys.argv[2]):
        r = ek.solve(P, y, **options)
        out.append([r.status, r.iterations, r.c.tobytes().hex(), r.error_norms.tobytes().hex()])
print("RESULT " + json.dumps(out))
"""


def _fingerprint(r: ek.SolveResult) -> list[object]:
    return [r.status, r.iterations, r.c.tobytes().hex(), r.error_norms.tobytes().hex()]


@pytest.mark.parametrize("options", SETTINGS, ids=lambda o: ",".join(o) or "default")
def test_repeated_solves_are_bit_identical(chained: ek.Problem, options: dict) -> None:
    for y in TARGETS:
        first = ek.solve(chained, y, **options)
        again = ek.solve(chained, y, **options)
        assert _fingerprint(first) == _fingerprint(again)
        assert first.error.tobytes() == again.error.tobytes()


@pytest.mark.slow
def test_separate_processes_are_bit_identical(chained: ek.Problem) -> None:
    here = [_fingerprint(ek.solve(chained, y, **o)) for o in SETTINGS for y in TARGETS]
    proc = subprocess.run([sys.executable, "-c", SCRIPT, json.dumps(SETTINGS),
                           json.dumps(TARGETS)], capture_output=True, text=True, timeout=300,
                          env=dict(os.environ), check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(s for s in proc.stdout.splitlines() if s.startswith("RESULT "))
    assert json.loads(line[len("RESULT "):]) == here


@pytest.mark.parametrize("options", SETTINGS, ids=lambda o: ",".join(o) or "default")
def test_solve_many_equals_solve_bit_for_bit(chained: ek.Problem, options: dict) -> None:
    rng = np.random.default_rng(7)
    Y = np.vstack([TARGETS, rng.uniform(-2, 2, size=(5, 3))])
    C0 = np.vstack([np.full((3, 4), 0.1), rng.uniform(-0.5, 0.5, size=(5, 4))])
    batch = ek.solve_many(chained, Y, C0, record=True, **options)
    again = ek.solve_many(chained, Y, C0, record=True, **options)
    assert batch.c.tobytes() == again.c.tobytes()
    for i in range(len(Y)):
        r = ek.solve(chained, Y[i], C0[i], **options)
        assert batch.status[i] == r.status
        assert batch.iterations[i] == r.iterations
        assert batch.c[i].tobytes() == r.c.tobytes()
        n = r.iterations + 1
        assert batch.error_norms is not None
        assert batch.error_norms[i, :n].tobytes() == r.error_norms.tobytes()


def test_arm_is_deterministic(arm3r: ek.Problem) -> None:
    a = ek.solve(arm3r, (1.0, 1.5), h=0.5)
    b = ek.solve(arm3r, (1.0, 1.5), h=0.5)
    assert _fingerprint(a) == _fingerprint(b)
    m = ek.solve_many(arm3r, [(1.0, 1.5)], h=0.5)
    assert m.c[0].tobytes() == a.c.tobytes()
