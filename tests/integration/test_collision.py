"""Collision avoidance: scenes from TOML, coal's distances against closed forms, the rows'
gradients against finite differences, and a TIAGo motion re-checked without endoik's kernels
(SciPy DOP853 for the base, Pinocchio's kinematics and collision model for the arm, coal for the
distances)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import endoik as ek
from endoik.constraints import bind
from endoik.errors import InvalidInputError, InvalidTypeError, ModelError, ShapeError
from endoik.geometry import Box, Capsule, Collision, Cylinder, Mesh, RobotGeometry, Scene, Sphere

coal = pytest.importorskip("coal")

SHELF = Path(__file__).resolve().parents[2] / "examples" / "scenes" / "shelf.toml"


def _coal_distance(a: ek.geometry.Shape, b: ek.geometry.Shape) -> float:
    Ta = coal.Transform3s(a.pose[:3, :3].copy(), a.pose[:3, 3].copy())
    Tb = coal.Transform3s(b.pose[:3, :3].copy(), b.pose[:3, 3].copy())
    return float(coal.distance(a.coal(), Ta, b.coal(), Tb, coal.DistanceRequest(),
                               coal.DistanceResult()))


# --- scenes ----------------------------------------------------------------------------------
def test_scene_from_toml(tmp_path: Path) -> None:
    path = tmp_path / "scene.toml"
    path.write_text("""
[[scene.box]]
name = "table"
size = [1.0, 0.6, 0.04]
pose = { xyz = [2.0, 0.0, 0.72], rpy = [0.0, 0.0, 0.5] }

[[scene.sphere]]
radius = 0.1
pose = { xyz = [1.0, 1.0, 0.5] }

[[scene.cylinder]]
radius = 0.05
length = 0.7
pose = { xyz = [2.0, 0.0, 0.35] }

