"""Collision avoidance along the motion: the signed distance between the robot's bodies and the
world's, and between non-adjacent robot bodies, at least ``margin`` at every time.

:class:`Collision` is a constraint like :class:`~endoik.Obstacle`: bound to a problem it gives
rows ``margin - d(t_j) <= 0`` on the samples of the check grid (every ``stride``-th, by default
the RK4 grid's times), with

* ``d`` and the witness points from coal (``coal.distance``: GJK/EPA on the primitives and the
  meshes' convex hulls; negative in penetration);
* the gradient ``dg/dc = n . (dw_1/dc - dw_2/dc)``, ``n`` coal's unit normal from body 1 to body
  2 and ``w_i`` the witness points held fixed to their bodies (by the envelope theorem the
  derivative of the distance), ``dw/dc = (dw/dz) (dz/dc)`` with ``dw/dz`` from the chain's joint
  axes and ``dz/dc`` the trajectory sensitivities ``S_j`` of the platform's pose and the driven
  joints (unit columns for static joints);
* a between-sample margin from the bodies' speeds, a bound (:attr:`BoundGeometry.speeds`: for a
  body on a chain mounted on a platform, ``|w'| <= |v| + |heading'| rho + sum_j |q_j'|
  ell_j``, ``rho`` and ``ell_j`` the distances from the platform's point and from joint
  ``j``'s axis bounded by the chain's fixed link lengths and the body's extent, the rates
  bounded over the interval by :meth:`Speed.rates`): ``|d'| <= v_1 + v_2``, so
  ``margin - d <= 0`` holds between two samples once it holds at both with ``L dt / 2`` more;
* with static arm joints the robot moves rigidly with its platform, so a self pair is taken at
  the first sample only (its distance is the same at every time); a self pair's gradient is 0
  along the columns that move both bodies as one (:meth:`Poses.shared_columns`).

Pairs whose bounding volumes (:mod:`endoik.geometry.gaps`) are farther apart than any step could
close are not queried (their gap stands in for the distance; the step's reach from spectral
norms, :meth:`Poses.speed_gains`, :meth:`Poses.pair_speed_gains`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.constraints import (
    MARGIN_CAP,
    Constraint,
    Family,
    Motion,
    Rows,
    Speed,
    empty_rows,
    kept_along,
    number_text,
)
from endoik.errors import InvalidInputError, InvalidTypeError
from endoik.geometry.capsules import CapsuleGeometry, robot_geometry
from endoik.geometry.gaps import local_boxes, own_box_gaps, sphere_gaps, world_box_gaps
from endoik.geometry.poses import through_samples
from endoik.geometry.queries import PairQueries
from endoik.geometry.robot import RobotGeometry
from endoik.geometry.scene import Scene

if TYPE_CHECKING:
    from endoik.constraints import BoundConstraints

__all__ = ["Collision"]

Array = NDArray[np.float64]

#: coal's GJK and EPA tolerances (its default, 1e-6, leaves the witness points and the normal
#: of curved shapes a few 1e-4 off, which the gradient feels).
GJK_TOLERANCE = 1e-10

#: Pairs within this distance of their margin (bounding volumes) are queried exactly for the
#: reported values.
NEAR = 0.05
#: From this many self-pair entries on, the rows' candidates are culled by the bodies'
#: relative speed (:meth:`Poses.pair_speed_gains`) before coal is queried.
RELATIVE_AT = 200
#: How many motions' states a family keeps (the current one and a trial's).
KEPT = 2


@dataclass(frozen=True)
class Collision(Constraint):
    """Keep every robot body at least ``margin`` from every body of ``scene`` and, with
    ``self_collision``, from every robot body three or more joints away along the chain
    (:meth:`RobotGeometry.adjacent`), along the whole motion.

    Parameters
    ----------
    scene : Scene or path
        The world (a :class:`~endoik.geometry.Scene` or a TOML file for
        :meth:`Scene.load`).
    margin : float
        The least signed distance, in metres, at least 0 (default 0.02; 0 allows touching).
    self_collision : bool
        Also keep non-adjacent robot bodies apart (pairs closer than ``margin`` at the home
        posture, all joints 0 within their limits, are left out as touching by design).
    ignore : sequence
        Body names (a robot body, its link, or a world body) whose pairs are left out, or
        pairs ``(a, b)`` of names.
    robot : RobotGeometry, optional
        The robot's bodies; None takes the shipped geometry of the model
        (:func:`robot_geometry`).
    stride : int, optional
        Distances are taken at every ``stride``-th sample of the check grid (None: ``factor``,
        the RK4 grid's times); the between-sample margin covers the rest.

    Examples
    --------
    >>> import endoik as ek
    >>> shelf = ek.Scene([ek.geometry.Box((0.4, 0.8, 0.02), pose={"xyz": (1.2, 0, 0.8)})])
    >>> con = ek.Collision(shelf, margin=0.02)
    """

    scene: Any = None
    margin: float = 0.02
    self_collision: bool = True
    ignore: Sequence[Any] = ()
    robot: Any = None
    stride: int | None = None
    kind: str = field(default="collision", init=False, repr=False)

    def __post_init__(self) -> None:
        scene = self.scene
        if isinstance(scene, (str, os.PathLike)):
            scene = Scene.load(scene)
        if not isinstance(scene, Scene):
            raise InvalidTypeError("Collision.scene", self.scene, "an endoik.Scene or the path "
                                   "of a scene TOML file")
        object.__setattr__(self, "scene", scene)
        # a negative margin would let converged motions pass through the bodies it keeps apart
        object.__setattr__(self, "margin", v.real("Collision.margin", self.margin, low=0.0))
        if not isinstance(self.self_collision, bool):
            raise InvalidTypeError("Collision.self_collision", self.self_collision, "True or "
                                   "False")
        ign = self.ignore
        if isinstance(ign, str):
            ign = (ign,)
        out: list[Any] = []
        for item in ign:
            if isinstance(item, str) and item:
                out.append(item)
            elif isinstance(item, (tuple, list)) and len(item) == 2 and all(
                    isinstance(a, str) and a for a in item):
                out.append((item[0], item[1]))
            else:
                raise InvalidInputError("Collision.ignore", item, "body names or pairs of "
                                        "them")
        object.__setattr__(self, "ignore", tuple(out))
        if self.robot is not None and not isinstance(self.robot, (RobotGeometry,
                                                                  CapsuleGeometry)):
            raise InvalidTypeError("Collision.robot", self.robot, "None, an "
                                   "endoik.geometry.RobotGeometry or a CapsuleGeometry")
        if self.stride is not None:
            object.__setattr__(self, "stride", v.integer("Collision.stride", self.stride,
                                                         low=1, high=10_000))

    def describe(self) -> dict[str, Any]:
        out = {"kind": self.kind, "margin": self.margin, "self_collision": self.self_collision,
               "ignore": [list(i) if isinstance(i, tuple) else i for i in self.ignore],
               "scene": self.scene.describe()}
        if self.stride is not None:
            out["stride"] = self.stride
        return out

    def families(self, owner: int, bound: BoundConstraints) -> list[Family]:
        """The rows of this constraint on the problem of ``bound`` (see
        :mod:`endoik.constraints`).

        Parameters
        ----------
        owner : int
            The index of this constraint in the bound list.
        bound : BoundConstraints
            The list being bound: its problem and grid factor.

        Returns
        -------
        list of Family
            One family, a row per pair of bodies and collision sample.

        Raises
        ------
        ModelError
            The model has no collision geometry.
        """
        return [_Collisions(owner, bound.problem, self, bound.factor)]


class _Collisions(Family):
    """Rows ``margin - d_pair(t_j) <= 0`` for every pair of bodies at the collision samples."""

    needs_motion = True
    directional = True

    def __init__(self, owner: int, problem: Any, con: Collision, factor: int) -> None:
        import coal

        self.owner = owner
        self.problem = problem
        self.con = con
        self._coal = coal
        self.req = coal.DistanceRequest()
        self.req.gjk_tolerance = GJK_TOLERANCE
        self.req.epa_tolerance = GJK_TOLERANCE
        self.res = coal.DistanceResult()
        model = problem.model
        self.geo = con.robot if con.robot is not None else robot_geometry(model)
        self.bound = self.geo.bind(model)
        self.static = self.bound.rigid
        self.s, self.mb = problem.s, problem.m * problem.b
        self.margin = float(con.margin)
        geo, scene = self.geo, con.scene
        self.shapes = geo.coal_shapes()
        self.world = [b.coal() for b in scene.bodies]
        self.world_T = [coal.Transform3s(b.pose[:3, :3].copy(), b.pose[:3, 3].copy())
                        for b in scene.bodies]
        self.wc, self.wr = scene.bounding()
        # the bodies' frames and boxes, for a tighter cull than their spheres
        nb = len(scene.bodies)
        self._world_frame = (np.array([b.pose[:3, :3] for b in scene.bodies]).reshape(nb, 3, 3),
                             np.array([b.pose[:3, 3] for b in scene.bodies]).reshape(nb, 3))
        self._world_box, self._own_box = local_boxes(self.world), local_boxes(self.shapes)
        rnames = geo.names
        links = [b.link for b in geo.bodies]

        def ignored(a: tuple[str, ...], b: tuple[str, ...]) -> bool:
            for item in con.ignore:
                if isinstance(item, str):
                    if item in a or item in b:
                        return True
                elif (item[0] in a and item[1] in b) or (item[1] in a and item[0] in b):
                    return True
            return False

        self.pairs: list[tuple[int, int, bool]] = []  # (robot body, other, other is robot)
        self.labels = []
        for a in range(len(rnames)):
            for w in range(len(scene.bodies)):
                if ignored((rnames[a], links[a]), (scene.bodies[w].name,)):
                    continue
                self.pairs.append((a, w, False))
                self.labels.append(f"Collision: {rnames[a]} - {scene.bodies[w].name} >= "
                                   f"{number_text(self.margin)}")
        if con.self_collision:
            home = self._home_distances()
            for a in range(len(rnames)):
                for b in range(a + 1, len(rnames)):
                    if geo.adjacent(a, b) or home[(a, b)] < self.margin or ignored(
                            (rnames[a], links[a]), (rnames[b], links[b])):
                        continue
                    self.pairs.append((a, b, True))
                    self.labels.append(f"Collision: {rnames[a]} - {rnames[b]} (self) >= "
                                       f"{number_text(self.margin)}")
        self.queries = PairQueries(coal, self.shapes, self.world, self.world_T, self.pairs,
                                   self.req)
        self.pa = np.array([p[0] for p in self.pairs], dtype=np.int64)
        self.pb = np.array([p[1] for p in self.pairs], dtype=np.int64)
        self.pself = np.array([p[2] for p in self.pairs], dtype=bool)
        self.pr = np.where(self.pself, self.pb, 0)  # a self pair's other robot body (else 0)
        stride = con.stride if con.stride is not None else factor
        Nf = factor * problem.steps if problem.n else 0
        self.idx = np.unique(np.append(np.arange(0, Nf + 1, stride), Nf))
        self.t = np.linspace(0.0, problem.T, Nf + 1)[self.idx] if problem.n else np.zeros(1)
        self.speed = Speed(problem, self.t) if problem.n else None
        self._kept: dict[tuple[bytes, bytes], dict[str, Any]] = {}

    # --- evaluation ------------------------------------------------------------------------
    def _home_distances(self) -> dict[tuple[int, int], float]:
        geo = self.geo
        q, x = self.bound.home
        poses = self.bound.evaluate(q[None, :], x)
        out = {}
        B = len(geo.bodies)
        for a in range(B):
            for b in range(a + 1, B):
                if geo.adjacent(a, b):
                    continue
                out[(a, b)] = self._distance(self.shapes[a], poses.R[0, a], poses.p[0, a],
                                             self.shapes[b], self._T(poses.R[0, b],
                                                                     poses.p[0, b]))[0]
        return out

    def _T(self, R: Array, p: Array) -> Any:
        return self._coal.Transform3s(np.ascontiguousarray(R), np.ascontiguousarray(p))

    def _distance(self, s1: Any, R1: Array, p1: Array, s2: Any, T2: Any
                  ) -> tuple[float, Array, Array, Array]:
        res = self.res
        res.clear()
        d = self._coal.distance(s1, self._T(R1, p1), s2, T2, self.req, res)
        return float(d), np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2()), \
            np.array(res.normal)

    def _state(self, mo: Motion) -> dict[str, Any]:
        """Poses, bounds and speeds at the collision samples, kept with the motion, and for
        the last :data:`KEPT` motions with the family (the check of a trial's motion and the
        rows at it share one: the same ``c`` and postures, their distances queried once);
        with the sensitivities, ``Z = dz/dc`` and the gradient bounds."""
        key = ("collision", id(self))
        if key in mo.cache:
            return mo.cache[key]
        at = (mo.c.tobytes(), mo.q.tobytes())
        st = self._kept.get(at)
        if st is None:
            st = self._base(mo)
            self._kept[at] = st
            while len(self._kept) > KEPT:
                self._kept.pop(next(iter(self._kept)))
        if mo.S is not None and "Z" not in st:
            self._sensitive(st, mo)
        mo.cache[key] = st
        return st

    def _base(self, mo: Motion) -> dict[str, Any]:
        """The part of :meth:`_state` that the postures alone give."""
        if self.problem.n:
            q = mo.q[self.idx]
        else:
            q = np.zeros((1, 0))
        N = q.shape[0]
        poses = self.bound.evaluate(q, mo.x)
        lb = self._gaps(poses, poses.centres())
        P = len(self.pairs)
        st: dict[str, Any] = {"poses": poses, "lb": lb, "N": N,
                              "D": np.full((N, P), np.nan), "W1": np.zeros((N, P, 3)),
                              "W2": np.zeros((N, P, 3)), "NRM": np.zeros((N, P, 3))}
        # speeds (between-sample margins) and gradient bounds (which pairs a step can reach)
        if self.speed is not None and N > 1 and P:
            st["K"], st["L"] = self._speeds(q, mo, poses)
            half = np.minimum(0.5 * st["L"] * self.speed.dt[:, None], MARGIN_CAP)
            mbs = np.zeros((N, P))
            arg = np.zeros((N, P), dtype=np.int64)  # the interval whose bound is the margin
            mbs[:-1] = half
            arg[:-1] = np.arange(N - 1)[:, None]
            later = half >= mbs[1:]
            mbs[1:] = np.where(later, half, mbs[1:])
            arg[1:] = np.where(later, np.arange(N - 1)[:, None], arg[1:])
            st["mb"], st["arg"] = mbs, arg
            st["mgb"] = self._margin_gradient_bound(st)
        else:
            st["L"] = np.zeros((max(N - 1, 0), P))
            st["mb"] = np.zeros((N, P))
        if self.static and self.pself.any() and N > 1:
            # static joints: the robot moves rigidly with its platform, so a self pair's
            # distance is the same at every time; it is taken at the first sample only
            st["lb"][1:, self.pself] = np.inf
            st["mb"][:, self.pself] = 0.0
            st["L"][:, self.pself] = 0.0
            if "K" in st:
                st["K"] = (st["K"][0], st["K"][1] & ~self.pself)
        return st

    def _gaps(self, poses: Any, cen: Array) -> Array:
        """Lower bounds (N, P) on the pairs' distances (:mod:`endoik.geometry.gaps`): the
        larger of the bounding spheres' gap and a sphere's gap to a box: the robot body's to
        the world body's, the smaller robot body's to the larger one's."""
        rr, pa, pb = self.geo.radii, self.pa, self.pb
        own, world = np.flatnonzero(self.pself), np.flatnonzero(~self.pself)
        lb = np.zeros((cen.shape[0], len(self.pairs)))
        a, w = pa[world], pb[world]
        lb[:, world] = np.maximum(sphere_gaps(cen[:, a], rr[a], self.wc[w], self.wr[w]),
                                  world_box_gaps(cen, rr, self._world_frame, self._world_box,
                                                 (a, w)))
        a, b = pa[own], pb[own]
        big = rr[b] > rr[a]  # the smaller body's sphere to the larger one's box
        lb[:, own] = np.maximum(sphere_gaps(cen[:, a], rr[a], cen[:, b], rr[b]), own_box_gaps(
            (poses.R, poses.p), cen, rr, self._own_box, (np.where(big, a, b),
                                                         np.where(big, b, a))))
        return lb

    def _sensitive(self, st: dict[str, Any], mo: Motion) -> None:
        """``Z = dz/dc`` (N, nz, s) at the samples."""
        assert mo.S is not None
        N = st["N"]
        Z = np.zeros((N, len(self.bound.zrows), self.s))
        S = mo.S[self.idx] if self.problem.n else None
        for r, (kind, i) in enumerate(self.bound.zrows):
            if kind == "q" and S is not None:
                Z[:, r, :self.mb] = S[:, i]
            elif kind == "x":
                Z[:, r, self.mb + i] = 1.0
        st["Z"] = Z

    def _gradient_bounds(self, st: dict[str, Any]) -> Array:
        """The rows' gradient bounds ``gb`` (N, P) (kept): the two bodies'
        :meth:`Poses.speed_gains` through ``Z`` and the margin's gradient bound."""
        if "gb" not in st:
            gb = st["poses"].speed_gains(st["Z"])
            st["gb"] = gb[:, self.pa] + np.where(self.pself[None, :], gb[:, self.pr],
                                                 0.0) + st.get("mgb", 0.0)
        return st["gb"]

    def _speeds(self, q: Array, mo: Motion, poses: Any
                ) -> tuple[tuple[Array, NDArray[np.bool_]], Array]:
        """Per interval the bodies' gains (N-1, B, m) (with the pairs whose gains count,
        (P,)) and per interval and pair the bound on ``|d'|`` (N-1, P) they give with the
        controls' maxima: the sum of the two bodies' bounds on their points' speeds
        (:attr:`BoundGeometry.speeds`)."""
        assert self.speed is not None
        P, B, m = len(self.pairs), len(self.geo.bodies), self.problem.m
        live = np.ones(P, dtype=bool)
        rates = self.speed.rates(q, mo.lam)
        if rates is None:
            return (np.zeros((q.shape[0] - 1, B, m)), live), \
                np.full((q.shape[0] - 1, P), np.inf)
        K = self.bound.speeds(self.speed, rates, mo.x, poses)  # (N-1, B, m)
        with np.errstate(invalid="ignore"):
            Kb = np.einsum("kbm,km->kb", K, rates.umax)
        Kb = np.where(np.isnan(Kb), np.inf, Kb)
        L = Kb[:, self.pa] + np.where(self.pself[None, :], Kb[:, self.pr], 0.0)
        return (K, live), L

    def _pair_gains(self, st: dict[str, Any], i: NDArray[np.int64], ks: NDArray[np.int64]
                    ) -> Array:
        """The gains (C, m) of the pairs ``ks`` on the intervals ``i``: the sum of their
        bodies' (0 for a pair whose distance does not change)."""
        K, live = st["K"]
        Kp = K[i, self.pa[ks]] + np.where(self.pself[ks, None], K[i, self.pr[ks]], 0.0)
        return np.where(live[ks, None], Kp, 0.0)

    def _margin_gradient_bound(self, st: dict[str, Any]) -> Array:
        """A bound (N, P) on the norm of :meth:`_margin_gradient` of every row: ``dt / 2
        ||K_pair|| ||Phi||`` on the interval whose bound is the margin (0 where it is
        capped), with ``||K_pair|| <= ||K_1|| + ||K_2||``."""
        assert self.speed is not None
        K, live = st["K"]
        Kn = np.linalg.norm(K, axis=2)  # (N-1, B)
        i = st["arg"]
        Kp = Kn[i, self.pa[None, :]] + np.where(self.pself[None, :], Kn[i, self.pr[None, :]],
                                                0.0)
        out = 0.5 * self.speed.dt[i] * np.linalg.norm(self.speed.Phi, axis=1)[i] * Kp
        ok = np.isfinite(out) & (st["mb"] < MARGIN_CAP) & live[None, :]
        return np.where(ok, out, 0.0)

    def _margin_gradient(self, st: dict[str, Any], js: NDArray[np.int64],
                         ks: NDArray[np.int64], lam: Array) -> Array:
        """``d margin / d lambda`` (C, m b) of the rows ``(js, ks)``, through the controls'
        maxima (the gains held): the margin grows with the controls, which the step must see
        as it sees ``d``."""
        assert self.speed is not None
        m, b = self.problem.m, self.problem.b
        i = st["arg"][js, ks]
        Kp = self._pair_gains(st, i, ks)  # (C, m)
        sign = np.sign(lam.reshape(m, b))
        out = 0.5 * self.speed.dt[i][:, None, None] * Kp[:, :, None] * \
            self.speed.Phi[i][:, None, :] * sign[None]
        ok = np.isfinite(out).all(axis=(1, 2)) & (st["mb"][js, ks] < MARGIN_CAP)
        return np.where(ok[:, None], out.reshape(js.size, m * b), 0.0)

    def _exact(self, st: dict[str, Any], n: int, k: int) -> tuple[float, Array, Array, Array]:
        """coal's distance of pair ``k`` at sample ``n``, the witness points on the robot body
        and the other body, and the unit normal from the first to the second (kept)."""
        self._fill(st, np.array([n]), np.array([k]))
        return float(st["D"][n, k]), st["W1"][n, k], st["W2"][n, k], st["NRM"][n, k]

    def _fill(self, st: dict[str, Any], ns: NDArray[np.int64], ks: NDArray[np.int64]) -> None:
        """coal's distances at the entries ``(ns, ks)`` not yet computed for this motion."""
        self.queries.fill(st, ns, ks)

    def rows(self, mo: Motion, comp0: int, radius: float, along: Array | None = None,
             floor: float = 0.0) -> Rows:
        """The rows a step of length ``radius`` could violate; with ``along``, those the step
        ``along`` could violate and those within ``floor`` of their bound, screened by
        :meth:`_along` (a bound on ``dg/dc . along`` per entry) before coal is queried."""
        st = self._state(mo)
        if not self.pairs:
            return empty_rows(self.s)
        ub = self.margin - st["lb"]
        if along is not None:
            reach = self._along(st, along) + floor
        else:
            reach = radius * self._gradient_bounds(st) if radius > 0.0 and \
                math.isfinite(radius) else np.full_like(ub, 0.0 if radius == 0.0 else np.inf)
        js, ks = np.nonzero(ub + st["mb"] > -reach - 1e-12)
        if along is None:
            js, ks = self._relative(st, (js, ks), ub, radius)
        self._fill(st, js, ks)
        phi = self.margin - st["D"][js, ks]
        mb = st["mb"][js, ks]
        if along is None and "pg" in st and math.isfinite(radius):  # the self pairs' reach
            reach = np.where(self.pself[None, :], radius * st["pg"], reach)
        near = phi + mb > -reach[js, ks] - 1e-12
        js, ks, phi, mb = js[near], ks[near], phi[near], mb[near]
        if not js.size:
            return empty_rows(self.s)
        w1, w2, nrm = st["W1"][js, ks], st["W2"][js, ks], st["NRM"][js, ks]
        poses = st["poses"]
        J = poses.point_jacobians(js, self.pa[ks], w1)
        sel = np.nonzero(self.pself[ks])[0]
        if sel.size:
            J[sel] -= poses.point_jacobians(js[sel], self.pb[ks[sel]], w2[sel])
            if hasattr(poses, "shared_columns"):  # they move both bodies as one: d'= 0
                J[sel] *= ~poses.shared_columns(self.pa[ks[sel]], self.pb[ks[sel]])[:, None]
        G = through_samples(np.einsum("ci,cij->cj", nrm, J), st["Z"], js)
        if "K" in st and self.mb:
            G[:, :self.mb] += self._margin_gradient(st, js, ks, mo.lam)
        if along is not None:
            ok = kept_along(phi + mb, G @ along, floor)
        elif math.isfinite(radius):
            ok = phi + mb > -radius * np.linalg.norm(G, axis=1) - 1e-12
        else:
            ok = np.ones(phi.size, dtype=bool)
        return Rows(phi[ok], G[ok], mb[ok], (comp0 + ks[ok]).astype(np.int64), self.t[js[ok]])

    def _along(self, st: dict[str, Any], d: Array) -> Array:
        """A bound (N, P) on ``|dg/dc . d|`` of every entry: ``dz = Z d`` at each sample, the
        bodies' :meth:`Poses.displacement_gains` (for a self pair the pair's), and the
        margin's gradient bounded by its norm's bound times ``||d||``."""
        own = np.flatnonzero(self.pself)
        gain, pair = st["poses"].displacement_gains(np.matmul(st["Z"], d), self.pa[own],
                                                    self.pb[own])
        out = gain[:, self.pa]
        out[:, own] = pair
        return out + st.get("mgb", 0.0) * float(np.linalg.norm(d))

    def _relative(self, st: dict[str, Any], at: tuple[NDArray[np.int64], NDArray[np.int64]],
                  ub: Array, radius: float) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """The entries ``at`` less the self pairs that a step of ``radius`` cannot bring
        within the margin by the bound on the two bodies' relative speed
        (:meth:`Poses.pair_speed_gains`, at every sample once per motion), where there are
        enough of them to pay for it."""
        js, ks = at
        own = np.flatnonzero(self.pself[ks])
        poses = st["poses"]
        if own.size < RELATIVE_AT or not (0.0 < radius < math.inf) or \
                not hasattr(poses, "pair_speed_gains"):
            return js, ks
        if "pg" not in st:
            st["pg"] = np.zeros_like(ub)
            st["pg"][:, self.pself] = poses.pair_speed_gains(st["Z"], self.pa[self.pself],
                                                             self.pb[self.pself])
            st["pg"] += st.get("mgb", 0.0)
        j, k = js[own], ks[own]
        drop = np.zeros(js.size, dtype=bool)
        drop[own] = ub[j, k] + st["mb"][j, k] <= -radius * st["pg"][j, k] - 1e-12
        return js[~drop], ks[~drop]

    def values(self, mo: Motion) -> tuple[Array, Array]:
        """Per pair a bound on ``max (margin - d)`` along the motion: coal's distances where
        the bounding volumes come within :data:`NEAR` of the margin (their gap elsewhere),
        raised between samples by the speeds."""
        st = self._state(mo)
        P = len(self.pairs)
        if not P:
            return np.zeros(0), np.zeros(0)
        phi = self.margin - st["lb"]
        js, ks = np.nonzero(phi + st["mb"] > -NEAR)
        self._fill(st, js, ks)
        phi[js, ks] = self.margin - st["D"][js, ks]
        if self.static and self.pself.any() and phi.shape[0] > 1:
            phi[1:, self.pself] = phi[0, self.pself]
        if phi.shape[0] > 1 and self.speed is not None:
            top, when = self.speed.peak(phi, -st["L"], st["L"])
        else:
            top, when = phi, np.broadcast_to(self.t[:phi.shape[0], None], phi.shape)
        j = np.argmax(top, axis=0)
        return top[j, np.arange(P)], when[j, np.arange(P)]

    def pair_distances(self, q: Array, x: Array) -> tuple[Any, Array]:
        """coal's signed distance of every pair at the postures ``q`` (N, n) with the joints
        ``x`` (p,): the bodies' poses and the distances (N, P), queried exactly (no bound stands
        in for a far pair).

        Parameters
        ----------
        q : ndarray, shape (N, n)
            Postures along a motion.
        x : ndarray, shape (p,)
            The static joints.

        Returns
        -------
        (Poses, ndarray)
            The robot bodies' poses at the N postures and the distances (N, P), in the order
            of ``pairs``.
        """
        q = np.asarray(q, dtype=np.float64).reshape(-1, self.problem.n)
        poses = self.bound.evaluate(q, np.asarray(x, dtype=np.float64))
        return poses, self.queries.every(poses.R, poses.p)

    def closest(self, mo: Motion, k: int) -> tuple[float, float, Array, Array]:
        """Pair ``k``'s least distance over the samples: ``(d, t, w1, w2)``."""
        st = self._state(mo)
        best = (math.inf, 0.0, np.zeros(3), np.zeros(3))
        for n in range(st["N"]):
            d, w1, w2, _ = self._exact(st, n, k)
            if d < best[0]:
                best = (d, float(self.t[n]), w1, w2)
        return best
