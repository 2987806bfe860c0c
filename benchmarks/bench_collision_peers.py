"""The TIAGo shelf reach of ``bench_collision.py`` solved by endoik and by two peers on the same
targets: CasADi + IPOPT on the same nonholonomic problem, and pink (Pinocchio differential IK
with collision barriers) on a holonomic base.

* endoik: ``ek.solve`` with the settings of ``bench_collision.py`` (``ek.Collision(shelf)``,
  margin 0.02 m, the joint limits, SRI(1e-3), adaptive step; the static-arm TIAGo, Fourier basis
  of order 1 over T = 2 s, 100 RK4 steps).
* CasADi + IPOPT: ``min ||c - c0||_M^2`` subject to the end pose at T (position, and the
  rotation error ``vee(R_d^T R - R^T R_d) / 2``), the same joint limits, and the same distance
  constraints at the same samples (the 101 RK4 grid times): every robot body as spheres covering
  its collision geometry (k-means of its hull's points, each sphere the smallest about its
  cluster's centroid holding its points), every scene box by the exact point-box signed
  distance, each sphere at least the margin from each box it is paired with in endoik's
  ``Collision`` and, for endoik's self pairs, from the spheres of the other body at t = 0 (the
  arm is static). The platform's postures are the same RK4 chain of ``q' = G(q) u`` with the
  same control basis, rebuilt in CasADi from the model's SymPy ``G`` (no endoik kernel); the
  body poses from the same chain constants as endoik's geometry.
* pink: TIAGo's URDF with a planar (holonomic) root joint, the torso and arm joints free and the
  others locked; a frame task on ``arm_tool_link``, a small posture task, the URDF limits, and a
  collision barrier (``SelfCollisionBarrier`` over the same link - board pairs and self pairs,
  the boards added to Pinocchio's collision model) with ``d_min`` the margin; integrated with
  ``dt`` until the tool is within 1e-4 of the target pose. It plans a path of configurations,
  not a control over time.

A solve succeeds when its solver reports success, the end pose is within 1e-4 of the target and
(nonholonomic solvers) the motion integrated by SciPy (DOP853) keeps every pair at least the
margin apart by coal at 2,000 samples (less 1e-6); for pink, its path keeps every pair at least
the margin apart (coal on Pinocchio's meshes at each step). Drivable: the lateral velocity the
base is commanded, ``|-sin(theta) x' + cos(theta) y'|`` (zero by construction for ``G`` of the
unicycle; for pink the planar joint's ``v_y``), which a differential drive cannot execute.

Time per solve: CPU time (``time.process_time``), each solver warm (one solve of the first
target before timing). Orders: all targets of one solver then the other's, both ways; and
interleaved in blocks of ``--block`` targets.

Run: python benchmarks/bench_collision_peers.py [--targets 20] [--block 5] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import endoik as ek
from endoik.constraints import bind

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from bench_collision import CASES, SCENES, SETTINGS, goal_clear, problems, true_clearance
from nlp_peer import _casadi_fn

MARGIN = 0.02
POSE_TOL = 1e-4
#: IPOPT's CPU-time limit per solve (s): a solve that needs more counts as failed.
IPOPT_CPU_LIMIT = 10.0


# --- targets --------------------------------------------------------------------------------
def shelf_targets(count: int, seed: int = 0) -> tuple[ek.Problem, ek.Problem, list[np.ndarray]]:
    """The free and collision problems and ``count`` shelf targets drawn as in
    ``bench_collision.py`` (those whose free goal posture is collision-free)."""
    _, scene_file, draw = CASES["tiago-shelf"]
    scene = ek.Scene.load(SCENES / scene_file)
    free_pr, pr = problems("tiago", scene)
    con = pr.constraints[0]
    c0 = ek.models.start_configuration(pr)
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    tries = 0
    while len(out) < count and tries < 20 * count:
        tries += 1
        target = draw(rng)
        free = ek.solve(free_pr, target, c0, **SETTINGS)
        if free.status == ek.Status.CONVERGED and goal_clear(free_pr, free.c, con):
            out.append(target)
    return free_pr, pr, out


def pose_error(T: np.ndarray, target: np.ndarray) -> float:
    """Position error plus rotation angle between two poses."""
    dR = target[:3, :3].T @ T[:3, :3]
    ang = float(np.arccos(np.clip((np.trace(dR) - 1.0) / 2.0, -1.0, 1.0)))
    return float(np.linalg.norm(T[:3, 3] - target[:3, 3])) + ang


# --- endoik ---------------------------------------------------------------------------------
class Endoik:
    name = "endoik"

    def __init__(self, pr: ek.Problem) -> None:
        self.pr = pr
        self.con = pr.constraints[0]
        self.c0 = ek.models.start_configuration(pr)

    def solve(self, target: np.ndarray) -> dict[str, Any]:
        t0 = time.process_time()
        res = ek.solve(self.pr, target, self.c0, **SETTINGS)
        cpu = time.process_time() - t0
        ok = res.status == ek.Status.CONVERGED
        clear = true_clearance(res.problem, res.c, self.con) if ok else None
        err = pose_error(self.pr.pose(res.c), target)
        return {"cpu_s": cpu, "reported": ok, "pose_error": err, "clearance": clear,
                "lateral_speed": 0.0,
                "success": bool(ok and err < POSE_TOL and clear is not None and clear >= -1e-6)}


# --- CasADi + IPOPT -------------------------------------------------------------------------
def sphere_cover(points: np.ndarray, k: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``k`` spheres whose union holds ``points`` (V, 3): k-means centroids, each radius the
    largest distance to its cluster's points."""
    from scipy.cluster.vq import kmeans2

    k = max(1, min(k, len(points)))
    if k == 1:
        cen = points.mean(axis=0, keepdims=True)
        lab = np.zeros(len(points), dtype=int)
    else:
        cen, lab = kmeans2(points, k, seed=seed, minit="++")
    keep = [j for j in range(len(cen)) if np.any(lab == j)]
    C = np.array([points[lab == j].mean(axis=0) for j in keep])
    R = np.array([np.linalg.norm(points[lab == j] - C[i], axis=1).max()
                  for i, j in enumerate(keep)])
    return C, R


