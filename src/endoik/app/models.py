"""``endoik models``: the catalogue of built-in models, one model's equations, a URDF's joints."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click

from endoik.app.common import debug_option, fail, guard

__all__ = ["models_cmd"]


@click.command("models", epilog="""\b
Examples:
  endoik models
  endoik models --json
  endoik models unicycle-2r --toml > my-robot.toml""")
@click.argument("name", required=False)
@click.option("--json", "as_json", is_flag=True, help="Print the catalogue as JSON.")
@click.option("--toml", "as_toml", is_flag=True,
              help="Print the TOML model file of NAME (a starting point for your own model).")
@click.option("--urdf", type=click.Path(dir_okay=False),
              help="List a URDF's joints, their limits and the links a --tip may be.")
@click.option("--tip", metavar="LINK", help="With --urdf: the chain from --base-link to LINK.")
@click.option("--base-link", metavar="LINK", help="With --urdf: the link the arm starts at.")
@debug_option
@click.pass_context
def models_cmd(ctx: click.Context, name: str | None, as_json: bool, as_toml: bool,
               urdf: str | None, tip: str | None, base_link: str | None) -> None:
    """List the built-in models: name, n, m, p, r and a description.

    n is the platform posture dimension, m the number of controls, p the number of arm
    joints, r the task dimension. With NAME, show that model's symbols and equations. With
    --urdf, what a URDF offers `endoik solve --urdf`: its joints and limits, the links a tip
    may be and, with --tip, the chain.
    \f

    Parameters
    ----------
    ctx : click.Context
        The command's context.
    name : str or None
        A catalogue name: show that model.
    as_json, as_toml : bool
        Print JSON; print NAME's TOML model file.
    urdf, tip, base_link : str or None
        A URDF file to list, the tip link of a chain in it and the link the chain starts at.
    """
    if urdf is not None or tip is not None or base_link is not None:
        _models_urdf(ctx, name, as_toml, as_json, urdf, tip, base_link)
        return
    with guard(ctx):
        from endoik.models import CATALOGUE, get

        if as_toml and name is None:
            fail("--toml: needs a model NAME, e.g. endoik models unicycle-2r --toml")
        if name is not None:
            model = get(name)
            if as_toml:
                from endoik.io.config import model_to_toml

                click.echo(model_to_toml(model), nl=False)
                return
            info = _model_info(model, CATALOGUE[name].summary)
            if as_json:
                click.echo(json.dumps(info, indent=1))
                return
            for key in ("name", "kind", "description"):
                click.echo(f"{key:12s} {info[key]}")
            click.echo(f"{'dimensions':12s} n={info['n']} m={info['m']} p={info['p']} "
                       f"r={info['r']}")
            for key in ("q", "u", "x"):
                click.echo(f"{key:12s} {', '.join(info[key]) or '-'}")
            click.echo(f"{'params':12s} {info['params'] or '-'}")
            if info["G"]:
                click.echo(f"{'G':12s} {info['G']}")
            chain = info.get("chain")
            if chain is None:
                click.echo(f"{'k':12s} {info['k']}")
                return
            click.echo(f"{'k':12s} the {chain['task']} of {chain['tip']} ({model.r} outputs), "
                       "evaluated from the chain's numbers below (--json also has the "
                       "symbolic k)")
            click.echo(f"{'chain':12s} {chain['base']} -> {chain['tip']}, from "
                       f"{chain['source']}:")
            width = max(len(j["name"]) for j in chain["joints"])
            for j in chain["joints"]:
                click.echo(f"{'':12s} {j['name']:{width}s}  {j['kind']:10s} "
                           f"{_limits(j['limits']) if j['limits'] else 'continuous':22s} "
                           f"velocity {_number(j['velocity'])}")
            return
        rows = []
        for key, entry in CATALOGUE.items():
            info = _model_info(get(key), entry.summary)
            info["kind"] = entry.kind
            rows.append(info)
        if as_json:
            click.echo(json.dumps(rows, indent=1))
            return
        width = max(len(r["name"]) for r in rows)
        click.echo(f"{'name':{width}s}   n   m   p   r  description")
        for r in rows:
            click.echo(f"{r['name']:{width}s} {r['n']:3d} {r['m']:3d} {r['p']:3d} {r['r']:3d}  "
                       f"{r['description']}")


def _models_urdf(ctx: click.Context, name: str | None, as_toml: bool, as_json: bool,
                 urdf: str | None, tip: str | None, base_link: str | None) -> None:
    """``endoik models --urdf FILE [--tip LINK] [--base-link LINK] [--json]``."""
    if urdf is None:
        raise click.UsageError("--tip, --base-link: only with --urdf FILE")
    if name is not None or as_toml:
        raise click.UsageError("--urdf: not with a model NAME or --toml")
    with guard(ctx):
        from endoik.models.robotspec import urdf_summary

        info = urdf_summary(urdf, tip=tip, base_link=base_link)
        if as_json:
            click.echo(json.dumps(info, indent=1))
            return

        click.echo(f"{'robot':12s} {info['robot']} ({info['file']})")
        click.echo(f"{'root link':12s} {info['root']}")
        click.echo("joints:")
        width = max([len(j["name"]) for j in info["joints"]] + [4])
        click.echo(f"  {'name':{width}s}  {'type':10s} {'limits':22s} {'velocity':9s} "
                   "parent -> child")
        for j in info["joints"]:
            vel = _number(j["velocity"])
            mimic = f" (mimics {j['mimic']})" if j["mimic"] else ""
            click.echo(f"  {j['name']:{width}s}  {j['type']:10s} {_limits(j['limits']):22s} "
                       f"{vel:9s} {j['parent']} -> {j['child']}{mimic}")
        start = base_link or info["root"]
        click.echo(f"tips (links --tip may be, from {start}; moving joints above each):")
        click.echo("  " + ", ".join(f"{t['link']} ({t['joints']})" for t in info["tips"]))
        if "chain" in info:
            ch = info["chain"]
            click.echo(f"chain {ch['base']} -> {ch['tip']}: "
                       + ", ".join(f"{j['name']} ({j['kind']}, {_limits(j['limits'])})"
                                   for j in ch["joints"]))
            click.echo(f"{'solve':12s} endoik solve --urdf {urdf} --tip {ch['tip']}"
                       + (f" --base-link {base_link}" if base_link else "")
                       + " --target X Y Z ROLL PITCH YAW")


def _model_info(model: Any, summary: str) -> dict[str, Any]:
    from endoik.models import CATALOGUE

    name = next((k for k, e in CATALOGUE.items() if e.summary == summary), model.name)
    return {
        "name": name, "kind": CATALOGUE[name].kind if name in CATALOGUE else "model",
        "description": summary, "n": model.n, "m": model.m, "p": model.p, "r": model.r,
        "q": [str(s) for s in model.q], "u": [str(s) for s in model.u],
        "x": [str(s) for s in model.x],
        "params": {str(s): v for s, v in model.params.items()},
        "G": [[str(e) for e in model.G.row(i)] for i in range(model.n)],
        "k": [str(e) for e in model.k],
        **({} if (chain := _chain_info(model)) is None else {"chain": chain}),
    }


def _chain_info(model: Any) -> dict[str, Any] | None:
    """The serial chain a model's output is evaluated from (arms as data), or None for a
    model whose ``k`` is its SymPy expression."""
    from endoik.models.kinematics import ChainKinematics

    kin = getattr(model, "kinematics", None)
    if not isinstance(kin, ChainKinematics):
        return None
    chain = kin.chain
    return {
        "base": chain.base, "tip": chain.tip, "source": Path(chain.source).name,
        "task": kin.task.name, "mount": [[float(v) for v in row] for row in kin.mount],
        "joints": [{"name": j.name, "kind": j.kind, "axis": list(j.axis),
                    "limits": None if j.limits is None else list(j.limits),
                    "velocity": j.velocity} for j in chain.joints],
    }


def _limits(val: Any) -> str:
    return "-" if val is None else f"[{val[0]:g}, {val[1]:g}]"


def _number(val: float | None) -> str:
    return "-" if val is None else f"{val:g}"
