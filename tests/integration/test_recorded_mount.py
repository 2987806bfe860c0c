"""A second process solves a chain's model on a catalogue platform from the kernel cache's
records without importing SymPy, with the numbers of the model built the usual way; reading an
expression afterwards builds it."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import endoik as ek
from endoik.models import from_dh
from endoik.models.recorded import RecordedMount

#: The chain of the second process: names, lengths, limits and speeds of its own.
ROWS = [{"a": 0.32, "alpha": np.pi / 2, "d": 0.1, "theta": 0.2, "name": "shoulder",
         "limits": (-2.5, 2.5), "velocity": 2.0},
        {"a": 0.27, "alpha": -np.pi / 2, "d": 0.0, "theta": 0.0, "name": "elbow",
         "limits": (-2.0, 1.5), "velocity": 1.5},
        {"a": 0.11, "alpha": 0.0, "d": 0.03, "theta": 0.0, "name": "wrist"}]
#: Another chain of the same sizes, built first: it fills the cache.
OTHER = [(0.2, np.pi / 2, 0.0, 0.0), (0.2, 0.0, 0.05, 0.0), (0.1, 0.0, 0.0, 0.3)]
MOUNT = ((0.1, 0.0, 0.4), (0.0, 0.0, 0.3))

SCRIPT = """
import json, sys
import numpy as np
import endoik as ek
from endoik.models import from_dh

model = from_dh({rows!r}, platform="unicycle", arm="driven", mount={mount!r}, name="arm")
pr = ek.Problem(model, ek.Basis.fourier(1, T=2.0), steps=60, limits=False, velocity=False)
c0 = ek.models.start_configuration(pr)
res = ek.solve(pr, np.array({target!r}), c0, inverse=ek.SRI(1e-3),
               step=ek.AdaptiveStep(h0=1.0, h_max=1.0), tol=1e-6, max_iter=200)
out = {{"sympy": "sympy" in sys.modules, "type": type(model).__name__,
       "status": str(res.status), "iterations": res.iterations, "c": res.c.tolist()}}
out["G"], out["k"] = str(model.G), str(model.k)
out["functions"] = [str(f) for f in pr.basis.functions]
out["sympy after"] = "sympy" in sys.modules
print(json.dumps(out))
"""


def _problem(model):
    return ek.Problem(model, ek.Basis.fourier(1, T=2.0), steps=60, limits=False,
                      velocity=False)


def _solve(pr, target):
    return ek.solve(pr, target, ek.models.start_configuration(pr), inverse=ek.SRI(1e-3),
                    step=ek.AdaptiveStep(h0=1.0, h_max=1.0), tol=1e-6, max_iter=200)


@pytest.mark.slow  # a second process
def test_a_second_process_solves_a_cached_chain_without_sympy(tmp_path):
    # a chain of the same sizes fills the cache: its kernels, the platform's and the basis's
    # records (written after a build the usual way, or there already)
    first = _problem(from_dh(OTHER, platform="unicycle", arm="driven", name="other"))
    c0 = ek.models.start_configuration(first)
    assert _solve(first, first.pose(c0 + 0.2)).converged
    with pytest.MonkeyPatch.context() as mp:  # the second chain, built the usual way
        mp.setenv("ENDOIK_CACHE_DIR", str(tmp_path / "no records"))
        usual = from_dh(ROWS, platform="unicycle", arm="driven", mount=MOUNT, name="arm")
        basis = ek.Basis.fourier(1, T=2.0)
    assert type(usual) is ek.Model and not isinstance(usual, RecordedMount)
    pr = ek.Problem(usual, basis, steps=60, limits=False, velocity=False)
    c0 = ek.models.start_configuration(pr)
    rng = np.random.default_rng(3)
    target = pr.pose(c0 + 0.3 * rng.standard_normal(pr.s))
    res = _solve(pr, target)
    script = SCRIPT.format(rows=ROWS, mount=MOUNT, target=target.tolist())
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=dict(os.environ), check=True)
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["type"] == "RecordedMount" and out["sympy"] is False
    assert res.converged and out["status"] == str(res.status)
    assert out["iterations"] == res.iterations and out["c"] == res.c.tolist()
    assert out["sympy after"] is True
    assert out["G"] == str(usual.G) and out["k"] == str(usual.k)
    assert out["functions"] == [str(f) for f in basis.functions]


def test_tiago_recalled_solves_with_its_limits_as_built_the_usual_way(tmp_path):
    """TIAGo (static arm, its joint limits on): the model and basis recalled from the records
    solve to the same status, iterations and ``c``, bit for bit, as those built the usual
    way; the constrained solve reads no expression of the recalled model."""
    from endoik.models.robots import tiago

    tiago(arm="static")  # the records (written after a build the usual way, or there)
    ek.Basis.fourier(1, T=2.0)
    recalled = tiago(arm="static")
    assert isinstance(recalled, RecordedMount)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ENDOIK_CACHE_DIR", str(tmp_path / "no records"))
        usual, basis = tiago(arm="static"), ek.Basis.fourier(1, T=2.0)
    assert type(usual) is ek.Model
    target = np.array([[1.0, 0.0, 0.0, 1.2], [0.0, 1.0, 0.0, 0.6], [0.0, 0.0, 1.0, 0.8],
                       [0.0, 0.0, 0.0, 1.0]])
    results = []
    for model, b in ((usual, basis), (recalled, ek.Basis.fourier(1, T=2.0))):
        pr = ek.Problem(model, b, steps=100, velocity=False)
        results.append(_solve(pr, target))
    assert "G" not in vars(recalled)
    first, again = results
    assert first.converged and str(first.status) == str(again.status)
    assert first.iterations == again.iterations
    assert np.array_equal(first.c, again.c)


DEFAULTS = """
import json, sys
import numpy as np
import endoik as ek
from endoik.models import from_dh