def surface_points(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points on the convex hull of ``points`` (V, 3), about ``spacing`` apart on each of its
    triangles (the hull's vertices included)."""
    from endoik.viz.collisions import hull

    V, F = hull(points)
    out = [V]
    for tri in F:
        A, B, C = V[tri]
        n = int(np.ceil(max(np.linalg.norm(B - A), np.linalg.norm(C - A)) / spacing))
        if n < 2:
            continue
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = i + j <= n
        a, b = i[keep] / n, j[keep] / n
        out.append(A + a[:, None] * (B - A) + b[:, None] * (C - A))
    return np.vstack(out)


def body_spheres(geo: Any, size: float = 0.06, most: int = 10
                 ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per robot body, spheres (centres in its frame, radii) covering its collision shape's
    hull (points on its surface about 1 cm apart): about one per ``size`` metres of its
    longest extent, at most ``most``."""
    out = []
    for body in geo.bodies:
        pts = surface_points(body.shape.outline(), 0.01)  # in the frame the body is fixed to
        ext = float(np.max(pts.max(axis=0) - pts.min(axis=0)))
        out.append(sphere_cover(pts, int(np.clip(np.ceil(ext / size), 1, most))))
    return out


class Casadi:
    name = "casadi-ipopt"

    def __init__(self, pr: ek.Problem, size: float = 0.06, collisions: bool = True,
                 staged: bool = True, **ipopt: Any) -> None:
        import casadi as ca

        self.pr = pr
        self.con = pr.constraints[0]
        self.c0 = ek.models.start_configuration(pr)
        model = pr.model
        fam = bind(pr, [self.con], factor=1).families[0]
        geo, scene = fam.geo, self.con.scene
        s, n, m, b, p = pr.s, pr.n, pr.m, pr.b, pr.p
        mb = m * b
        prm = dict(model.params)
        qs, xs = list(model.q), list(model.x)
        f_G = _casadi_fn(ca, qs, list(model.G.subs(prm)))
        f_k = _casadi_fn(ca, qs + xs, list(model.k.subs(prm)))
        c = ca.SX.sym("c", s)
        lam, x = c[:mb], c[mb:]

        def rhs(qv: Any, tab: np.ndarray) -> Any:
            u = [ca.dot(lam[i * b:(i + 1) * b], ca.DM(tab)) for i in range(m)]
            Gv = f_G(*[qv[a] for a in range(n)])
            return ca.vertcat(*[sum(Gv[a * m + i] * u[i] for i in range(m)) for a in range(n)])

        q = ca.DM(pr.q0)
        Q = [q]
        ht = pr.ht
        for j in range(pr.steps):  # the same RK4 chain as endoik's (same basis tables)
            k1 = rhs(q, pr.tab1[j])
            k2 = rhs(q + 0.5 * ht * k1, pr.tab2[j])
            k3 = rhs(q + 0.5 * ht * k2, pr.tab2[j])
            k4 = rhs(q + ht * k3, pr.tab4[j])
            q = q + ht / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            Q.append(q)
        y = f_k(*([Q[-1][a] for a in range(n)] + [x[j] for j in range(p)]))
        Rm = ca.reshape(ca.vertcat(*y[3:12]), 3, 3).T  # row-major rotation
        pos = ca.vertcat(*y[:3])
        yd = ca.SX.sym("yd", 12)
        Rd = ca.reshape(yd[3:12], 3, 3).T
        E = Rd.T @ Rm - Rm.T @ Rd
        task = ca.vertcat(pos - yd[:3], 0.5 * ca.vertcat(E[2, 1], E[0, 2], E[1, 0]))
        # the joints of the geometry's chain among x
        jx = [[str(sym) for sym in xs].index(name) for name in geo.joints]
        spheres = body_spheres(geo, size)
        self.spheres = spheres
        frames_R, frames_o = self._frames(ca, geo, [x[j] for j in jx])
        boxes = [(bd.pose[:3, :3], bd.pose[:3, 3], 0.5 * np.array(bd.size))
                 for bd in scene.bodies]
        g: list[Any] = [task]
        lo: list[np.ndarray] = [np.zeros(6)]
        hi: list[np.ndarray] = [np.zeros(6)]
        # joint limits (the static joints)
        for lim in pr.constraints[1:]:
            names = [str(sym) for sym in xs]
            for jn, low, up in zip(lim.joints, lim.lower, lim.upper, strict=True):
                g.append(x[names.index(jn)])
                lo.append(np.array([low]))
                hi.append(np.array([up]))
        world = [(a, w) for a, w, sf in fam.pairs if not sf and collisions]
        own = [(a, w) for a, w, sf in fam.pairs if sf and collisions]

        def local_spheres(a: int) -> list[tuple[Any, float]]:
            """Sphere centres of body ``a`` in the arm base frame (mount) and radii."""
            Fr, Fo = frames_R[geo.bodies[a].frame], frames_o[geo.bodies[a].frame]
            C, R = spheres[a]
            return [(Fo + Fr @ ca.DM(C[i]), float(R[i])) for i in range(len(R))]

        loc = [local_spheres(a) for a in range(len(geo.bodies))]
        for (a, w) in world:
            Rb, pb, h = boxes[w]
            for cen, r in loc[a]:
                rows = []
                for qj in Q:  # the platform pose at each RK4 grid time
                    cth, sth = ca.cos(qj[2]), ca.sin(qj[2])
                    wx = qj[0] + cth * cen[0] - sth * cen[1]
                    wy = qj[1] + sth * cen[0] + cth * cen[1]
                    pw = ca.vertcat(wx, wy, cen[2])
                    loc_p = ca.DM(Rb.T) @ (pw - ca.DM(pb))
                    dq = ca.fabs(loc_p) - ca.DM(h)
                    outside = ca.sqrt(ca.sumsqr(ca.fmax(dq, 0.0)) + 1e-12)
                    inside = ca.fmin(ca.mmax(dq), 0.0)
                    rows.append(outside + inside - r)
                g.append(ca.vertcat(*rows))
                lo.append(np.full(len(rows), MARGIN))
                hi.append(np.full(len(rows), np.inf))
        # static arm: the self distances are the same at every time; sphere pairs closer than
        # the margin at the start are left out (as endoik leaves out pairs touching at home)
        for (a, bb) in own:
            for ca_, ra in loc[a]:
                for cb, rb in loc[bb]:
                    dist = ca.norm_2(ca_ - cb) - ra - rb
                    if float(ca.Function("d0", [c], [dist])(self.c0)) < MARGIN:
                        continue
                    g.append(dist)
                    lo.append(np.array([MARGIN]))
                    hi.append(np.array([np.inf]))
        self.g_fn = ca.Function("g", [c, yd], [ca.vertcat(*g)])
        self.n_constraints = int(sum(len(v) for v in lo))
        z = c - ca.DM(self.c0)
        obj = ca.mtimes([z.T, ca.DM(np.asarray(pr.M, float)), z])
        self.lbg, self.ubg = np.concatenate(lo), np.concatenate(hi)
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-8,
                "ipopt.max_iter": 500, "ipopt.sb": "yes",
                "ipopt.max_cpu_time": IPOPT_CPU_LIMIT,
                "ipopt.hessian_approximation": "limited-memory",
                "ipopt.mu_strategy": "adaptive"} | {f"ipopt.{k}": v for k, v in ipopt.items()}
        self.solver = ca.nlpsol("peer", "ipopt", {"x": c, "p": yd, "f": obj,
                                                  "g": ca.vertcat(*g)}, opts)
        # the first stage: the same NLP without the distance rows (task and joint limits)
        limit_rows = sum(len(lim.joints) for lim in pr.constraints[1:])
        self.n_free = 6 + limit_rows
        self.free = ca.nlpsol("peer_free", "ipopt", {"x": c, "p": yd, "f": obj,
                                                     "g": ca.vertcat(*g[:1 + limit_rows])},
                              opts | {"ipopt.hessian_approximation": "exact"})
        self.staged = staged

    @staticmethod
    def _frames(ca: Any, geo: Any, joints: list[Any]) -> tuple[list[Any], list[Any]]:
        """The chain's frames on the platform (before the platform's pose), as in
        ``RobotGeometry._frames``."""
        R = ca.DM(geo.mount[:3, :3])
        o = ca.DM(geo.mount[:3, 3])
        fr, fo = [R], [o]
        for i in range(len(geo.joints)):
            C = geo.constants[i]
            o = o + R @ ca.DM(C[:3, 3])
            R = R @ ca.DM(C[:3, :3])
            a = np.asarray(geo.axes_local[i], float)
            if geo.kinds[i] == "prismatic":
                o = o + (R @ ca.DM(a)) * joints[i]
            else:
                K = ca.DM([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
                th = joints[i]
                R = R @ (ca.DM.eye(3) + ca.sin(th) * K + (1 - ca.cos(th)) * (K @ K))
            fr.append(R)
            fo.append(o)
        return fr, fo

    def solve(self, target: np.ndarray) -> dict[str, Any]:
        yd = self.pr.target(target)
        t0 = time.process_time()
        x0 = self.c0
        if self.staged:  # from the solution without the distance rows
            nf = self.n_free
            x0 = np.array(self.free(x0=self.c0, p=yd, lbg=self.lbg[:nf],
                                    ubg=self.ubg[:nf])["x"]).ravel()
        sol = self.solver(x0=x0, p=yd, lbg=self.lbg, ubg=self.ubg)
        cpu = time.process_time() - t0
        st = self.solver.stats()
        cs = np.array(sol["x"]).ravel()
        ok = bool(st["success"])
        err = pose_error(self.pr.pose(cs), target)
        clear = true_clearance(self.pr, cs, self.con) if ok else None
        return {"cpu_s": cpu, "reported": ok, "status": st["return_status"],
                "iterations": int(st["iter_count"]), "pose_error": err, "clearance": clear,
                "lateral_speed": 0.0,
                "success": bool(ok and err < POSE_TOL and clear is not None and clear >= -1e-6)}


# --- pink -----------------------------------------------------------------------------------
class Pink:
    name = "pink"

    def __init__(self, pr: ek.Problem, dt: float = 0.02, max_steps: int = 1500) -> None:
        import coal
        import pinocchio as pin

        from endoik.models.robots import example_robot_data

        self.pin, self.coal = pin, coal
        self.dt, self.max_steps = dt, max_steps
        con = pr.constraints[0]
        fam = bind(pr, [con], factor=1).families[0]
        geo = fam.geo
        path = example_robot_data("tiago_description/robots/tiago.urdf")
        share = next(pp for pp in path.parents if pp.name == "example-robot-data").parent
        full = pin.buildModelFromUrdf(str(path), pin.JointModelPlanar())
        gfull = pin.buildGeomFromUrdf(full, str(path), pin.GeometryType.COLLISION,
                                      package_dirs=[str(share)])
        keep = {"root_joint", *geo.joints}
        lock = [full.getJointId(jn) for jn in full.names[1:] if jn not in keep]
        q_ref = pin.neutral(full)
        self.model, self.geom = pin.buildReducedModel(full, gfull, lock, q_ref)
        links = {bd.link for bd in geo.bodies}
        names = [go.name for go in self.geom.geometryObjects]
        for nm in names:  # only the links endoik's geometry has
            if nm.rsplit("_", 1)[0] not in links:
                self.geom.removeGeometryObject(nm)
        robot_objs: dict[str, list[int]] = {}
        for i, go in enumerate(self.geom.geometryObjects):
            robot_objs.setdefault(go.name.rsplit("_", 1)[0], []).append(i)
        box_ids = []
        for bd in con.scene.bodies:
            go = pin.GeometryObject(f"scene_{bd.name}", 0, 0, pin.SE3(bd.pose[:3, :3],
                                                                       bd.pose[:3, 3]),
                                    coal.Box(*np.array(bd.size, float)))
            box_ids.append(self.geom.addGeometryObject(go))
        for a, w, sf in fam.pairs:
            la = geo.bodies[a].link
            others = robot_objs.get(geo.bodies[w].link, []) if sf else [box_ids[w]]
            for ia in robot_objs.get(la, []):
                for ib in others:
                    if ia != ib:
                        self.geom.addCollisionPair(pin.CollisionPair(min(ia, ib), max(ia, ib)))
        self.n_pairs = len(self.geom.collisionPairs)
        self.q0 = pin.neutral(self.model)
        c0 = ek.models.start_configuration(pr)
        for jn, val in zip([str(sym) for sym in pr.model.x], c0[pr.m * pr.b:], strict=True):
            self.q0[self.model.joints[self.model.getJointId(jn)].idx_q] = val

    def solve(self, target: np.ndarray) -> dict[str, Any]:
        import pink
        from pink.barriers import SelfCollisionBarrier
        from pink.tasks import FrameTask, PostureTask

        pin = self.pin
        t0 = time.process_time()
        data, gdata = self.model.createData(), self.geom.createData()
        conf = pink.Configuration(self.model, data, self.q0.copy(), collision_model=self.geom,
                                  collision_data=gdata)
        tool = FrameTask("arm_tool_link", position_cost=1.0, orientation_cost=1.0)
        tool.set_target(pin.SE3(target[:3, :3], target[:3, 3]))
        posture = PostureTask(cost=1e-3)
        posture.set_target(self.q0)
        barrier = SelfCollisionBarrier(n_collision_pairs=self.n_pairs, gain=20.0,
                                       safe_displacement_gain=1.0, d_min=MARGIN)
        least, lateral, side, ahead, err = np.inf, 0.0, 0.0, 0.0, np.inf
        ok = False
        for _ in range(self.max_steps):
            T = conf.get_transform_frame_to_world("arm_tool_link").homogeneous
            err = pose_error(T, target)
            least = min(least, float(min(r.min_distance for r in gdata.distanceResults)))
            if err < POSE_TOL:
                ok = True
                break
            vel = pink.solve_ik(conf, [tool, posture], self.dt, solver="daqp",
                                barriers=[barrier], safety_break=False)
            # the planar joint's velocity is in the base's frame: v_y is sideways
            lateral = max(lateral, abs(float(vel[1])))
            side += abs(float(vel[1])) * self.dt
            ahead += abs(float(vel[0])) * self.dt
            conf.integrate_inplace(vel, self.dt)
        cpu = time.process_time() - t0
        clear = least - MARGIN
        return {"cpu_s": cpu, "reported": ok, "pose_error": err, "clearance": clear,
                "lateral_speed": lateral, "lateral_path_m": side, "forward_path_m": ahead,
                "steps": _ + 1, "success": bool(ok and clear >= -1e-6)}


# --- the runs -------------------------------------------------------------------------------
def run(solvers: dict[str, Any], targets: list[np.ndarray], schedule: list[tuple[str, int]]
        ) -> dict[str, list[dict[str, Any]]]:
    """Solve ``(solver, target index)`` in the order of ``schedule``."""
    out: dict[str, list[dict[str, Any]]] = {k: [] for k in solvers}
    for name, i in schedule:
        row = solvers[name].solve(targets[i])
        row["target"] = i
        out[name].append(row)
    return out


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    cpu = [r["cpu_s"] for r in rows]
    return {"success": sum(r["success"] for r in rows), "targets": len(rows),
            "reported": sum(r["reported"] for r in rows),
            "median_cpu_s": float(np.median(cpu)), "mean_cpu_s": float(np.mean(cpu)),
            "max_lateral_speed": float(max(r["lateral_speed"] for r in rows)),
            "median_lateral_path_m": float(np.median([r.get("lateral_path_m", 0.0)
                                                      for r in rows])),
            "median_forward_path_m": float(np.median([r.get("forward_path_m", np.nan)
                                                      for r in rows])),
            "min_clearance": min((r["clearance"] for r in rows if r["clearance"] is not None),
                                 default=None)}


def schedules(names: list[str], count: int, block: int) -> dict[str, list[tuple[str, int]]]:
    """Back to back in both orders of the first solver against each other, and interleaved in
    blocks."""
    ref = names[0]
    out: dict[str, list[tuple[str, int]]] = {}
    for other in names[1:]:
        a = [(ref, i) for i in range(count)]
        b = [(other, i) for i in range(count)]
        out[f"{ref} then {other}"] = a + b
        out[f"{other} then {ref}"] = b + a
        inter: list[tuple[str, int]] = []
        for k in range(0, count, block):
            rng = range(k, min(k + block, count))
            inter += [(ref, i) for i in rng] + [(other, i) for i in rng]
        out[f"{ref}/{other} interleaved by {block}"] = inter
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=20)
    ap.add_argument("--block", type=int, default=5)
    ap.add_argument("--solvers", nargs="*", default=["endoik", "casadi-ipopt", "pink"])
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    _, pr, targets = shelf_targets(args.targets)
    makers: dict[str, Callable[[], Any]] = {"endoik": lambda: Endoik(pr),
                                            "casadi-ipopt": lambda: Casadi(pr),
                                            "pink": lambda: Pink(pr)}
    solvers = {}
    for name in args.solvers:
        t0 = time.process_time()
        solvers[name] = makers[name]()
        solvers[name].solve(targets[0])  # warm
        print(f"{name}: set up and warmed in {time.process_time() - t0:.1f} s CPU", flush=True)
    if "casadi-ipopt" in solvers:
        cs = solvers["casadi-ipopt"]
        print(f"casadi-ipopt: {sum(len(r) for _, r in cs.spheres)} spheres, "
              f"{cs.n_constraints} constraints", flush=True)
    out: dict[str, Any] = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                                       "load_before": os.getloadavg()},
                           "targets": [t[:3, 3].round(4).tolist() for t in targets], "runs": {}}
    for label, sched in schedules(list(solvers), len(targets), args.block).items():
        rows = run(solvers, targets, sched)
        summ = {k: summary(v) for k, v in rows.items() if v}
        out["runs"][label] = {"summary": summ, "rows": rows, "load_after": os.getloadavg()}
        print(label, json.dumps(summ), "load", os.getloadavg(), flush=True)
    ref = args.solvers[0]
    heads = {}
    for other in args.solvers[1:]:
        ratios = [r["summary"][other]["median_cpu_s"] / r["summary"][ref]["median_cpu_s"]
                  for lab, r in out["runs"].items() if other in r["summary"]]
        heads[other] = min(ratios)  # the least favourable to endoik
        print(f"headline: {other} / {ref} median CPU time per solve >= {min(ratios):.2f}x "
              f"(over the orders: {', '.join(f'{x:.2f}' for x in ratios)})", flush=True)
    out["headline_ratio"] = heads
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "bench_collision_peers.json").write_text(json.dumps(out, indent=1,
                                                                          default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
