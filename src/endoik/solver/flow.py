"""The flow (16) ``dc/dtheta = -gamma J^SRI(c) (K(c) - y_d)`` integrated by SciPy.

:func:`solve_flow` integrates it to ``||e|| <= tol`` or its horizon and verifies the motion.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import InvalidInputError
from endoik.problem.problem import Problem
from endoik.solver.calls import check_problem, counting_compiles, load, start
from endoik.solver.messages import Facts, message
from endoik.solver.options import Options, options_of, robot_options
from endoik.solver.result import FlowSettings, SolveResult, norm
from endoik.solver.strategies import SRI
from endoik.solver.verify import discretisation_error
from endoik.status import Status

if TYPE_CHECKING:
    from typing_extensions import Unpack

    from endoik.solver.options import FlowKeywords

__all__ = ["solve_flow"]

Array = NDArray[np.float64]


class _NonFiniteFlowError(Exception):
    """The model produced NaN or infinity: the flow cannot go on."""


@counting_compiles
def solve_flow(problem: Problem, target: Any, c0: Any = None, *, options: Options | None = None,
               **settings: Unpack[FlowKeywords]) -> SolveResult:
    """Integrate the flow (16) ``dc/dtheta = -gamma J^SRI(c) (K(c) - y_d)`` with SciPy.

    Parameters
    ----------
    problem : Problem
        A problem without constraints.
    target : array_like, shape (r,)
        The target ``y_d``.
    c0 : array_like, shape (s,), optional
        The start, default :meth:`Problem.default_start`.
    options : Options, optional
        The settings (see :class:`endoik.Options`); the keywords override its own.
    **settings
        ``inverse`` (an SRI; ``kappa=`` is its shorthand, default 0.5), ``gamma`` (the gain
        gamma > 0 of (16)), ``tol`` (stop when ``||e|| <= tol``; ``converged`` also requires
        the motion's verification), ``theta_max`` (the flow horizon: status ``horizon`` when
        reached), ``rtol``, ``atol``, ``method`` (SciPy ``solve_ivp`` settings) and
        ``verify`` (verify the motion beyond the RK4 grid, with no refinement: a grid too
        coarse ends with status ``discretisation``).

    Returns
    -------
    SolveResult
        ``iterations`` counts the integrator's accepted steps, ``evaluations`` its
        right-hand-side evaluations, ``error_norms`` holds ``||e||`` at the accepted steps.

    Raises
    ------
    InvalidInputError
        A problem with constraints, an inverse other than SRI, or a setting of the wrong type
        or range (the exception names it).

    Examples
    --------
    >>> import endoik as ek
    >>> pr = ek.Problem(ek.models.chained_form(3), ek.Basis.fourier(1, T=1.0))
    >>> ek.solve_flow(pr, [1.0, 1.0, 1.0], kappa=0.5).status
    <Status.CONVERGED: 'converged'>
    """
    problem = check_problem(problem)
    if problem.constraints:
        raise InvalidInputError("problem", problem, "a problem without constraints (solve "
                                "it with endoik.solve; the flow does not keep constraints)")
    opts = options_of("endoik.solve_flow", options, settings)
    if problem.model.robot is not None:
        opts = robot_options(opts)
    inv = opts.settings.inverse
    if not isinstance(inv, SRI):
        raise InvalidInputError("inverse", opts.inverse, "SRI(kappa): the flow (16) uses the "
                                "singularity-robust inverse")
    st = FlowSettings(inverse=inv, gamma=float(opts.gamma), tol=opts.settings.tol,
                      theta_max=float(opts.theta_max), rtol=float(opts.rtol),
                      atol=float(opts.atol), method=opts.method, verify=opts.verify)
    yd = problem.target(target)
    c_start = start(problem, c0)
    compile_s = load(problem)
    flow = _Flow(problem, st, yd, c_start)
    t_run = time.perf_counter()
    status, c, theta_final, norms, steps_taken = flow.integrate()
    _ok, y, _J = problem.engine.forward(c, False)
    e = problem.task_error(y, yd)
    err = norm(e)
    delta = discretisation_error(problem, c, yd)
    if status == Status.CONVERGED and st.verify and not err + delta <= st.tol:
        status = Status.DISCRETISATION
    msg = message(Facts(status, err=err, tol=st.tol, it=steps_taken, delta=delta,
                        steps=problem.steps, inverse=inv, y=y, theta=theta_final, flow=True))
    return SolveResult(status=status, c=c, iterations=steps_taken, error_norms=norms, error=e,
                       target=yd, c0=c_start, settings=st,
                       time_s=time.perf_counter() - t_run, evaluations=flow.evals,
                       message=msg, problem=problem, discretisation_error=delta,
                       compile_s=compile_s, details={"theta_final": theta_final})


class _Flow:
    """The right-hand side of (16), its stopping event and its integration by SciPy."""

    def __init__(self, problem: Problem, st: FlowSettings, yd: Array, c_start: Array) -> None:
        self.problem, self.st, self.yd, self.c_start = problem, st, yd, c_start
        self.evals = 0
        self.last_c, self.last_theta = c_start.copy(), 0.0

    def rhs(self, _theta: float, c: Array) -> Array:
        """``-gamma J^SRI(c) e(c)``."""
        problem, inv = self.problem, self.st.inverse
        self.evals += 1
        if not np.all(np.isfinite(c)):
            raise _NonFiniteFlowError
        ok, y, J = problem.engine.forward(c, True)
        if ok and problem.task is not None:
            e, Ey = problem.task.error_and_jacobian(y, self.yd)
            J = Ey @ J
        else:
            e = y - self.yd
        d = problem.engine.direction(J, e, inv.code, inv.kappa, 0.0) if ok else None
        if d is None:
            raise _NonFiniteFlowError
        return -self.st.gamma * d

    def reached(self, theta: float, c: Array) -> float:
        """The event ``||e|| = tol / 2``: fired at half the tolerance so that the root
        finder's overshoot stays below ``tol``."""
        if not np.all(np.isfinite(c)):
            raise _NonFiniteFlowError
        ok, y, _J = self.problem.engine.forward(c, False)
        err_c = norm(self.problem.task_error(y, self.yd))
        if not ok or not math.isfinite(err_c):
            raise _NonFiniteFlowError
        if theta >= self.last_theta:
            self.last_c, self.last_theta = c.copy(), float(theta)
        return err_c - 0.5 * self.st.tol

    def integrate(self) -> tuple[Status, Array, float, Array, int]:
        """``(status, c, theta, ||e|| per accepted step, accepted steps)`` of the flow."""
        from scipy.integrate import solve_ivp

        st, problem, yd = self.st, self.problem, self.yd

        def event(theta: float, c: Array) -> float:
            return self.reached(theta, c)

        event.terminal = True  # type: ignore[attr-defined]
        try:
            sol = solve_ivp(self.rhs, (0.0, st.theta_max), self.c_start, method=st.method,
                            rtol=st.rtol, atol=st.atol, events=event)
        except _NonFiniteFlowError:
            sol = None
        if sol is None or not np.all(np.isfinite(sol.y)):
            c = np.asarray(self.last_c)
            norms = np.array([norm(problem.task_error(problem.kinematics(c), yd)), math.nan])
            return Status.NON_FINITE, c, float(self.last_theta), norms, 0
        norms = np.array([
            norm(problem.task_error(problem.engine.forward(sol.y[:, i].copy(), False)[1], yd))
            for i in range(sol.y.shape[1])])
        status = Status.CONVERGED if norms[-1] <= st.tol else Status.HORIZON
        if not np.isfinite(norms[-1]):
            status = Status.NON_FINITE
        return status, sol.y[:, -1].copy(), float(sol.t[-1]), norms, sol.y.shape[1] - 1