[[scene.capsule]]
radius = 0.05
length = 0.3
""")
    scene = Scene.load(path)
    assert scene.names == ("table", "sphere1", "cylinder2", "capsule3")
    table = scene.bodies[0]
    assert isinstance(table, Box) and table.size == (1.0, 0.6, 0.04)
    np.testing.assert_allclose(table.pose[:3, 3], [2.0, 0.0, 0.72])
    np.testing.assert_allclose(table.pose[:2, 0], [np.cos(0.5), np.sin(0.5)])
    assert isinstance(scene.bodies[2], Cylinder) and scene.bodies[2].length == 0.7
    assert isinstance(scene.bodies[3], Capsule)
    np.testing.assert_allclose(scene.bodies[3].pose, np.eye(4))
    shelf = Scene.load(SHELF)
    assert "middle board" in shelf.names


def test_scene_mesh_is_read_relative_to_the_file(tmp_path: Path) -> None:
    trimesh = pytest.importorskip("trimesh")
    trimesh.creation.box(extents=(0.2, 0.4, 0.6)).export(tmp_path / "block.stl")
    (tmp_path / "scene.toml").write_text('[[scene.mesh]]\npath = "block.stl"\n'
                                         'pose = { xyz = [1.0, 0.0, 0.0] }\n')
    mesh = Scene.load(tmp_path / "scene.toml").bodies[0]
    assert isinstance(mesh, Mesh)
    probe = Sphere(0.05, pose={"xyz": (1.5, 0.0, 0.0)})
    assert _coal_distance(mesh, probe) == pytest.approx(0.5 - 0.1 - 0.05, abs=1e-6)


@pytest.mark.parametrize(("text", "exc", "match"), [
    ("[[scene.box]]\nsize = [1, 1]\n", ShapeError, r"scene\.box\[0\]\.size"),
    ("[[scene.box]]\nsize = [1, 1, 1]\ncolour = 'red'\n", InvalidInputError,
     r"scene\.box\[0\]\.colour"),
    ("[[scene.sphere]]\nradius = -1\n", InvalidInputError, r"scene\.sphere\[0\]\.radius"),
    ("[[scene.cylinder]]\nradius = 1\n", InvalidInputError, r"scene\.cylinder\[0\]\.length"),
    ("[[scene.box]]\nsize = [1, 1, 1]\npose = { xyz = [0, 0] }\n", ShapeError,
     r"scene\.box\[0\]\.pose\.xyz"),
    ("[[scene.cone]]\nradius = 1\n", InvalidInputError, "keys among box, sphere"),
    ("[[scene.mesh]]\npath = 'missing.stl'\n", InvalidInputError, r"scene\.mesh\[0\]\.path"),
    ("[[scene.box]\n", InvalidInputError, "valid TOML"),
    ("[other]\nx = 1\n", InvalidInputError, r"\[scene\] table"),
])
def test_scene_file_errors_name_the_file_and_key(tmp_path: Path, text: str, exc: type,
                                                 match: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(exc, match=match) as info:
        Scene.load(path)
    assert "bad.toml" in str(info.value)


def test_bad_collision_arguments() -> None:
    with pytest.raises(InvalidInputError, match="scene"):
        Scene.load("no/such/file.toml")
    with pytest.raises(InvalidTypeError, match="Collision.scene"):
        Collision(42)
    with pytest.raises(InvalidInputError, match="Collision.ignore"):
        Collision(Scene(), ignore=[3])
    with pytest.raises(InvalidInputError, match="Collision.margin"):
        Collision(Scene(), margin=float("nan"))
    with pytest.raises(InvalidInputError, match=r"Collision.margin.*\[0.0, inf\]"):
        Collision(Scene(), margin=-0.01)  # a penetration allowed is no collision avoidance
    assert Collision(Scene(), margin=0).margin == 0.0
    with pytest.raises(InvalidTypeError, match=r"bodies\[0\]"):
        Scene(["box"])  # type: ignore[list-item]


def test_a_described_scene_and_collision_read_back_as_a_problem_file_table(
        tmp_path: Path) -> None:
    """``Scene.describe`` (a saved result's rerun block) reads back as the same bodies, a mesh
    by its absolute path; a problem file's ``collision`` table builds the constraint, and a
    table without its scene, or a body without its kind, is refused naming the place."""
    trimesh = pytest.importorskip("trimesh")
    from endoik.constraints import constraints_from_dict

    trimesh.creation.box(extents=(0.2, 0.4, 0.6)).export(tmp_path / "block.stl")
    (tmp_path / "scene.toml").write_text(
        SHELF.read_text() + '\n[[scene.mesh]]\npath = "block.stl"\nscale = 2.0\n'
        'pose = { xyz = [1.0, 0.0, 0.0], rpy = [0.1, 0.2, 0.3] }\n')
    scene = Scene.load(tmp_path / "scene.toml")
    again = Scene.from_dict(scene.describe())
    assert again.describe() == scene.describe() and len(again.bodies) == 6
    assert again.describe()[-1]["path"] == str((tmp_path / "block.stl").resolve())
    for a, b in zip(scene.bodies, again.bodies, strict=True):
        np.testing.assert_array_equal(a.pose, b.pose)
    con = Collision(scene, margin=0.03, ignore=["back", ("arm_7_link", "top board")], stride=2)
    table = {k: val for k, val in con.describe().items() if k != "kind"}
    [back] = constraints_from_dict({"collision": table})
    assert back.describe() == con.describe()
    assert (back.margin, back.stride, back.ignore) == (0.03, 2, ("back",
                                                                   ("arm_7_link", "top board")))
    [by_file] = constraints_from_dict({"collision": {"scene": str(tmp_path / "scene.toml")}})
    assert by_file.describe() == Collision(scene).describe()
    with pytest.raises(InvalidInputError, match=r"constraints\.collision.*with scene"):
        constraints_from_dict({"collision": {"margin": 0.02}})
    with pytest.raises(InvalidInputError, match=r"constraints\.collision\.scene\[0\]"):
        constraints_from_dict({"collision": {"scene": [{"size": [1, 1, 1]}]}})
    with pytest.raises(InvalidInputError, match=r"scene\[0\]\.box\.size"):
        constraints_from_dict({"collision": {"scene": [{"kind": "box", "size": [1, 1]}]}})
    # a field's error names its place in the file, not Collision's keyword
    for table, place in (({"scene": str(SHELF), "margin": -1}, "margin"),
                         ({"scene": "no/such.toml"}, "scene"),
                         ({"scene": str(SHELF), "stride": 0}, "stride")):
        with pytest.raises(InvalidInputError) as info:
            constraints_from_dict({"collision": table})
        assert info.value.parameter == f"constraints.collision.{place}"


# --- coal against closed forms -------------------------------------------------------------
def test_coal_sphere_sphere_and_box_point_distances() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        c1, c2 = rng.normal(size=3), rng.normal(size=3)
        r1, r2 = rng.uniform(0.05, 0.5, 2)
        d = _coal_distance(Sphere(r1, pose={"xyz": c1}), Sphere(r2, pose={"xyz": c2}))
        assert d == pytest.approx(np.linalg.norm(c1 - c2) - r1 - r2, abs=1e-9)
    size = np.array([0.4, 1.0, 0.2])
    rpy = np.array([0.3, -0.2, 0.9])
    box = Box(size, pose={"xyz": (0.5, -0.3, 1.0), "rpy": rpy})
    eps = 1e-4  # a point is a sphere of radius eps
    for _ in range(20):
        p = box.pose[:3, 3] + rng.normal(size=3)
        local = box.pose[:3, :3].T @ (p - box.pose[:3, 3])
        outside = np.maximum(np.abs(local) - size / 2, 0.0)
        if not outside.any():
            continue
        d = _coal_distance(box, Sphere(eps, pose={"xyz": p}))
        assert d + eps == pytest.approx(float(np.linalg.norm(outside)), abs=1e-8)


# --- the rows on TIAGo ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiago_problem() -> ek.Problem:
    return ek.Problem(ek.models.get("tiago", arm="static"), ek.Basis.fourier(1, T=2.0),
                      steps=20, velocity=False)


def test_collision_rows_gradient_matches_finite_differences(tiago_problem: ek.Problem) -> None:
    """d(margin - d)/dc of the rows (witness points and the chain's Jacobian through the
    sensitivities) equals central differences of coal's distance, for world and self pairs
    (the rows' gradient less that of the between-sample margin, which they also carry)."""
    pr = tiago_problem
    scene = Scene([Box((0.4, 0.8, 0.02), pose={"xyz": (1.0, 0.2, 0.9), "rpy": (0.1, 0.2, 0.3)},
                       name="board"), Sphere(0.1, pose={"xyz": (0.6, -0.3, 1.0)}, name="ball")])
    bc = bind(pr, [Collision(scene, margin=0.0)], factor=1)
    fam = bc.families[0]
    rng = np.random.default_rng(1)
    c = rng.uniform(-0.5, 0.5, pr.s)
    mo = bc.motion(c)
    rows = fam.rows(mo, 0, np.inf)
    picks = rng.choice(rows.g.size, 12, replace=False)
    assert any(fam.pself[rows.comp[r]] for r in picks)
    assert not all(fam.pself[rows.comp[r]] for r in picks)
    eps = 1e-6
    keys = [(int(np.argmin(np.abs(fam.t - rows.t[r]))), int(rows.comp[r])) for r in picks]
    fd = np.zeros((len(picks), pr.s))
    for i in range(pr.s):
        d = np.zeros(pr.s)
        d[i] = eps
        vals = []
        for sign in (1.0, -1.0):
            st = fam._state(bc.motion(c + sign * d, sensitivities=False))
            vals.append([fam.margin - fam._exact(st, n, k)[0] for n, k in keys])
        fd[:, i] = (np.array(vals[0]) - np.array(vals[1])) / (2 * eps)
    # the rows also carry the margin's gradient through the controls' maxima
    Gm = np.zeros((len(picks), pr.s))
    Gm[:, :pr.m * pr.b] = fam._margin_gradient(fam._state(mo), np.array([n for n, _ in keys]),
                                                np.array([k for _, k in keys]), mo.lam)
    for row, r, gm in zip(fd, picks, Gm, strict=True):
        np.testing.assert_allclose(rows.G[r] - gm, row, rtol=0,
                                   atol=2e-5 * max(1.0, np.abs(row).max()))


def test_geometry_must_match_the_model(tiago_problem: ek.Problem) -> None:
    ur5 = RobotGeometry.ur5_car()
    with pytest.raises(ModelError, match="not the model"):
        bind(tiago_problem, [Collision(Scene(), robot=ur5)])
    from endoik.models.robots import example_robot_data

    moved = RobotGeometry.from_urdf(example_robot_data(
        "tiago_description/robots/tiago.urdf"), tip="arm_tool_link",
        base_link="base_footprint", mount=((0.1, 0.0, 0.0), (0.0, 0.0, 0.0)))
    with pytest.raises(ModelError, match="same mount"):
        bind(tiago_problem, [Collision(Scene(), robot=moved)])


# --- whole motions, checked independently ---------------------------------------------------
def _pinocchio_bodies(names: set[str]) -> tuple[object, object, object, list[tuple[str, object]]]:
    """Pinocchio's model and collision model of TIAGo's URDF (its own parser, the meshes as
    BVH, not endoik's convex hulls); the geometry objects of the links named."""
    pin = pytest.importorskip("pinocchio")
    from endoik.models.robots import example_robot_data

    path = example_robot_data("tiago_description/robots/tiago.urdf")
    share = next(p for p in path.parents if p.name == "example-robot-data").parent
    pm = pin.buildModelFromUrdf(str(path))
    gm = pin.buildGeomFromUrdf(pm, str(path), pin.GeometryType.COLLISION,
                               package_dirs=[str(share)])
    objs = [(g.name, g) for g in gm.geometryObjects if g.name.rsplit("_", 1)[0] in names]
    return pin, pm, gm, objs


def _true_distances(problem: ek.Problem, c: np.ndarray, scene: Scene, samples: int
                    ) -> dict[tuple[str, str], float]:
    """The least distance of every (URDF link, scene body) pair over ``samples`` times of the
    motion: the unicycle integrated by SciPy (DOP853), the arm by Pinocchio at the static
    joints, distances by coal between Pinocchio's collision geometry and the scene."""
    from scipy.integrate import solve_ivp

    links = {b.link for b in RobotGeometry.tiago().bodies}
    pin, pm, gm, objs = _pinocchio_bodies(links)
    x = problem.split(c)[1]
    ts = np.linspace(0.0, problem.T, samples)

    def rhs(t: float, z: np.ndarray) -> list[float]:
        v, w = problem.controls(c, t)[0]
        return [v * np.cos(z[2]), v * np.sin(z[2]), w]

    sol = solve_ivp(rhs, (0.0, problem.T), problem.q0, t_eval=ts, rtol=1e-12, atol=1e-12,
                    method="DOP853")
    data, gdata = pm.createData(), gm.createData()
    qp = pin.neutral(pm)
    for name, val in zip(map(str, problem.model.x), x, strict=True):
        qp[pm.joints[pm.getJointId(name)].idx_q] = val
    pin.updateGeometryPlacements(pm, data, gm, gdata, qp)
    placed = {g.name: gdata.oMg[gm.getGeometryId(g.name)].homogeneous for _, g in objs}
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    out: dict[tuple[str, str], float] = {}
    for (name, g) in objs:
        for body in scene.bodies:
            Tw = coal.Transform3s(body.pose[:3, :3].copy(), body.pose[:3, 3].copy())
            best = np.inf
            for px, py, th in sol.y.T:
                ct, st = np.cos(th), np.sin(th)
                base = np.array([[ct, -st, 0, px], [st, ct, 0, py], [0, 0, 1, 0],
                                 [0, 0, 0, 1.0]])
                M = base @ placed[name]
                res.clear()
                d = coal.distance(g.geometry, coal.Transform3s(M[:3, :3].copy(),
                                                               M[:3, 3].copy()),
                                  body.coal(), Tw, req, res)
                best = min(best, d)
            out[(name, body.name)] = best
    return out


def _tiago_solve(target: np.ndarray, steps: int = 20) -> tuple[ek.Problem, object]:
    from endoik.constraints import model_limits

    model = ek.models.get("tiago", arm="static")  # the arm's joints x held over the motion
    con = Collision(Scene.load(SHELF), margin=0.02)
    pr = ek.Problem(model, ek.Basis.fourier(1, T=2.0), steps=steps,
                    constraints=[con, *model_limits(model)], velocity=False)
    c0 = ek.models.start_configuration(pr)
    return pr, ek.solve(pr, target, c0, inverse=ek.SRI(1e-3),
                        step=ek.AdaptiveStep(h0=1.0, h_max=1.0), tol=1e-6, max_iter=300)


@pytest.mark.slow
def test_tiago_shelf_reach_is_collision_free_in_the_true_motion() -> None:
    """TIAGo reaches a pose between the shelf's boards: converged, and on 401 samples of the
    motion integrated by SciPy, with Pinocchio's kinematics and collision meshes, every link
    stays at least the margin from every board (less 1e-6)."""
    target = np.array([[1, 0, 0, 1.5], [0, 1, 0, 0.0], [0, 0, 1, 0.85], [0, 0, 0, 1.0]])
    _, res = _tiago_solve(target, steps=100)
    assert res.status == ek.Status.CONVERGED, res.message
    true = _true_distances(res.problem, res.c, Scene.load(SHELF), 401)
    assert min(true.values()) >= 0.02 - 1e-6, min(true.items(), key=lambda kv: kv[1])


@pytest.mark.slow
def test_target_inside_an_obstacle_is_not_converged_and_names_the_pair() -> None:
    """The gripper's pose inside the middle board: the solve ends without ``converged`` and
    its message names a pair with the middle board among what binds."""
    target = np.array([[1, 0, 0, 1.55], [0, 1, 0, 0.0], [0, 0, 1, 0.62], [0, 0, 0, 1.0]])
    _, res = _tiago_solve(target)
    assert res.status != ek.Status.CONVERGED
    assert res.final_error > 1e-3
    assert "- middle board >= 0.02" in res.message
    assert any("middle board" in b for b in res.binding)


# --- the command line -----------------------------------------------------------------------
def test_cli_scene_errors_exit_2(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from endoik.app.cli import cli

    bad = tmp_path / "bad.toml"
    bad.write_text("[[scene.box]]\nsize = [1, 1]\n")
    res = CliRunner().invoke(cli, ["solve", "tiago", "--scene", str(bad), "--target", "1,0,0.8,"
                                   "0,0,0"], prog_name="endoik")
    assert res.exit_code == 2
    assert "bad.toml: scene.box[0].size" in res.output
    res = CliRunner().invoke(cli, ["solve", "tiago", "--margin", "0.05", "--target",
                                   "1,0,0.8,0,0,0"], prog_name="endoik")
    assert res.exit_code == 2
    assert "margin" in res.output and "--scene" in res.output
    good = tmp_path / "far.toml"
    good.write_text("[[scene.box]]\nsize = [0.1, 0.1, 0.1]\npose = { xyz = [3, 3, 0] }\n")
    res = CliRunner().invoke(cli, ["solve", "tiago", "--scene", str(good), "--margin", "-0.1",
                                   "--target", "0.6,0.1,0.8,0,0,0"], prog_name="endoik")
    assert res.exit_code == 2, res.output
    assert "--margin: expected a number in [0.0, inf], got -0.1" in res.output


@pytest.mark.slow  # two TIAGo solves under the shelf's collision rows
def test_a_scene_solve_reruns_from_its_json_and_a_problem_file_names_its_scene(
        tmp_path: Path) -> None:
    """``--scene`` with ``--json``: the rerun block holds the collision (its scene's bodies) and
    no inverse (the robot's default, whose kappa the solve lowers as it goes), and
    ``--problem result.json`` gives the same c bit for bit; a problem file's
    ``[constraints.collision]`` names the scene file relative to itself and solves the same;
    ``endoik view`` of the saved result draws the robot's bodies and the closest approach."""
    import json
    import shutil

    from click.testing import CliRunner

    from endoik.app.cli import cli

    def run(*args: str) -> dict[str, object]:
        out = tmp_path / f"r{len(list(tmp_path.glob('r*.json')))}.json"
        res = CliRunner().invoke(cli, [*args, "--json", str(out), "-q"], prog_name="endoik")
        assert res.exit_code == 0, res.output
        return json.loads(out.read_text())

    first = run("solve", "tiago", "--scene", str(SHELF), "--target", "1.5,0,0.85,0,0,0")
    assert first["status"] == "converged"
    rerun = first["rerun"]
    assert "inverse" not in rerun and "kappa" not in rerun
    assert [b["name"] for b in rerun["constraints"]["collision"][0]["scene"]] == \
        list(Scene.load(SHELF).names)
    again = run("solve", "--problem", str(tmp_path / "r0.json"))
    assert again["c"] == first["c"] and again["rerun"] == rerun
    # the saved result's view draws the robot's bodies and the closest approach too
    res = CliRunner().invoke(cli, ["view", str(tmp_path / "r0.json"), "--out",
                                   str(tmp_path / "v.html"), "-q"], prog_name="endoik")
    assert res.exit_code == 0, res.output
    page = (tmp_path / "v.html").read_text()
    assert "robot: hand_safety_box" in page and "closest approach" in page
    assert min(first["view"]["robot"]["clearance"]["d"]) >= 0.02 - 1e-9
    # a result saved without its view (result.save) draws the scene from its description; a
    # body it cannot rebuild (a mesh moved since) is left out with a warning naming it
    from endoik.viz import viewer

    saved = dict(first)
    saved.pop("view")
    [con] = [c for c in saved["details"]["constraints"] if c.get("kind") == "collision"]
    con["scene"].append({"kind": "mesh", "path": str(tmp_path / "gone.stl"), "name": "gone"})
    with pytest.warns(UserWarning, match=r"collision\.scene\[5\]\.mesh\.path.*gone\.stl"):
        sc = viewer.scene_from_dict(saved)
    assert [b["name"] for b in sc["bodies"]] == list(Scene.load(SHELF).names)
    (tmp_path / "scenes").mkdir()
    shutil.copy(SHELF, tmp_path / "scenes" / "shelf.toml")
    (tmp_path / "problem.toml").write_text(
        'model = "tiago"\ntarget = [1.5, 0, 0.85, 0, 0, 0]\n\n'
        '[constraints.collision]\nscene = "scenes/shelf.toml"\nmargin = 0.02\n')
    by_file = run("solve", "--problem", str(tmp_path / "problem.toml"))
    assert by_file["c"] == first["c"]


# --- capsules along Model.points ------------------------------------------------------------
def test_capsules_along_the_points_of_a_planar_mobile_arm() -> None:
    """unicycle-2r to (2, 0) past a post: capsules (radius 0.05) between its points; the free
    motion hits the post, the constrained one converges and, on the motion integrated by SciPy
    (DOP853, 501 samples; points from SymPy, the segments' distance to the post by coal), every
    link keeps the margin; the rows' gradient equals central differences."""
    import sympy as sp
    from nlp_peer import TrueMotion

    from endoik.models import unicycle_2r

    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50)
    post = Box((0.2, 0.2, 1.0), pose={"xyz": (1.0, 0.0, 0.0)}, name="post")
    con = Collision(Scene([post]), margin=0.02)
    model = pr.model
    pts = [sp.lambdify([*model.q, *model.x], list(sp.Matrix(model.points[n]).subs(
        model.params)), "numpy") for n in ("platform", "elbow", "tip")]

    def clearance(c: np.ndarray) -> float:
        mo = TrueMotion(pr, c, finer=10)
        Tp = coal.Transform3s(np.eye(3), post.pose[:3, 3].copy())
        best = np.inf
        for q in mo.q:
            P = [np.append(np.array(f(*q, *mo.x), dtype=float), 0.0) for f in pts]
            for a, b in ((0, 1), (1, 2)):
                d = P[b] - P[a]
                L = float(np.linalg.norm(d))
                z = d / L
                x = np.cross([0.0, 0.0, 1.0], z)
                R = np.column_stack([x, np.cross(z, x), z])
                Tc = coal.Transform3s(R, 0.5 * (P[a] + P[b]))
                best = min(best, coal.distance(coal.Capsule(0.05, L), Tc, post.coal(), Tp,
                                               coal.DistanceRequest(), coal.DistanceResult()))
        return best

    free = ek.solve(pr, (2.0, 0.0), step="adaptive", h=0.5)
    assert clearance(free.c) < 0.0
    res = ek.solve(ek.Problem(model, pr.basis, steps=50, constraints=[con]), (2.0, 0.0),
                   step="adaptive", h=0.5, kappa=0.05, max_iter=500)
    assert res.status == ek.Status.CONVERGED, res.message
    assert clearance(res.c) >= 0.02 - 1e-6
    bc = bind(pr, [con])
    fam = bc.families[0]
    c = np.random.default_rng(0).uniform(-0.5, 0.5, pr.s)
    mo = bc.motion(c)
    rows = fam.rows(mo, 0, np.inf)
    for r in (0, rows.g.size // 2, rows.g.size - 1):
        k, n = int(rows.comp[r]), int(np.argmin(np.abs(fam.t - rows.t[r])))
        gm = np.zeros(pr.s)  # the margin's gradient, which the rows also carry
        gm[:pr.m * pr.b] = fam._margin_gradient(fam._state(mo), np.array([n]), np.array([k]),
                                                mo.lam)[0]
        fd = np.zeros(pr.s)
        for i in range(pr.s):
            d = np.zeros(pr.s)
            d[i] = 1e-6
            hi = fam._exact(fam._state(bc.motion(c + d, sensitivities=False)), n, k)[0]
            lo = fam._exact(fam._state(bc.motion(c - d, sensitivities=False)), n, k)[0]
            fd[i] = -(hi - lo) / 2e-6
        np.testing.assert_allclose(rows.G[r] - gm, fd, rtol=0, atol=1e-7)


def test_collision_constraints_pickle() -> None:
    """A problem's Collision (its scene, an explicit geometry whose coal shapes were made)
    survives pickling."""
    import pickle

    geo = RobotGeometry.tiago()
    geo.coal_shapes()
    con = Collision(Scene.load(SHELF), margin=0.05, robot=geo, ignore=["head_1_link"])
    back = pickle.loads(pickle.dumps(con))
    assert back.margin == 0.05 and back.scene.names == con.scene.names
    assert back.robot.names == geo.names and back.ignore == ("head_1_link",)


def test_the_view_draws_the_scene(tmp_path: Path) -> None:
    """The HTML view's scene holds the Collision's bodies (a box's 8 corners), also when read
    back from a saved result, and the figure draws them."""
    import json

    from endoik.io import export
    from endoik.models import unicycle_2r
    from endoik.viz import viewer

    post = Box((0.2, 0.4, 1.0), pose={"xyz": (1.0, 0.0, 0.5)}, name="post")
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50,
                    constraints=[Collision(Scene([post]))])
    res = ek.solve(pr, (2.0, 0.0), max_iter=1)
    sc = viewer.scene(res)
    assert [b["name"] for b in sc["bodies"]] == ["post"]
    V = np.asarray(sc["bodies"][0]["points"])
    np.testing.assert_allclose(V.min(axis=0), [0.9, -0.2, 0.0])
    np.testing.assert_allclose(V.max(axis=0), [1.1, 0.2, 1.0])
    data = res.to_dict()
    data["trajectory"] = export.trajectory_record(res)
    (tmp_path / "r.json").write_text(json.dumps(data))
    again = viewer.read_result(tmp_path / "r.json")
    np.testing.assert_allclose(again["bodies"][0]["points"], V)
    fig = viewer.figure(sc)
    assert any(getattr(tr, "name", "") == "scene: post" for tr in fig.data)


@pytest.mark.slow  # a TIAGo solve and its page
def test_the_view_draws_the_robot_bodies_and_the_closest_approach(tmp_path: Path) -> None:
    """A collision-constrained TIAGo solve: the page holds a mesh trace per robot body at each
    frame of the slider and the closest-approach curve with the margin; the curve's values are
    coal's least distance over the constraint's pairs recomputed at a few times."""
    from endoik.io.export import motion
    from endoik.viz import viewer

    target = np.array([[1, 0, 0, 1.5], [0, 1, 0, 0.0], [0, 0, 1, 0.85], [0, 0, 0, 1.0]])
    pr, res = _tiago_solve(target)
    sc = viewer.scene(res)
    robot = sc["robot"]
    geo = RobotGeometry.tiago()
    assert [b["name"] for b in robot["bodies"]] == list(geo.names)
    cl = robot["clearance"]
    mo = motion(res)
    assert cl["margin"] == 0.02 and len(cl["d"]) == mo.t.size == len(sc["t"])
    # coal again, at three times: the constraint's pairs, the bodies posed by the geometry
    con = pr.constraints[0]
    fam = bind(pr, [con], factor=1).families[0]
    x = res.problem.split(res.c)[1]
    req = coal.DistanceRequest()
    req.gjk_tolerance = req.epa_tolerance = 1e-10  # coal's default 1e-6 is looser than 1e-9
    for j in (0, mo.t.size // 2, mo.t.size - 1):
        poses = geo.bind(pr.model).evaluate(mo.q[j:j + 1], x)
        own = [coal.Transform3s(poses.R[0, b].copy(), poses.p[0, b].copy())
               for b in range(len(geo.bodies))]
        world = [coal.Transform3s(b.pose[:3, :3].copy(), b.pose[:3, 3].copy())
                 for b in con.scene.bodies]
        ds = [coal.distance(geo.bodies[a].shape.coal(), own[a],
                            (geo.bodies[b].shape.coal() if sf else con.scene.bodies[b].coal()),
                            own[b] if sf else world[b], req, coal.DistanceResult())
              for a, b, sf in fam.pairs]
        assert cl["d"][j] == pytest.approx(min(ds), abs=1e-9)
    if res.status == ek.Status.CONVERGED:
        assert min(cl["d"]) >= 0.02 - 1e-9
    fig = viewer.figure(sc)
    names = [getattr(tr, "name", "") for tr in fig.data]
    assert {f"robot: {n}" for n in geo.names} <= set(names)
    curve = next(tr for tr in fig.data if tr.name == "closest approach")
    np.testing.assert_allclose(curve.y, cl["d"])
    margin = next(tr for tr in fig.data if str(tr.name).startswith("margin = "))
    np.testing.assert_allclose(margin.y, [0.02, 0.02])
    for fr in fig.frames:  # the bodies move with the slider
        assert sum(str(getattr(tr, "name", "")).startswith("robot: ") for tr in fr.data) == \
            len(geo.names)
    page = viewer.write_html(res, tmp_path / "view.html").read_text()
    assert "robot: hand_safety_box" in page and "closest approach" in page


@pytest.mark.slow  # a shelf solve and SciPy integration, about 2 s
def test_driven_arm_shelf_reach_keeps_every_pair_apart_in_the_true_motion() -> None:
    """TIAGo with the robot defaults (the arm's joints driven from its start state by controls,
    the rest-to-rest basis, the URDF's joint limits, timed to its speed limits) reaches between
    the shelf's boards: converged, and on 2,000 samples of the motion integrated by SciPy
    (DOP853 of SymPy's G, none of endoik's kernels), coal keeps every pair of the constraint
    (robot - shelf and the self pairs, which now change along the motion) at least the margin
    apart (less 1e-6)."""
    import sympy as sp
    from scipy.integrate import solve_ivp

    con = Collision(Scene.load(SHELF), margin=0.02)
    pr = ek.Problem(ek.models.get("tiago"), constraints=[con])
    assert pr.p == 0 and pr.n == 11  # the arm's joints are postures
    target = np.array([[1, 0, 0, 1.5], [0, 1, 0, 0.0], [0, 0, 1, 0.85], [0, 0, 0, 1.0]])
    res = ek.solve(pr, target)
    assert res.status == ek.Status.CONVERGED, res.message
    rp = res.problem
    model = rp.model
    Gf = sp.lambdify(list(model.q), model.G.subs(model.params), "numpy")
    ts = np.linspace(0.0, rp.T, 2000)
    sol = solve_ivp(lambda t, q: np.asarray(Gf(*q), float) @ rp.controls(res.c, t)[0],
                    (0.0, rp.T), rp.q0, t_eval=ts, rtol=1e-11, atol=1e-12, method="DOP853")
    assert sol.success
    fam = bind(rp, [con], factor=1).families[0]
    assert fam.pself.any() and not fam.static
    _, D = fam.pair_distances(sol.y.T, np.zeros(0))
    k = np.unravel_index(np.argmin(D), D.shape)
    assert D.min() >= 0.02 - 1e-6, (fam.labels[k[1]], ts[k[0]], D.min())


def test_a_saved_view_with_a_broken_robot_entry_is_refused(tmp_path: Path) -> None:
    """A saved scene's robot bodies are checked before they are drawn: a pose array of the
    wrong length is an InvalidInputError naming view.robot."""
    import json

    from endoik.viz import viewer

    target = np.array([[1, 0, 0, 1.5], [0, 1, 0, 0.0], [0, 0, 1, 0.85], [0, 0, 0, 1.0]])
    _, res = _tiago_solve(target)
    sc = viewer.scene(res)
    (tmp_path / "ok.json").write_text(json.dumps({"view": sc}))
    again = viewer.read_result(tmp_path / "ok.json")
    assert again["robot"]["clearance"]["d"] == sc["robot"]["clearance"]["d"]
    sc["robot"]["p"] = sc["robot"]["p"][:-1]
    (tmp_path / "bad.json").write_text(json.dumps({"view": sc}))
    with pytest.raises(InvalidInputError, match="view.robot.p"):
        viewer.read_result(tmp_path / "bad.json")


@pytest.mark.slow
def test_driven_arm_target_inside_a_board_ends_at_a_local_minimum_naming_the_pair() -> None:
    """TIAGo with its arm driven (the robot defaults), the gripper's pose inside the middle
    board: a KKT point of ||e|| on the collision constraints' boundary, so ``local_minimum``
    (never converged), naming the pair that binds and the closest point reached, which keeps
    the hand above the board."""
    con = Collision(Scene.load(SHELF), margin=0.02)
    pr = ek.Problem(ek.models.get("tiago"), constraints=[con])
    target = np.array([[1, 0, 0, 1.55], [0, 1, 0, 0.0], [0, 0, 1, 0.62], [0, 0, 0, 1.0]])
    res = ek.solve(pr, target)
    assert res.status == ek.Status.LOCAL_MINIMUM, res.message
    assert "hand_safety_box - middle board >= 0.02" in res.message
    assert "the closest point reached is K(c)" in res.message
    assert res.final_error > 0.05
    y = res.problem.kinematics(res.c)
    assert y[2] > 0.63  # the tool's height: above the board's top face


@pytest.mark.slow
def test_target_behind_the_shelf_back_is_never_converged_and_names_the_back() -> None:
    """A target behind the shelf's back panel, which no collision-free configuration reaches
    from the front: not converged, the message naming the back panel's pair and the closest
    point reached."""
    con = Collision(Scene.load(SHELF), margin=0.02)
    pr = ek.Problem(ek.models.get("tiago"), constraints=[con])
    target = np.array([[1, 0, 0, 1.95], [0, 1, 0, 0.0], [0, 0, 1, 0.85], [0, 0, 0, 1.0]])
    res = ek.solve(pr, target, max_iter=50)  # ||e|| is on its plateau after about 30
    assert res.status != ek.Status.CONVERGED
    assert "- back >= 0.02" in res.message
    assert "the closest point reached is K(c)" in res.message