model = from_dh({rows!r}, platform="unicycle", arm="driven", mount={mount!r}, name="arm")
pr = ek.Problem(model)
res = ek.solve(pr, np.array({target!r}))
out = {{"sympy": "sympy" in sys.modules, "type": type(model).__name__,
       "status": str(res.status), "iterations": res.iterations, "c": res.c.tolist(),
       "T": res.problem.T, "basis": res.problem.basis.kind,
       "constraints": len(pr.constraints)}}
print(json.dumps(out))
"""


@pytest.mark.slow  # a second process
def test_a_second_process_solves_a_cached_chain_with_the_robot_defaults_without_sympy(tmp_path):
    """With the robot's defaults (its joint and speed limits on, rest to rest, retimed), a
    recalled chain is bounded and retimed without SymPy: its ``G`` from the record, the new
    horizon's basis written out; the same numbers as the model built the usual way."""
    first = from_dh(OTHER, platform="unicycle", arm="driven", name="other")
    pr = ek.Problem(first)
    c0 = pr.default_start()
    assert ek.solve(pr, pr.pose(c0 + 0.2)).converged
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ENDOIK_CACHE_DIR", str(tmp_path / "no records"))
        usual = from_dh(ROWS, platform="unicycle", arm="driven", mount=MOUNT, name="arm")
        pr = ek.Problem(usual)
        c0 = pr.default_start()
        target = pr.pose(c0 + 0.3 * np.random.default_rng(3).standard_normal(pr.s))
        res = ek.solve(pr, target)
    assert type(usual) is ek.Model and pr.constraints and res.problem.T != pr.T
    script = DEFAULTS.format(rows=ROWS, mount=MOUNT, target=target.tolist())
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=dict(os.environ), check=True)
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["type"] == "RecordedMount" and out["sympy"] is False
    assert out["constraints"] == len(pr.constraints)
    assert res.converged and out["status"] == str(res.status)
    assert out["iterations"] == res.iterations and out["c"] == res.c.tolist()
    assert out["T"] == res.problem.T and out["basis"] == res.problem.basis.kind
