"""Model: validation of symbols and shapes, and the derived matrices of eq. (6)."""

from __future__ import annotations

import pytest
import sympy as sp

import endoik as ek
from endoik.models import CATALOGUE, get


def _unicycle_parts():
    px, py, th, v, w = sp.symbols("px py theta v w")
    G = sp.Matrix([[sp.cos(th), 0], [sp.sin(th), 0], [0, 1]])
    return (px, py, th), (v, w), G


def test_derived_matrices_match_hand_derivation():
    q, u, G = _unicycle_parts()
    a, l = sp.symbols("a l")
    k = sp.Matrix([q[0] + l * sp.cos(q[2] + a), q[1] + l * sp.sin(q[2] + a)])
    m = ek.Model(q, u, [a], G, k, params={l: 0.7})
    th, v = q[2], u[0]
    assert sp.simplify(m.A - sp.Matrix([[0, 0, -v * sp.sin(th)], [0, 0, v * sp.cos(th)],
                                        [0, 0, 0]])) == sp.zeros(3, 3)
    assert m.B == G
    assert sp.simplify(m.C - sp.Matrix([[1, 0, -l * sp.sin(th + a)], [0, 1, l * sp.cos(th + a)]])) \
        == sp.zeros(2, 3)
    assert sp.simplify(m.D - sp.Matrix([-l * sp.sin(th + a), l * sp.cos(th + a)])) == sp.zeros(2, 1)
    assert (m.n, m.m, m.p, m.r) == (3, 2, 1, 2)


def test_undeclared_symbol_is_named():
    q, u, G = _unicycle_parts()
    z = sp.Symbol("zeta")
    with pytest.raises(ek.ModelError, match="k: uses undeclared symbols \\['zeta'\\]"):
        ek.Model(q, u, [], G, sp.Matrix([q[0] + z]))
    with pytest.raises(ek.ModelError, match="G: uses undeclared symbols"):
        ek.Model(q, u, [], G + sp.Matrix([[z, 0], [0, 0], [0, 0]]), sp.Matrix([q[0]]))


def test_controls_may_not_appear_in_G():
    q, u, G = _unicycle_parts()
    with pytest.raises(ek.ModelError, match="G: uses undeclared symbols \\['v'\\]"):
        ek.Model(q, u, [], G * u[0], sp.Matrix([q[0]]))


def test_wrong_shapes_are_refused():
    q, u, G = _unicycle_parts()
    with pytest.raises(ek.ModelError, match="G: expected shape \\(3, 2\\), got \\(3, 1\\)"):
        ek.Model(q, u, [], G[:, 0], sp.Matrix([q[0]]))
    with pytest.raises(ek.ModelError, match="k: expected shape"):
        ek.Model(q, u, [], G, sp.Matrix([[q[0], q[1]], [q[1], q[0]]]))


def test_limit_cases_and_inconsistent_declarations():
    x = sp.symbols("x1 x2")
    arm = ek.Model([], [], x, None, sp.Matrix([sp.cos(x[0]) + sp.cos(x[0] + x[1])]))
    assert (arm.n, arm.m, arm.p, arm.r) == (0, 0, 2, 1)
    q, u, G = _unicycle_parts()
    plat = ek.Model(q, u, [], G, sp.Matrix(q))
    assert plat.p == 0 and plat.D.shape == (3, 0)
    with pytest.raises(ek.ModelError, match="stationary arm"):
        ek.Model([], u, x, None, sp.Matrix([x[0]]))
    with pytest.raises(ek.ModelError, match="more than one"):
        ek.Model(q, u, [q[0]], G, sp.Matrix([q[0]]))
    with pytest.raises(ek.ModelError, match="params\\[l\\]: expected a finite number"):
        ek.Model(q, u, [], G, sp.Matrix([q[0]]), params={"l": float("nan")})
    with pytest.raises(ek.ModelError, match="distinct"):
        ek.Model([q[0], q[0]], u, [], G[:2, :], sp.Matrix([q[0]]))


def test_catalogue_dimensions():
    dims = {name: (lambda m: (m.n, m.m, m.p, m.r))(get(name)) for name in CATALOGUE}
    assert dims == {"planar-arm": (0, 0, 3, 2), "chained-form": (3, 2, 0, 3),
                    "unicycle": (3, 2, 0, 3), "kinematic-car": (4, 2, 0, 3),
                    "unicycle-2r": (3, 2, 2, 2), "unicycle-3r": (3, 2, 3, 3),
                    "tiago": (11, 10, 0, 12), "ur5-car": (10, 8, 0, 12)}
    # the robots' arms are driven by default; the paper's static joints on request
    assert (lambda m: (m.n, m.m, m.p, m.r))(get("tiago", arm="static")) == (3, 2, 8, 12)
    assert (lambda m: (m.n, m.m, m.p, m.r))(get("ur5-car", arm="static")) == (4, 2, 6, 12)
    with pytest.raises(ek.ChoiceError, match="model: expected one of"):
        get("no-such-robot")


def test_structure_hash_ignores_parameter_values():
    m1 = get("unicycle-2r")
    m2 = m1.with_params(l1=2.0)
    assert m1.structure_hash == m2.structure_hash
    assert m2.params[sp.Symbol("l1", positive=True)] == 2.0
    with pytest.raises(ek.ModelError, match="not a parameter"):
        m1.with_params(l9=1.0)
