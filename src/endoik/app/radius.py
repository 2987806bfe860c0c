"""``endoik radius``: radii of convergence, eq. (19) and tighter, conditional on lambda*.

The paper's two examples take its analytic constants; any other model (or a ball about c0)
sampled ones (:mod:`endoik.app.radii`); ``--target`` checks Theorem 4.1's conditions
(:func:`endoik.convergence.certify`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import click

from endoik.app.common import debug_option, fail, guard, no_clashes, write_json
from endoik.app.params import HORIZON, NUMBERS, param_pairs
from endoik.app.radii import radius_estimates, radius_problem
from endoik.io.config import BASIS_KINDS

__all__ = ["RadiusOptions", "radius_cmd"]


@dataclass(frozen=True)
class RadiusOptions:
    """The options of ``endoik radius`` (defaults as on the command line).

    Parameters
    ----------
    h, kappa : float
        Step size h of (17) and regularisation kappa of (13).
    eps, eta : float
        The regions of the paper's models.
    lengths : list of float or None
        Link lengths of planar-arm.
    params : dict or None
        Model parameters.
    basis, basis_size, T, steps, metric
        The control basis, its size, the horizon, the RK4 steps and the metric.
    c0 : list of float or None
        Centre of the ball.
    ball : float or None
        Radius of the ball.
    target : list of float or None
        The target whose conditions are checked.
    estimate : bool
        Paper's models: also the sampled constants.
    samples, seed : int
        Samples of the estimates and their seed.
    """

    h: float = 0.1
    kappa: float = 0.5
    eps: float = 1e-3
    eta: float = 1.0
    lengths: list[float] | None = None
    params: dict[str, str] | None = None
    basis: str | None = None
    basis_size: int | None = None
    T: float | None = None
    steps: int = 200
    metric: str = "coefficients"
    c0: list[float] | None = None
    ball: float | None = None
    target: list[float] | None = None
    estimate: bool = False
    samples: int = 200
    seed: int = 0

    def general(self, model: str) -> bool:
        """Whether ``model`` with these options takes sampled constants.

        Parameters
        ----------
        model : str
            The model spec.

        Returns
        -------
        bool
            False only for a paper's model with none of the general options.
        """
        from endoik import convergence as cv

        return bool(model not in cv.PAPER_MODELS or self.params or self.basis
                    or self.basis_size is not None or self.T is not None
                    or self.metric != "coefficients" or self.c0 is not None
                    or self.ball is not None or self.target is not None)


_RADIUS_EPILOG = """\b
Every radius is conditional: ||e0|| < r implies convergence only if
lambda_min(D(c_k)) >= lambda* at every iterate c_k (and (18) holds along every
step). A start inside the region where lambda* was derived does not ensure it;
--target checks it on the ball the iteration can reach from c0.
\b
Constants:
  planar-arm and chained-form (the paper's Section 5): the paper's analytic omega
  and lambda* over its regions (--eps, --eta); --estimate adds sampled ones.
  Any other MODEL (catalogue name, model.toml, file.py:factory), or --c0/--ball:
  sampled lambda* and omega over the ball ||c - c0|| <= --ball (estimates, seeded).
\b
Examples:
  endoik radius chained-form
  endoik radius chained-form --h 0.1 --kappa 0.5 --eps 1e-3 --eta 1
  endoik radius planar-arm --lengths 1 1 1 --eps 1e-3 --json radius.json
  endoik radius chained-form --estimate --samples 100 --seed 1
  endoik radius unicycle-2r --c0 0.1 0.1 0.1 0.1 0.1 0.1 0.3 0.3 --ball 0.2
  endoik radius robot.toml --target 1 1.5 --samples 50"""


@click.command("radius", epilog=_RADIUS_EPILOG)
@click.argument("model", metavar="MODEL")
@click.option("--h", type=float, default=0.1, show_default=True, help="Step size h of (17).")
@click.option("--kappa", type=float, default=0.5, show_default=True,
              help="Regularisation kappa of (13).")
@click.option("--eps", type=float, default=1e-3, show_default=True,
              help="Paper's models: |s3| >= eps (arm), l1^2 + l3^2 >= eps^2 (chained form).")
@click.option("--eta", type=float, default=1.0, show_default=True,
              help="Paper's chained form: l2^2 + l4^2 <= eta^2.")
@click.option("--lengths", type=NUMBERS, help="Link lengths of planar-arm [1 1 1].")
@click.option("--param", "params", multiple=True, callback=param_pairs, metavar="NAME=VALUE",
              help="Set a model parameter (repeatable).")
@click.option("--basis", type=click.Choice(list(BASIS_KINDS)),
              help="Control basis kind, as for `endoik solve` [the model's default].")
@click.option("--basis-size", type=click.IntRange(min=1),
              help="Basis functions per control, as for `endoik solve`.")
@click.option("-T", "--horizon", "T", type=HORIZON, help="Horizon T, e.g. 2*pi.")
@click.option("--steps", type=click.IntRange(min=1), default=200, show_default=True,
              help="RK4 time steps on [0, T].")
@click.option("--metric", type=click.Choice(["coefficients", "L2"]), default="coefficients",
              show_default=True, help="Inner product of the configurations.")
@click.option("--c0", type=NUMBERS, help="Centre of the ball (the start) [0.1 each].")
@click.option("--ball", type=float, help="Radius of the ball about c0 for the sampled "
              "constants [0.5].")
@click.option("--target", type=NUMBERS, help="Check Theorem 4.1's conditions for this target "
              "on the ball the iteration can reach from c0 (endoik.convergence.certify).")
@click.option("--estimate", is_flag=True,
              help="Paper's models: also estimate omega, delta and lambda* over the region.")
@click.option("--samples", type=click.IntRange(min=1), default=200, show_default=True,
              help="Samples of the numeric estimates.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the numeric estimates.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False),
              help="Also write the numbers as JSON.")
@debug_option
@click.pass_context
def radius_cmd(ctx: click.Context, model: str, json_path: str | None, **options: Any) -> None:
    """Radii of convergence, eq. (19) and tighter, conditional on lambda_min(D) >= lambda*.

    For the paper's two examples prints omega (18), lambda*, alpha (24), beta (25), the radius
    (19) and the tighter radii with the paper's analytic constants (metric M = I). For any
    model, sampled estimates of lambda* and omega over a ball about c0, labelled as estimates;
    with --target, whether the theorem's conditions hold on the ball the iteration can reach.
    Each radius holds only while lambda_min(D(c_k)) >= lambda* at every iterate.
    \f

    Parameters
    ----------
    ctx : click.Context
        The command's context.
    model : str
        The model spec.
    json_path : str or None
        Also write the numbers as JSON.
    **options
        The fields of :class:`RadiusOptions`.
    """
    o = RadiusOptions(**options)
    with guard(ctx):
        no_clashes({}, {"--json": json_path}, model=(model, None))
        if json_path is not None:
            from endoik._io import check_output

            check_output("json", json_path)
        out = _report(model, o) if o.general(model) else _paper_report(model, o)
        for line in _radius_lines(out):
            click.echo(line)
        if json_path is not None:
            write_json(json_path, out)


def _paper_report(model: str, o: RadiusOptions) -> dict[str, Any]:
    """The radii of a paper's model with its analytic constants."""
    from endoik import convergence as cv

    kw: dict[str, Any] = {"h": o.h, "kappa": o.kappa, "eps": o.eps, "eta": o.eta,
                          "estimate": o.estimate, "samples": o.samples, "seed": o.seed}
    if o.lengths is not None:
        if model != "planar-arm":
            fail("--lengths: only with planar-arm")
        kw["lengths"] = o.lengths
    return cv.radius_report(model, **kw)


def _report(model: str, o: RadiusOptions) -> dict[str, Any]:
    """The sampled radii of any model, or with ``--target`` its certificate."""
    from endoik import convergence as cv

    build = {"lengths": o.lengths, "params": o.params, "basis": o.basis,
             "basis_size": o.basis_size, "T": o.T}
    problem = radius_problem(model, build, o.steps, o.metric)
    if o.target is not None:
        cert = cv.certify(problem, o.target, o.c0, h=o.h, kappa=o.kappa, samples=o.samples,
                          seed=o.seed)
        out = {"model": model, **cert.to_dict()}
        out.pop("rounds")
        return out
    return radius_estimates(problem, model, o.c0, 0.5 if o.ball is None else o.ball,
                            h=o.h, kappa=o.kappa, samples=o.samples, seed=o.seed)


def _radius_lines(out: dict[str, Any]) -> list[str]:
    """``key value`` lines; a sampled estimate is printed with its sample count and seed."""
    lines = []
    for key, val in out.items():
        if isinstance(val, dict) and val.get("kind") == "estimate":
            lines.append(f"{key:22s} {_estimate_text(val)}")
        elif isinstance(val, dict):
            lines.append(f"{key}:")
            for k2, v2 in val.items():
                text = _estimate_text(v2) if isinstance(v2, dict) and "value" in v2 else \
                    _short_value(v2)
                lines.append(f"  {k2:20s} {text}")
        else:
            lines.append(f"{key:22s} {_short_value(val)}")
    return lines


def _estimate_text(est: dict[str, Any]) -> str:
    return (f"{est['value']:.6g} (estimate: sampled {est.get('sense', 'extremum')} of "
            f"{est.get('samples')} samples, {est.get('refined')} refined, seed {est.get('seed')})")


def _short_value(val: Any) -> str:
    if isinstance(val, float):
        return f"{val:.6g}"
    if isinstance(val, dict):
        return ", ".join(f"{k} = {_short_value(v)}" for k, v in val.items())
    if isinstance(val, list | tuple):
        return "[" + ", ".join(_short_value(v) for v in val) + "]"
    return str(val)
