"""``endoik learn``: iterative learning on a robot, one trial at a time or on the simulated plant.

A real trial is run by hand or by a node: ``learn start`` plans trial 0 and writes its motion;
after each trial, ``learn tell`` records the end effector measured at T, updates ``c`` by
eq. (11) with ``L = h J^SRI`` and writes the next trial's motion; ``learn status`` prints the
history. ``learn run`` plays the trials on the MuJoCo plant of :mod:`endoik.learning.mujoco`.
Exit status: 0 converged (the last trial measured within tol), 1 not converged, 2 invalid
input, as the rest of the command line.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import click

from endoik.app.common import EXIT_NOT_CONVERGED, EXIT_OK, debug_option, guard
from endoik.app.params import HORIZON, NUMBERS, param_pairs
from endoik.io.config import BASIS_KINDS

__all__ = ["PlantOptions", "learn_group"]


def _debug_option(f: Any) -> Any:
    return debug_option(f, "Show the traceback of any error.")


_EPILOG = """\b
The measurement: the end effector at T in the frame of the target (the world
frame the platform's start posture q0 is given in), from an external sensor
(motion capture, a laser tracker, a calibrated camera); never from wheel
odometry, which integrates the very commands whose error is to be learned.
--start gives the measured start posture q (n numbers: the platform's, then a
driven arm's joints), so the error is taken relative to where the robot really
started.
\b
Examples:
  endoik learn start unicycle-2r --target 1.5 1 -T 8 --out trials.json
  endoik learn tell trials.json --measured 1.507 0.991
  endoik learn tell trials.json --measured 1.5002 0.9998 --start 0.003 -0.002 0.004
  endoik learn status trials.json
  endoik learn run unicycle-2r --target 1.5 1 -T 8 --wheel-scale 1.03 1.02"""


def _problem_options(f: Any) -> Any:
    opts = [
        click.option("--target", type=NUMBERS, required=True, help="The target y_d."),
        click.option("--c0", type=NUMBERS, help="Trial 0's c [the model's converged plan]."),
        click.option("--q0", type=NUMBERS, help="Start posture of the platform [0 each]."),
        click.option("--param", "params", multiple=True, callback=param_pairs,
                     metavar="NAME=VALUE", help="A model parameter (repeatable)."),
        click.option("--basis", type=click.Choice(list(BASIS_KINDS)), help="Control basis."),
        click.option("--basis-size", type=click.IntRange(min=1), help="Functions per control."),
        click.option("-T", "--horizon", "T", type=HORIZON, metavar="HORIZON",
                     help="Horizon T (s)."),
        click.option("--steps", type=click.IntRange(min=1), help="RK4 steps [200]."),
        click.option("--kappa", type=float, default=0.1, show_default=True,
                     help="Regularisation kappa of the SRI operator (13)."),
        click.option("--h", type=float, default=1.0, show_default=True,
                     help="Learning gain h."),
        click.option("--tol", type=float, default=1e-3, show_default=True,
                     help="Converged when a trial is measured within tol."),
        click.option("--max-move", type=float, help="Largest ||dc||_M of one update."),
        click.option("--operator", type=click.Choice(["model", "broyden", "replan"]),
                     default="model", show_default=True, help="Learning operator."),
        click.option("--repeats", type=click.IntRange(min=1), default=1, show_default=True,
                     help="Plays of each trial."),
        click.option("--probe", type=click.IntRange(min=1),
                     help="Plays of trial 0 (the spread of identical trials) [repeats]."),
    ]
    for opt in reversed(opts):
        f = opt(f)
    return f


def _build(model: str, options: dict[str, Any]) -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """The problem, its build options and the learner's keywords from the options."""
    from endoik.io.config import build_problem

    build = {"model": model}
    for key in ("params", "basis", "basis_size", "T", "steps", "q0"):
        if options.get(key) is not None:
            build[key] = options[key]
    problem = build_problem(build)
    learner = {"kappa": options["kappa"], "h": options["h"], "tol": options["tol"],
               "max_move": options.get("max_move"), "operator": options["operator"],
               "repeats": options["repeats"], "probe": options.get("probe")}
    return problem, build, learner


def _fixed_horizon(problem: Any, build: dict[str, Any], target: Any, c0: Any
                   ) -> tuple[Any, dict[str, Any]]:
    """A robot's problem on a fixed horizon for learning: where ``-T`` is not given, the
    horizon of the model's plan timed to the robot's speed limits, rounded up to 0.01 s (the
    trials are learned on one horizon, and the history's build options hold it, so that
    ``learn tell`` rebuilds the same problem); the speed limits then bound the trials."""
    if problem.timing != "auto":
        return problem, build
    from endoik.errors import InvalidInputError
    from endoik.io.config import build_problem
    from endoik.solver.solver import solve

    if c0 is not None:
        raise InvalidInputError("T", None, "a horizon -T with --c0 for a robot (its horizon "
                                "is otherwise timed from the model's plan)")
    plan = solve(problem, target)
    if not plan.converged:
        raise InvalidInputError("T", None, "a horizon -T: the model's plan, timed to the "
                                f"robot's speed limits, did not converge ({plan.message})")
    build = {**build, "T": math.ceil(plan.problem.T * 100.0) / 100.0}
    return build_problem(build), build


def _motion_paths(out: Path, k: int) -> list[Path]:
    stem = out.name[:-5] if out.name.endswith(".json") else out.name
    return [out.with_name(f"{stem}.trial-{k}.csv"), out.with_name(f"{stem}.trial-{k}.ros.json")]


def _write_trial(learner: Any, out: Path, quiet: bool) -> None:
    if learner.status in ("refused", "diverged", "max_trials"):
        return
    trial = learner.ask()
    paths = _motion_paths(out, trial.index)
    for path in paths:
        trial.export(path)
    if not quiet:
        click.echo(f"trial {trial.index} (play {trial.play + 1} of {learner.plays_needed}): "
                   f"motion in {', '.join(map(str, paths))}")


def _resume(history: str) -> Any:
    """The learner of a history the command line wrote, its problem rebuilt from the saved
    build options."""
    from endoik.io.config import build_problem
    from endoik.learning import Learner

    return Learner.load(history, build_problem(Learner.saved_options(history)))


def _record(learner: Any, path: str, quiet: bool) -> None:
    """Save the history at ``path``, say where the learning stands, and write the motion of
    the trial to play next beside it."""
    learner.save(path)
    if not quiet:
        click.echo(learner.message)
    _write_trial(learner, Path(path), quiet)


def _exit(learner: Any) -> None:
    sys.exit(EXIT_OK if learner.status == "converged" else EXIT_NOT_CONVERGED)


@click.group("learn", epilog=_EPILOG)
def learn_group() -> None:
    """Iterative learning on the robot: trials played, the end effector measured, c learned.

    The update is the paper's eq. (11) with the learning operator (13):
    c <- c - h J^SRI(c) e, with e measured on the robot and J from the model.
    """


@learn_group.command("start")
@click.argument("model")
@_problem_options
@click.option("--out", "out", type=click.Path(dir_okay=False), required=True,
              help="The learning history (JSON); the motions are written beside it.")
@click.option("--quiet", "-q", is_flag=True, help="Print nothing.")
@_debug_option
@click.pass_context
def start_cmd(ctx: click.Context, model: str, out: str, quiet: bool, **options: Any) -> None:
    """Plan trial 0 and write its motion (CSV and ROS-style JSON) beside the history.
    \f

    Parameters
    ----------
    ctx : click.Context
        The command's context.
    model : str
        The model spec.
    out : str
        The learning history (JSON).
    quiet : bool
        Print nothing.
    **options
        The problem and learner options.
    """
    with guard(ctx):
        from endoik._io import check_output
        from endoik.io.config import parse_target
        from endoik.learning import Learner

        check_output("out", out)
        problem, build, kw = _build(model, options)
        target = parse_target(problem, options["target"])
        c0 = None if options.get("c0") is None else options["c0"]
        problem, build = _fixed_horizon(problem, build, target, c0)
        learner = Learner(problem, target, c0, options=build, **kw)
        _record(learner, out, quiet)
    _exit(learner)


@learn_group.command("tell")
@click.argument("history", metavar="TRIALS.json", type=click.Path(dir_okay=False, exists=True))
@click.option("--measured", type=NUMBERS, required=True,
              help="The end effector measured at T (the target's format).")
@click.option("--start", type=NUMBERS, help="The measured start posture q (n numbers: the "
              "platform's, then a driven arm's joints).")
@click.option("--quiet", "-q", is_flag=True, help="Print nothing.")
@_debug_option
@click.pass_context
def tell_cmd(ctx: click.Context, history: str, measured: list[float],
             start: list[float] | None, quiet: bool) -> None:
    """Record the pending trial's measurement and write the next trial's motion.
    \f

    Parameters
    ----------
    ctx : click.Context
        The command's context.
    history : str
        The learning history (JSON).
    measured : list of float
        The end effector measured at T.
    start : list of float or None
        The platform's measured start posture.
    quiet : bool
        Print nothing.
    """
    with guard(ctx):
        from endoik.io.config import parse_target

        learner = _resume(history)
        value = parse_target(learner.problem, measured, "measured")
        learner.tell(value, start)
        _record(learner, history, quiet)
    _exit(learner)


@learn_group.command("status")
@click.argument("history", metavar="TRIALS.json", type=click.Path(dir_okay=False, exists=True))
@_debug_option
@click.pass_context
def status_cmd(ctx: click.Context, history: str) -> None:
    """Print the history: the measured and the model's error per trial, and the status.
    \f

    Parameters
    ----------
    ctx : click.Context
        The command's context.
    history : str
        The learning history (JSON).
    """
    with guard(ctx):
        learner = _resume(history)
        _print_history(learner)
    _exit(learner)


def _print_history(learner: Any) -> None:
    click.echo(f"{learner.problem.model.name}: operator {learner.operator.name}, "
               f"{learner.inverse.describe()}, h = {learner.h:g}, tol = {learner.tol:g}")
    click.echo(f"{'trial':>5} {'plays':>5} {'measured ||e||':>15} {'model ||e||':>12} "
               f"{'||dc||_M':>10}  operator")
    for r in learner.history:
        move = "-" if r["move"] is None else f"{r['move']:.3g}"
        click.echo(f"{r['index']:>5} {len(r['plays']):>5} {r['error']:>15.4g} "
                   f"{r['model_error']:>12.3g} {move:>10}  {r['operator'] or '-'}")
    if learner.spread is not None:
        click.echo(f"measurement spread {learner.spread:.3g}")
    click.echo(f"status: {learner.message}")


@learn_group.command("run")
@click.argument("model")
@_problem_options
@click.option("--plant", type=click.Choice(["mujoco"]), default="mujoco", show_default=True,
              help="The simulated plant.")
@click.option("--trials", type=click.IntRange(min=1), default=10, show_default=True,
              help="Most trials.")
@click.option("--wheel-scale", type=NUMBERS, help="True wheel radii / nominal: left right.")
@click.option("--track-scale", type=float, default=1.0, show_default=True,
              help="True track / nominal.")
@click.option("--joint-offsets", type=NUMBERS,
              help="Offsets of the arm joints, one per joint (rad; m for a prismatic one).")
@click.option("--friction", type=float, default=1.0, show_default=True,
              help="Sliding friction.")
@click.option("--ki", type=float, default=40.0, show_default=True,
              help="Integral gain of the wheel-speed loop (0: none).")
@click.option("--noise", type=float, default=0.0, show_default=True, help="Sensor noise (m).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the plant.")
@click.option("--out", "out", type=click.Path(dir_okay=False), help="Save the history (JSON).")
@_debug_option
@click.pass_context
def run_cmd(ctx: click.Context, model: str, out: str | None, **options: Any) -> None:
    """Learn on the simulated plant (MuJoCo; pip install 'endoik[sim]').
    \f

    Parameters
    ----------
    ctx : click.Context
        The command's context.
    model : str
        The model spec.
    out : str or None
        Save the history (JSON).
    **options
        The problem and learner options, and the fields of :class:`PlantOptions`.
    """
    plant = PlantOptions.take(options)
    with guard(ctx):
        from endoik._io import check_output
        from endoik.io.config import parse_target
        from endoik.learning import Learner
        from endoik.learning.learner import run

        if out is not None:
            check_output("out", out)
        problem, build, kw = _build(model, options)
        target = parse_target(problem, options["target"])
        problem, build = _fixed_horizon(problem, build, target, options.get("c0"))
        sim = plant.build(problem)
        learner = Learner(problem, target, options.get("c0"), options=build,
                          max_trials=plant.trials, **kw)
        run(learner, sim)
        if out is not None:
            learner.save(out)
        _print_history(learner)
    _exit(learner)


@dataclass(frozen=True)
class PlantOptions:
    """The simulated plant of ``endoik learn run`` and its errors from the model.

    Parameters
    ----------
    plant : str
        The plant (``mujoco``).
    trials : int
        Most trials.
    wheel_scale : sequence of float or None
        True wheel radii / nominal, left and right [1, 1].
    track_scale : float
        True track / nominal.
    joint_offsets : sequence of float or None
        Offsets of the arm joints.
    friction, ki, noise : float
        Sliding friction, integral gain of the wheel-speed loop, sensor noise (m).
    seed : int
        Seed of the plant.
    """

    plant: str = "mujoco"
    trials: int = 10
    wheel_scale: Any = None
    track_scale: float = 1.0
    joint_offsets: Any = None
    friction: float = 1.0
    ki: float = 40.0
    noise: float = 0.0
    seed: int = 0

    @classmethod
    def take(cls, options: dict[str, Any]) -> PlantOptions:
        """The plant's options, taken out of a command's ``options``.

        Parameters
        ----------
        options : dict
            The command's options; the plant's fields are removed from it.

        Returns
        -------
        PlantOptions
            The plant's options.
        """
        return cls(**{f.name: options.pop(f.name) for f in fields(cls)})

    def build(self, problem: Any) -> Any:
        """The plant of ``problem`` (:class:`endoik.learning.mujoco.MujocoPlant`).

        Parameters
        ----------
        problem : endoik.Problem
            The problem whose model the plant simulates.

        Returns
        -------
        MujocoPlant
            The plant.
        """
        from endoik.learning.mujoco import MujocoPlant

        return MujocoPlant(problem, wheel_scale=self.wheel_scale or (1.0, 1.0),
                           track_scale=self.track_scale, joint_offsets=self.joint_offsets,
                           friction=self.friction, ki=self.ki, noise=self.noise,
                           seed=self.seed)
