"""``endoik solve``: the inverse kinematics K(c) = y_d of one model, a summary and the outputs.

Options come from the command line and a problem file (``--problem``; the command line wins);
every output path is checked before any work, and the outputs are written atomically
(:class:`endoik.app.outputs.OutputRequest`).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from endoik.app.common import EXIT_NOT_CONVERGED, EXIT_OK, debug_option, guard, no_clashes
from endoik.app.outputs import OutputRequest
from endoik.app.params import HORIZON, NUMBERS, param_pairs
from endoik.app.rerun import number_list
from endoik.app.robot import robot_options, robot_spec
from endoik.app.summary import print_summary, spec_text
from endoik.io.config import BASIS_KINDS
from endoik.io.solverkeys import INVERSES, STEPS

__all__ = ["solve_cmd"]


_SOLVE_EPILOG = """\b
Model:
  MODEL is a built-in model in kebab case (see `endoik models`), a TOML model
  file (robot.toml), or a Python factory returning an endoik.Model
  (path/to/file.py:factory; this imports, hence runs, that file). It may
  instead come from --problem.
\b
Defaults:
  basis   chained-form: the paper's {1, sin t} on T = 2*pi (--basis paper);
          robots (tiago, ur5-car, --urdf, --dh): rest with 4 functions,
          sin(k pi t/T), controls zero at 0 and T, the motion timed to the
          robot's speed limits (without -T), the robot's joint limits on, the
          arm driven from its home (mid-range);
          other platforms: fourier with 3 functions, {1, sin wt, cos wt},
          w = 2*pi/T, on T = 1; a stationary arm (planar-arm) takes no basis,
          horizon, q0, steps or metric.
          --basis-size is the number of basis functions per control, b: odd
          (2K+1) for fourier, degree+1 for legendre, the pieces of
          piecewise (default 4), 2 for paper, the sines of rest and
          rest-smooth (1 - cos 2 pi k t/T, rates zero at 0 and T too).
  c0      every coefficient and joint 0.1 (the paper's lambda0), s numbers.
  q0      the origin; steps 200; metric coefficients (M = I, the paper's);
          kappa 0.5 (a robot: 1e-3); tol 1e-6; max-iter 10000; inverse sri;
          step adaptive
          (h alone, e.g. --h 0.1, is the paper's fixed step).
\b
Problem file (--problem problem.toml): any option as a top-level key, with
  dashes or underscores (max_iter = 500); options on the command line win.
  model = "chained-form"
  target = [2, 3, 4]
  kappa = 0.5
\b
Pose targets (a pose task: tiago, ur5-car, from_urdf(..., task="pose")):
  --target takes 16 numbers, a 4x4 homogeneous pose row-major, or 6 numbers
  x y z roll pitch yaw (metres, radians; URDF's fixed-axis rpy, R = Rz(yaw)
  Ry(pitch) Rx(roll)); a problem file takes target = [[...], ...] (4 rows)
  or target = { xyz = [1.2, 0.6, 0.8], rpy = [0, 0, 0] }. A matrix that is
  not a rigid transform is refused (exit 2). --json adds "pose" (the pose
  at T) and "target_pose", both 4x4.
\b
Output: --json, --plot and --animate are checked before the solve and written
  atomically; on an error none of them is left behind. The JSON is strict:
  NaN and infinity are written as null.
\b
Examples:
  endoik solve chained-form --target 2 3 4
  endoik solve chained-form --target 2 3 4 --json out.json --plot figs
  endoik solve planar-arm --lengths 1 1 1 --target 1.5 1 --animate arm.gif
  endoik solve unicycle-2r --target 1 1.5 --basis legendre --basis-size 3 -T 2
  endoik solve robot.toml --target 1 1.5
  endoik solve my_robot.py:build --target 1 1.5 --param l1=0.8
  endoik solve tiago --target 1.2 0.6 0.8 0 0 0 --json pose.json
  endoik solve --urdf panda.urdf --tip panda_hand_tcp --target 0.5 0.2 0.5 3.14159 0 0
  endoik solve --dh arm.toml --platform none --task position --target 0.8 0.2 0.3
  endoik solve tiago --target 1.2 0.6 0.8 0 0 0 --export plan.bag --export-rate 50
  endoik solve --problem problem.toml --kappa 0.2
  endoik solve --problem pose.json   (the rerun block of a saved result)"""



@click.command("solve", epilog=_SOLVE_EPILOG)
@click.argument("model", required=False)
@robot_options
@click.option("--problem", "problem_file", type=click.Path(dir_okay=False),
              help="A problem file (TOML) with any of these options, or a result saved with "
              "--json (its rerun block); the command line wins.")
@click.option("--target", type=NUMBERS,
              help="Task-space target y_d: r numbers, e.g. 2 3 4. A pose task (tiago, "
              "ur5-car) takes 16 numbers (a 4x4 pose, row-major) or 6: x y z roll pitch yaw "
              "(URDF's fixed-axis rpy, radians).")
@click.option("--c0", type=NUMBERS, help="Start c0 = (lambda, x): s numbers [0.1 each].")
@click.option("--q0", type=NUMBERS, help="Initial platform posture: n numbers [0 each].")
@click.option("--lengths", type=NUMBERS, help="Link lengths of planar-arm [1 1 1].")
@click.option("--param", "params", multiple=True, callback=param_pairs, metavar="NAME=VALUE",
              help="Set a model parameter (repeatable), e.g. --param l1=0.8.")
@click.option("--basis", type=click.Choice(list(BASIS_KINDS)),
              help="Control basis kind [see Defaults].")
@click.option("--basis-size", type=click.IntRange(min=1),
              help="Basis functions per control, b [see Defaults].")
@click.option("-T", "--horizon", "T", type=HORIZON, help="Horizon T, e.g. 2*pi [see Defaults].")
@click.option("--steps", type=click.IntRange(min=1), help="RK4 time steps on [0, T] [200].")
@click.option("--metric", type=click.Choice(["coefficients", "L2"]),
              help="Inner product of c: M = I, or the L2 form (3) [coefficients].")
@click.option("--kappa", type=float,
              help="Regularisation kappa of the SRI inverse (13) [0.5; a robot: 1e-3].")
@click.option("--h", type=float, help="Step size h of iteration (17) [0.1]; alone, the "
              "paper's fixed step.")
@click.option("--tol", type=float, help="Stop when ||e|| <= tol [1e-6].")
@click.option("--max-iter", type=int, help="Iteration limit [10000].")
@click.option("--restarts", type=click.IntRange(min=0, max=10_000),
              help="Where the start does not converge, up to this many more starts within "
              "the joint limits (deterministic); the best is returned [0].")
@click.option("--inverse", type=click.Choice(list(INVERSES)),
              help="Jacobian inverse [sri].")
@click.option("--step", type=click.Choice(list(STEPS)),
              help="Fixed step h (the paper's), or adaptive [adaptive; fixed when only "
              "--h is given].")
@click.option("--constraint", "constraints", multiple=True, metavar="TEXT",
              help="A constraint along the motion (repeatable), e.g. 'control-bounds "
              "lower=-1 upper=1', 'joint-limits lower=-1,-1 upper=1,1', 'state-bounds "
              "state=phi lower=-0.5 upper=0.5', 'obstacle center=1,0 radius=0.3 on=platform'.")
@click.option("--objective", type=click.Choice(["min-norm", "none"]),
              help="Among the solutions, the one of least ||c - c_ref||_M [none].")
@click.option("--scene", "scene_path", type=click.Path(dir_okay=False),
              help="Plan around the bodies of this scene file (TOML, docs/constraints.md): "
              "the robot's collision geometry keeps --margin from them and from itself.")
@click.option("--margin", type=float, help="Least distance kept by --scene, in m [0.02].")
@click.option("--json", "json_path", type=click.Path(dir_okay=False),
              help="Write the result (settings, c, controls, trajectory, errors) as JSON.")
@click.option("--plot", "plot_dir", type=click.Path(file_okay=False),
              help="Write the figures (PNG) into this folder.")
@click.option("--animate", "gif_path", type=click.Path(dir_okay=False),
              help="Write an animation of the motion over [0, T] (GIF).")
@click.option("--frames", type=click.IntRange(min=2, max=1000), default=40, show_default=True,
              help="Frames of the animation.")
@click.option("--export", "export_paths", multiple=True, type=click.Path(),
              help="Write the motion for a robot (repeatable): traj.csv or traj.parquet (a "
              "table with named columns and units), plan.bag (a ROS 2 bag: Twist on cmd_vel, "
              "Odometry, a JointTrajectory, JointStates), traj.ros.json (the bag's messages "
              "as JSON).")
@click.option("--export-rate", "export_rate", type=float, metavar="HZ",
              help="Sample the exports at HZ, the motion integrated again [the RK4 grid].")
@click.option("--html", "html_path", type=click.Path(dir_okay=False),
              help="Write an interactive view of the motion: one HTML page that opens offline.")
@click.option("--quiet", "-q", is_flag=True,
              help="Print nothing on success (only why, when it did not converge).")
@debug_option
@click.pass_context
def solve_cmd(ctx: click.Context, model: str | None, problem_file: str | None,
              **options: Any) -> None:
    """Solve the inverse kinematics K(c) = y_d and print a summary.

    Runs the singularity-robust Jacobian inverse kinematics algorithm, iteration (17):
    c <- c - h J^SRI(c) (K(c) - y_d). Exit status 0 when it converged, 1 when it did not
    (the summary says why), 2 on invalid input.
    \f

    Parameters
    ----------
    ctx : click.Context
        The command's context.
    model : str or None
        The MODEL argument.
    problem_file : str or None
        ``--problem``: a problem file or a saved result's rerun block.
    **options
        The other options, by their click names.
    """
    sources: dict[str, str] = {}
    with guard(ctx, sources):
        request = OutputRequest(
            json_path=options.pop("json_path"), plot_dir=options.pop("plot_dir"),
            gif_path=options.pop("gif_path"), frames=options.pop("frames"),
            export_paths=tuple(options.pop("export_paths")),
            html_path=options.pop("html_path"), export_rate=options.pop("export_rate"),
            quiet=options.pop("quiet"))
        opts, base = _merged(model, problem_file, options, sources)
        scene_path = _scene(opts, sources)
        # every output path is checked before any work, against the inputs and each other
        no_clashes({"--problem": problem_file, "--scene": scene_path}, request.paths(),
                   ["--plot"], model=(opts.get("model"), base if sources.get("model")
                                      != "option" else None))
        request.check()
        result, _problem, spec = _solve(opts, sources, base, request.quiet)
        if not request.quiet:
            print_summary(result, spec)
        elif not result.converged:
            click.echo(result.message, err=True)
        request.write(result, opts)
    sys.exit(EXIT_OK if result.converged else EXIT_NOT_CONVERGED)


def _merged(model: str | None, problem_file: str | None, options: dict[str, Any],
            sources: dict[str, str]) -> tuple[dict[str, Any], Path | None]:
    """The options of the problem file with those of the command line over them, and the
    folder the file's paths are relative to; ``sources`` says where each came from."""
    opts: dict[str, Any] = {}
    base: Path | None = None
    if problem_file is not None:
        from endoik.io.config import load_problem_file

        for key, val in load_problem_file(problem_file).items():
            opts[key] = val
            sources[key] = f"in {problem_file}"
        base = Path(problem_file).parent
    robot = robot_spec(options, model)
    cli_values: dict[str, Any] = dict(options, model=model if robot is None else robot)
    cli_values["constraints"] = list(cli_values["constraints"]) or None
    for key, val in cli_values.items():
        if val is not None:
            opts[key] = val
            sources[key] = "option"
    return opts, base


def _scene(opts: dict[str, Any], sources: dict[str, str]) -> str | None:
    """``--scene`` and ``--margin`` taken out of ``opts``, the scene's collision avoidance
    added to its constraints; the scene file's path (an input), or None."""
    scene_path, margin = opts.pop("scene_path", None), opts.pop("margin", None)
    sources.pop("scene_path", None), sources.pop("margin", None)
    if scene_path is not None or margin is not None:  # collision avoidance (--scene)
        from endoik.errors import InvalidInputError
        from endoik.geometry import Collision

        if scene_path is None:
            raise InvalidInputError("margin", margin, "--scene FILE with it")
        collision = Collision(scene_path, margin=0.02 if margin is None else margin)
        opts["constraints"] = [*(opts.get("constraints") or []), collision]
        sources["constraints"] = "option"
    return scene_path


def _missing_target(problem: Any) -> click.UsageError:
    """The error of a solve without a target, with an example of the problem's target."""
    from endoik.io.config import POSE_FORMS

    task = problem.task
    if task is not None and task.is_pose:
        return click.UsageError(f"--target: missing; give the pose of "
                                f"{problem.model.name}'s end effector: {POSE_FORMS}; "
                                "e.g. --target 1.2 0.6 0.8 0 0 0")
    return click.UsageError(f"--target: missing; give {problem.dim} numbers (the "
                            f"task-space point of {problem.model.name}), e.g. --target "
                            + " ".join(["1"] * problem.dim))


def _solve(opts: dict[str, Any], sources: dict[str, str], base: Path | None,
           quiet: bool) -> tuple[Any, Any, str]:
    """Build (or recall) the problem, compile its kernels and solve; the result, the problem
    and the model spec's text."""
    from endoik import _validate as v
    from endoik._io import Progress
    from endoik.io import warm
    from endoik.io.config import BUILD_KEYS, build_problem, check_solver, parse_target
    from endoik.solver.objectives import objective_from_dict
    from endoik.solver.solver import solve

    spec = opts.get("model")
    if spec is None:
        raise click.UsageError("MODEL: missing; give a built-in name (see `endoik models`), "
                               "file.toml or file.py:factory, or 'model' in --problem")
    solver = {k: opts[k] for k in ("kappa", "h", "tol", "max_iter", "inverse", "step",
                                   "restarts") if opts.get(k) is not None}
    check_solver(solver)  # before the model is built and compiled
    with Progress(3, enabled=None if not quiet else False) as progress:
        progress.stage("building the model")
        build_opts = {k: opts[k] for k in BUILD_KEYS if opts.get(k) is not None}
        model_base = base if sources.get("model", "option") != "option" else None

        def build() -> Any:
            return build_problem(build_opts, base=model_base)

        # a problem solved before is rebuilt from the cache, without SymPy
        problem = warm.recall(build_opts, build, model_base)
        recalled = problem is not None
        if problem is None:
            problem = build()
        if opts.get("target") is None:
            raise _missing_target(problem)
        target = parse_target(problem, opts["target"])
        c0_in = number_list("c0", opts.get("c0"))
        c0 = None if c0_in is None else v.vector("c0", c0_in, problem.s)
        progress.stage("compiling kernels (cached after the first run; a new model takes "
                       "up to a minute)")
        _ = problem.kernels
        if not recalled:
            warm.remember(build_opts, problem, model_base)
        progress.stage("solving")
        objective = objective_from_dict(opts.get("objective"))
        result = solve(problem, target, c0, objective=objective, **solver)
    return result, problem, spec_text(spec)
