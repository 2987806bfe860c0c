"""A hostile-input campaign over endoik's edges: command-line numbers, problem files, sweep
files and folders, output paths, result files for ``endoik view``, URDF trees, expression and
number texts, the Python API and files of the kernel cache.

Run from the repository root (about two minutes on a loaded two-core machine, with a warm
kernel cache)::

    PYTHONPATH=src python tools/hostile.py --out hostile.json

Every case runs in this process, in a temporary folder of its own (the command line through
click's runner, as ``tests/cli/test_cli.py`` does). A case fails when it shows one of: a foreign
traceback (an exception that is not endoik's, or a traceback on stderr without ``--debug``),
exit status 3, an exit status the case's kind contradicts (docs/errors.md: 2 for invalid
input; 0 or 1 for a valid request), data loss (an input file changed or gone), a half-written
output (a file or folder left behind by a refused command) or a hang (no answer in 60 s). It
prints the counts by surface and outcome, writes every case with its outcome to ``--out``
and exits 1 when any case fails.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
HANG_S = 60

BIG = "1" + "0" * 400
# number texts that are invalid wherever a number is expected (docs/errors.md: ASCII digits,
# no underscores, no hexadecimal, finite, not subnormal)
BAD_NUMBERS = [
    "٠.١", "２", "１.５", "1_0", "1_000.5", "0x10", "0X1F", "0b1", "0o7", "1e400", "-1e400", BIG,
    "-" + BIG, "9" * 5000, "1e-400", "4.9e-324", "-1e-310", "nan", "NaN", "inf", "-inf",
    "Infinity", "1j", "2+3j", "1 # c", "1\\", "", " ", "١", "ⅷ", "¹", "𝟏", "1e",
    "e1", ".", "..1", "1..2", "0x", "exp(exp(exp(100)))", "10**10**10", "1/0", "sqrt(-1)",
    "log(0)", "__import__('os')", "1\x00", "1\n2", "abc", "pi pi", "(1", "1)", "[1]", "{}",
    "True", "None", "'1'", "1;2", "lambda: 1", "q1",
]
SOLVE = ["solve", "chained-form", "--target", "2", "3", "4", "--max-iter", "50", "-q"]


@dataclass
class Case:
    surface: str
    name: str
    run: Callable[[Path], Any]  # returns an exit status (command line) or None (API)
    expect: frozenset[int] = frozenset({2})
    inputs: tuple[str, ...] = ()  # files of the case folder that must not change
    outcome: str = ""
    detail: str = ""
    seconds: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)


class HangError(Exception):
    pass


@contextlib.contextmanager
def alarm(seconds: int) -> Iterator[None]:
    def fire(*_: Any) -> None:
        raise HangError(f"no answer in {seconds} s")

    old = signal.signal(signal.SIGALRM, fire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


# --- running a case --------------------------------------------------------------------------
def invoke(*args: str, env: dict[str, str] | None = None
           ) -> tuple[int, str, BaseException | None]:
    code, err, exc, _ = invoke_out(*args, env=env)
    return code, err, exc


def invoke_out(*args: str, env: dict[str, str] | None = None
               ) -> tuple[int, str, BaseException | None, str]:
    from click.testing import CliRunner

    from endoik.app.cli import _gather, cli

    res = CliRunner().invoke(cli, _gather(list(args)), prog_name="endoik", env=env)
    exc = res.exception if not isinstance(res.exception, SystemExit) else None
    return res.exit_code, res.stderr, exc, res.stdout


def cli_case(surface: str, name: str, args: list[str], *, expect: set[int] | None = None,
             setup: Callable[[Path], None] | None = None, inputs: tuple[str, ...] = (),
             env: dict[str, str] | None = None) -> Case:
    def run(d: Path) -> Any:
        if setup is not None:
            setup(d)
        code, err, exc = invoke(*args, env=env)
        if exc is not None:
            raise exc
        if "Traceback" in err:
            raise RuntimeError(f"a traceback on stderr: {err.strip().splitlines()[-1]}")
        return code, (err.strip().splitlines() or [""])[-1]

    return Case(surface, name, run, frozenset(expect or {2}), inputs)


def snapshot(d: Path) -> dict[str, bytes | None]:
    out: dict[str, bytes | None] = {}
    for p in sorted(d.rglob("*")):
        rel = str(p.relative_to(d))
        if p.is_symlink() or not p.is_file():
            out[rel] = None
        else:
            out[rel] = p.read_bytes()
    return out


def execute(case: Case, base: Path) -> None:
    from endoik.errors import EndoikError

    d = Path(tempfile.mkdtemp(prefix="case-", dir=base))
    cwd = os.getcwd()
    os.chdir(d)
    t0 = time.perf_counter()
    try:
        before = snapshot(d)

        def mark() -> None:  # after a case's own setup: what the command must leave alone
            nonlocal before
            before = snapshot(d)

        case.extra["mark"] = mark
        with alarm(HANG_S):  # the value main() set
            got = case.run(d)
        code, last = got if isinstance(got, tuple) else (None, "")
        case.detail = last
        if code is not None and code == 3:
            case.outcome = "exit 3"
        elif code is not None and code not in case.expect:
            case.outcome = "exit contradicts"
            case.detail = f"exit {code}, expected {sorted(case.expect)}: {last}"
        else:
            case.outcome = "refused" if code == 2 else "handled"
        after = snapshot(d)
        for name in case.inputs:
            if name in before and before[name] != after.get(name, b"!"):
                case.outcome, case.detail = "data loss", f"{name} changed or gone"
        if code == 2:
            new = sorted(set(after) - set(before))
            if new:
                case.outcome, case.detail = "half-written", f"left {new[:3]}"
    except HangError as exc:
        case.outcome, case.detail = "hang", str(exc)
    except EndoikError as exc:  # an API case refused with endoik's own error
        case.outcome, case.detail = "refused", f"{type(exc).__name__}: {str(exc)[:160]}"
    except Exception as exc:
        case.outcome = "foreign traceback"
        case.detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()[:300]
    finally:
        case.seconds = time.perf_counter() - t0
        case.extra.pop("mark", None)
        os.chdir(cwd)


# --- the surfaces ----------------------------------------------------------------------------
def marked(case: Case, setup: Callable[[Path], None]) -> Case:
    """``case`` whose ``setup`` runs first and whose folder is snapshotted after it."""
    inner = case.run

    def run(d: Path) -> Any:
        setup(d)
        case.extra["mark"]()
        return inner(d)

    case.run = run
    return case


def numbers_cli() -> list[Case]:
    """Every hostile number text in every numeric option of solve and radius."""
    cases = []
    options = ["--kappa", "--h", "--tol", "--horizon", "--steps", "--max-iter", "--basis-size",
               "--frames"]
    for opt in options:
        for i, text in enumerate(BAD_NUMBERS):
            cases.append(cli_case("numbers on the command line", f"{opt} #{i}",
                                  [*SOLVE, f"{opt}={text}"]))
    for opt in ("--target", "--c0", "--q0"):
        for i, text in enumerate(BAD_NUMBERS):
            if "," in text or not text.strip():
                continue
            value = ",".join(["1"] * 3 + [text]) if opt != "--target" else f"1,1,{text}"
            args = ["solve", "unicycle", "--target", "1", "1", "1", "-q", f"{opt}={value}"] \
                if opt != "--target" else [*SOLVE[:2], f"--target={value}", "-q"]
            cases.append(cli_case("numbers on the command line", f"{opt} #{i}", args))
    for i, text in enumerate(BAD_NUMBERS):
        if not text.strip() or "=" in text:
            continue
        cases.append(cli_case("numbers on the command line", f"--param #{i}",
                              ["solve", "unicycle-2r", "--target", "1", "1", "-q",
                               "--param", f"l1={text}"]))
    for opt in ("--eps", "--eta", "--h", "--kappa", "--samples", "--seed", "--ball"):
        for i, text in enumerate(BAD_NUMBERS[:30]):
            cases.append(cli_case("numbers on the command line", f"radius {opt} #{i}",
                                  ["radius", "chained-form", f"{opt}={text}"]))
    for opt, val in (("--eps", "1e300"), ("--eta", "1e308"), ("--ball", "1e308"),
                     ("--samples", "1000000000"), ("--seed", "-1"), ("--samples", "0")):
        cases.append(cli_case("numbers on the command line", f"radius {opt}={val}",
                              ["radius", "chained-form", "--estimate", f"{opt}={val}"]))
    return cases


PROBLEM = 'model = "chained-form"\ntarget = [2, 3, 4]\nmax_iter = 50\n'


def problem_files() -> list[Case]:
    cases = []
    bodies: list[tuple[str, str | bytes]] = []
    for key in ("kappa", "h", "tol", "T", "steps", "max_iter", "basis_size"):
        for i, text in enumerate(BAD_NUMBERS[:40]):
            bodies.append((f"{key} text #{i}", PROBLEM + f"{key} = {json.dumps(text)}\n"))
        for label, raw in (("list", "[1, 2]"), ("table", "{ a = 1 }"), ("bool", "true"),
                           ("date", "1979-05-27"), ("nan", "nan"), ("inf", "inf")):
            bodies.append((f"{key} {label}", PROBLEM + f"{key} = {raw}\n"))
    for key in ("max-iter", "basis-size"):
        bodies.append((f"both {key}", PROBLEM.replace("max_iter = 50", "") +
                       f"{key.replace('-', '_')} = 3\n{key} = 3\n"))
    bodies += [
        ("unknown key", PROBLEM + "stepz = 3\n"),
        ("deep array", PROBLEM + "q0 = " + "[" * 1000 + "]" * 1000 + "\n"),
        ("deep table", "a = " + "{ b = " * 300 + "1" + " }" * 300 + "\n"),
        ("binary", b"\x00\xff\xfe" * 100),
        ("bad utf-8", PROBLEM.encode() + b"\xc3\x28 = 1\n"),
        ("model table", "[model]\nname = 'x'\n"),
        ("sweep tables", "[problem]\n[solver]\n[sweep]\n"),
        ("target text", 'model = "chained-form"\ntarget = "2 3 4"\n'),
        ("target huge", f'model = "chained-form"\ntarget = ["{BIG}", 1, 1]\n'),
        ("model missing file", 'model = "nope.toml"\ntarget = [1]\n'),
        ("model code", 'model = "__import__(\'os\')"\ntarget = [1]\n'),
        ("constraints many", PROBLEM.replace("chained-form", "unicycle").replace(
            "[2, 3, 4]", "[1, 1, 1]") + "[constraints]\nobstacles = [" +
         ", ".join("{ center = [9, 9], radius = 0.1 }" for _ in range(150)) + "]\n"),
    ]
    for label, body in bodies:
        def setup(d: Path, body: str | bytes = body) -> None:
            (d / "p.toml").write_bytes(body.encode() if isinstance(body, str) else body)

        cases.append(marked(cli_case("problem files", label, ["solve", "--problem", "p.toml",
                                                              "-q"], inputs=("p.toml",)),
                            setup))

    def fifo(d: Path) -> None:
        os.mkfifo(d / "p.toml")

    def zero(d: Path) -> None:
        (d / "p.toml").symlink_to("/dev/zero")

    for label, setup in (("fifo", fifo), ("dev zero", zero)):
        cases.append(marked(cli_case("problem files", label, ["solve", "--problem", "p.toml"]),
                            setup))
    return cases


SWEEP = """[problem]
model = "chained-form"
steps = 40
[solver]
max_iter = 50
[sweep]
kind = "grid"
chunk = 1
target = { values = [[1, 1, 1], [-1, 1, -1], [2, 3, 4]] }
"""


def sweeps() -> list[Case]:
    cases = []
    edits: list[tuple[str, str]] = []
    for key in ("kappa", "h"):
        for i, text in enumerate(BAD_NUMBERS[:40]):
            edits.append((f"{key} #{i}", SWEEP + f"{key} = {json.dumps(text)}\n"))
    for i, text in enumerate(BAD_NUMBERS[:30]):
        edits.append((f"target #{i}", SWEEP.replace("[2, 3, 4]", f"[2, 3, {json.dumps(text)}]")))
    edits += [
        ("samples in a grid", SWEEP + "samples = 3\n"),
        ("seed in a grid", SWEEP + "seed = 3\n"),
        ("samples huge", SWEEP.replace('"grid"', '"random"') + "seed = 1\nsamples = "
         "1000000000000\n"),
        ("samples negative", SWEEP.replace('"grid"', '"random"') + "seed = 1\nsamples = -1\n"),
        ("samples float", SWEEP.replace('"grid"', '"random"') + "seed = 1\nsamples = 2.5\n"),
        ("seed text", SWEEP.replace('"grid"', '"random"') + "seed = '1'\nsamples = 2\n"),
        ("kind", SWEEP.replace('"grid"', '"Grid"')),
        ("chunk zero", SWEEP.replace("chunk = 1", "chunk = 0")),
        ("chunk huge", SWEEP.replace("chunk = 1", "chunk = 100000000000")),
        ("constraints crossed", SWEEP.replace("steps = 40", "steps = 40\n"
                                              "[problem.constraints]\n"
                                              "control_bounds = { lower = 1, upper = -1 }")),
        ("max-iter twice", SWEEP.replace("max_iter = 50", "max_iter = 50\nmax-iter = 60")),
        ("params twice", SWEEP.replace('"chained-form"', '"unicycle-2r"').replace(
            "steps = 40", "steps = 40\nparams = { l1 = 1.0 }").replace(
            "[[1, 1, 1], [-1, 1, -1], [2, 3, 4]]", "[[1, 1]]") +
         "params = { l1 = { values = [1, 2] } }\n"),
        ("deep", SWEEP + "c0 = " + "[" * 1000 + "]" * 1000 + "\n"),
        ("extra table", SWEEP + "[other]\n"),
        ("no target", SWEEP.replace("target = { values = [[1, 1, 1], [-1, 1, -1], [2, 3, 4]] }",
                                    "")),
        ("target axes huge", SWEEP.replace("target = { values = [[1, 1, 1], [-1, 1, -1], "
                                           "[2, 3, 4]] }", "target = { axes = [" +
                                           ", ".join(["[" + ", ".join(["1"] * 300) + "]"] * 3)
                                           + "] }")),
    ]
    for label, body in edits:
        def setup(d: Path, body: str = body) -> None:
            (d / "s.toml").write_text(body)

        cases.append(marked(cli_case("sweep files", label, ["sweep", "s.toml", "--out", "o"],
                                     inputs=("s.toml",)), setup))

    # folders that are not this sweep's, or are being written
    def folder(kind: str) -> Callable[[Path], None]:
        def setup(d: Path) -> None:
            (d / "s.toml").write_text(SWEEP)
            o = d / "o"
            o.mkdir()
            if kind == "lock":
                from endoik._io import FolderLock

                setup.lock = FolderLock("out", o)  # type: ignore[attr-defined]
            elif kind == "fifo manifest":
                os.mkfifo(o / "_sweep.json")
            elif kind == "fifo record":
                (o / "chunk-00000.parquet").write_bytes(b"PAR1")
                os.mkfifo(o / "_chunk-00000.json")
                from endoik.io.sweep import MANIFEST, load_sweep, manifest_info

                (o / MANIFEST).write_text(json.dumps(manifest_info(load_sweep(d / "s.toml"),
                                                                    o)))
            elif kind == "symlink chunk":
                (o / "chunk-00000.parquet").symlink_to("/dev/zero")
            elif kind == "folder chunk":
                (o / "chunk-00000.parquet").mkdir()
            elif kind == "chunk beyond":
                from endoik.io.sweep import MANIFEST, load_sweep, manifest_info

                (o / MANIFEST).write_text(json.dumps(manifest_info(load_sweep(d / "s.toml"),
                                                                    o)))
                (o / "chunk-00099.parquet").write_bytes(b"PAR1")
            elif kind == "deep manifest":
                (o / "chunk-00000.parquet").write_bytes(b"PAR1")
                (o / "_sweep.json").write_text("[" * 100_000 + "]" * 100_000)
            else:
                (o / kind).write_text("not ours")
        return setup

    for kind in ("README.txt", "notes.md", "other.parquet", "chunk-1.parquet", "part.0.parquet",
                 "_metadata", "x.json", "lock", "fifo manifest", "fifo record",
                 "symlink chunk", "folder chunk", "chunk beyond", "deep manifest"):
        case = cli_case("sweep folders", kind, ["sweep", "s.toml", "--out", "o"],
                        inputs=("s.toml",))
        cases.append(marked(case, folder(kind)))
    return cases


OUTPUTS = {"json": ("--json", "r.json"), "html": ("--html", "r.html"),
           "csv": ("--export", "t.csv"), "parquet": ("--export", "t.parquet"),
           "plot": ("--plot", "figs"), "gif": ("--animate", "a.gif")}


def outputs() -> list[Case]:
    """Outputs onto inputs and onto each other, under aliases (./, sub/.., symlinks, hard
    links); every one refused before any work, with nothing changed or left."""
    cases = []
    aliases = [lambda n: n, lambda n: f"./{n}", lambda n: f"sub/../{n}",
               lambda n: f"./sub/../{n}"]
    inputs = {"problem": ("--problem", "p.toml"), "model": ("MODEL", "m.toml"),
              "factory": ("MODEL", "robot.py")}

    def setup(d: Path) -> None:
        import endoik as ek
        import endoik.io.config  # used as ek.config
        from endoik.io import config as mf

        (d / "sub").mkdir()
        (d / "p.toml").write_text(PROBLEM)
        (d / "m.toml").write_text(mf.model_to_toml(ek.models.chained_form()))
        (d / "robot.py").write_text("import endoik as ek\n\ndef build():\n"
                                    "    return ek.models.chained_form()\n")
        (d / "link.json").symlink_to("p.toml")
        os.link(d / "m.toml", d / "hard.json")

    for in_key, (_opt, in_name) in inputs.items():
        for out_opt in ("--json", "--html", "--export", "--animate"):
            for a, alias in enumerate(aliases):
                target = alias(in_name)
                if in_key == "problem":
                    args = ["solve", "--problem", "p.toml", out_opt, target]
                elif in_key == "model":
                    args = ["solve", "m.toml", "--target", "1", "1", "1", out_opt, target]
                else:
                    args = ["solve", "robot.py:build", "--target", "1", "1", "1", out_opt,
                            target]
                cases.append(marked(cli_case("output paths", f"{out_opt} onto {in_key} "
                                             f"alias {a}", args,
                                             inputs=("p.toml", "m.toml", "robot.py")), setup))
        if in_key != "factory":  # the same file by another name: a symlink, a hard link
            via = "link.json" if in_key == "problem" else "hard.json"
            args = ["solve", "--problem", "p.toml", "--json", via] if in_key == "problem" else \
                ["solve", "m.toml", "--target", "1", "1", "1", "--json", via]
            cases.append(marked(cli_case("output paths", f"--json via {via} onto {in_key}",
                                         args, inputs=("p.toml", "m.toml")), setup))
    keys = list(OUTPUTS)
    for i, a in enumerate(keys):
        for b in keys[i:]:
            for k, alias in enumerate(aliases):
                oa, na = OUTPUTS[a]
                ob, _ = OUTPUTS[b]
                second = alias(na if a != "plot" else f"{na}/x.json")
                if b == "plot" and a != "plot":
                    continue
                args = [*SOLVE, oa, na, ob if b != "plot" else "--json", second]
                cases.append(marked(cli_case("output paths", f"{a} and {b} alias {k}", args,
                                             inputs=("p.toml",)), setup))
    for name in ("a" * 251 + ".json", "a" * 300 + ".json", "sub/" + "b" * 240 + ".html"):
        opt = "--html" if name.endswith(".html") else "--json"
        cases.append(marked(cli_case("output paths", f"long name {len(name)}",
                                     [*SOLVE, opt, name]), setup))
    return cases


RESULT = {"status": "converged", "target": [1.0, 1.0], "settings": {"tol": 1e-6},
          "trajectory": {"t": [0.0, 0.5, 1.0], "q_names": ["px", "py", "theta"],
                         "q": [[0, 0, 0], [0.5, 0.5, 0.1], [1, 1, 0.2]],
                         "y": [[0, 0], [0.5, 0.5], [1, 1]]}}
HOSTILE_VALUES: list[Any] = [None, "x", 3, -1, 1e308, [], {}, [None], ["a"], [[1, 2], [3]],
                             True, [1e400], "NaN", [[[[[]]]]], {"a": 1}]


def view_files() -> list[Case]:
    cases = []
    paths = [("settings",), ("settings", "tol"), ("target",), ("trajectory",),
             ("trajectory", "t"), ("trajectory", "q"), ("trajectory", "q_names"),
             ("trajectory", "y"), ("trajectory", "points"), ("trajectory", "y_names"),
             ("obstacles",), ("view",), ("status",), ("error_norms",)]
    for path in paths:
        for value in HOSTILE_VALUES:
            data = json.loads(json.dumps(RESULT))
            node = data
            for key in path[:-1]:
                node = node.setdefault(key, {})
            node[path[-1]] = value
            text = json.dumps(data).replace("Infinity", "1e999")

            def setup(d: Path, text: str = text) -> None:
                (d / "r.json").write_text(text)

            cases.append(marked(cli_case("view files", f"{'.'.join(path)} = {value!r:.20}",
                                         ["view", "r.json"], expect={0, 2},
                                         inputs=("r.json",)), setup))
    for label, body in (("nan literal", json.dumps(RESULT).replace("0.5, 0.5, 0.1",
                                                                      "NaN, 0.5, 0.1")),
                        ("deep", "[" * 100_000 + "]" * 100_000), ("not json", "{"),
                        ("binary", "\udcff"), ("scene bad", json.dumps(
                            {"format": "endoik-scene", "t": [0, 1], "space": "moon",
                             "labels": ["x", "y"]}))):
        def setup(d: Path, body: str = body) -> None:
            (d / "r.json").write_bytes(body.encode("utf-8", "surrogateescape"))

        cases.append(marked(cli_case("view files", label, ["view", "r.json"],
                                     inputs=("r.json",)), setup))
    for label in ("fifo", "dev zero"):
        def setup(d: Path, label: str = label) -> None:
            if label == "fifo":
                os.mkfifo(d / "r.json")
            else:
                (d / "r.json").symlink_to("/dev/zero")

        cases.append(marked(cli_case("view files", label, ["view", "r.json"]), setup))
    return cases


URDF = """<?xml version="1.0"?>
<robot name="r">
  <link name="base"/><link name="l1"/><link name="l2"/>{links}
  <joint name="{j1}" type="{kind}"><parent link="base"/><child link="l1"/>
    <origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/>
    <limit lower="{lower}" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="{parent}"/><child link="l2"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>{joints}
</robot>
"""


def urdf_trees() -> list[Case]:
    base = {"links": "", "joints": "", "j1": "j1", "kind": "revolute", "xyz": "0 0 0.1",
            "axis": "0 0 1", "lower": "-1", "parent": "l1"}
    edits: list[dict[str, str]] = [{}]
    edits += [{"joints": '<joint name="j3" type="fixed"><parent link="base"/>'
               '<child link="l2"/></joint>'}, {"parent": "ghost"}, {"parent": ""},
              {"links": '<link name="l1"/>'}, {"links": '<link name=""/>'}, {"j1": ""},
              {"j1": "j2"}, {"joints": '<joint name="j0" type="fixed"><parent link="l2"/>'
                                       '<child link="base"/></joint>'}]
    for value in ("1e400 0 0", "nan 0 0", "inf 0 0", "a b c", "1 2", "", BIG + " 0 0"):
        edits.append({"xyz": value})
    for value in ("0 0 0", "nan 0 1", "1e400 0 0", "x", "1 0", "0 0 1e-320"):
        edits.append({"axis": value})
    for value in ("floating", "planar", "ball", "", "REVOLUTE"):
        edits.append({"kind": value})
    for value in ("nan", "2", "1e400", "x", ""):
        edits.append({"lower": value})
    cases = []
    for i, edit in enumerate(edits):
        text = URDF.format(**(base | edit))

        def run(d: Path, text: str = text) -> Any:
            from endoik.models.urdf import load_chain

            (d / "r.urdf").write_text(text)
            load_chain(d / "r.urdf", tip="l2")

        cases.append(Case("URDF files", f"edit {i}: {edit}"[:60], run, frozenset({0, 2})))
    for label, text in (
            ("billion laughs", '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaaaa">'
             '<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;"><!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;'
             '&b;&b;">]><robot name="&c;"><link name="a"/></robot>'),
            ("external entity", '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM '
             '"file:///etc/passwd">]><robot name="r"><link name="&x;"/></robot>'),
            ("empty", ""), ("not xml", "robot"), ("no links", '<robot name="r"/>')):
        def run(d: Path, text: str = text) -> Any:
            from endoik.models.urdf import load_chain

            (d / "r.urdf").write_text(text)
            load_chain(d / "r.urdf", tip="a")

        cases.append(Case("URDF files", label, run, frozenset({0, 2})))
    return cases


def texts_and_api() -> list[Case]:
    import endoik as ek
    import endoik.convergence
    import endoik.io.config
    import endoik.models  # the submodules, used as ek.config, ...
    from endoik.io import config as mf

    cases = []
    texts = [*BAD_NUMBERS, "q1 +", "q1.real", "(" * 70 + "1" + ")" * 70, "q1**10**9",
                           "2**2**2**99", "sin(q1, q1)", "sin(x=1)", "q1 if q1 else 1",
                           "[q1]", "ｓｉｎ(q1)", "q1 @ q1", "q1 // 2", "~q1", "not q1",
                           "q1 < 1", "'a'", "f(q1)", "x" * 20_000, "+".join(["q1"] * 12_000)]
    for i, text in enumerate(texts):
        def parse(d: Path, text: str = text) -> Any:
            import sympy as sp

            from endoik.expressions import parse_expression

            parse_expression(text, {"q1": sp.Symbol("q1", real=True)})

        def number(d: Path, text: str = text) -> Any:
            mf.parse_number("x", text)

        cases.append(Case("expression and number texts", f"expression #{i}", parse,
                          frozenset({0, 2})))
        cases.append(Case("expression and number texts", f"number #{i}", number,
                          frozenset({0, 2})))
    values: list[Any] = [10**400, -10**400, float("nan"), float("inf"), 1e-320, True, None,
                         "1", [1], 1e300, 0, -1]
    calls: list[tuple[str, Callable[[Any], Any]]] = [
        ("Basis.fourier T", lambda x: ek.Basis.fourier(1, T=x)),
        ("Basis.legendre T", lambda x: ek.Basis.legendre(1, T=x)),
        ("Basis.piecewise T", lambda x: ek.Basis.piecewise_constant(2, T=x)),
        ("Basis.fourier order", lambda x: ek.Basis.fourier(x, T=1.0)),
        ("lambda_star_chained eps", lambda x: ek.convergence.lambda_star_chained_form(x, 1.0)),
        ("lambda_star_chained eta", lambda x: ek.convergence.lambda_star_chained_form(1e-3, x)),
        ("lambda_min_chained eps", lambda x: ek.convergence.lambda_min_chained_form(x, 1.0)),
        ("lambda_star_arm eps", lambda x: ek.convergence.lambda_star_planar_arm_3r(x)),
        ("Region.ball radius", lambda x: ek.convergence.Region.ball([0.0, 0.0], x)),
        ("planar_arm lengths", lambda x: ek.models.planar_arm([x, 1.0])),
        ("unicycle_2r l1", lambda x: ek.models.unicycle_2r(l1=x)),
        ("kinematic_car wheelbase", lambda x: ek.models.kinematic_car(wheelbase=x)),
        ("parse_number value", lambda x: mf.parse_number("x", x)),
    ]
    for label, call in calls:
        for i, value in enumerate(values):
            cases.append(Case("Python API", f"{label} #{i}",
                              lambda d, call=call, value=value: call(value), frozenset({0, 2})))
    for name in sorted(ek.models.CATALOGUE):
        def round_trip(d: Path, name: str = name) -> Any:
            code, _err, exc, text = invoke_out("models", name, "--toml")
            if exc is not None:
                raise exc
            (d / "m.toml").write_text(text)
            back, model = mf.load_model(d / "m.toml"), ek.models.get(name)
            if back.params != model.params or \
                    [str(s.assumptions0) for s in back.param_symbols] != \
                    [str(s.assumptions0) for s in model.param_symbols]:
                raise AssertionError(f"{name} does not read back to the same model")
            return code, ""

        cases.append(Case("models --toml", name, round_trip, frozenset({0})))
    return cases


def cache_files() -> list[Case]:
    cases = []
    kinds = ("fifo", "dev zero", "folder", "dangling", "large", "empty", "garbage")
    for kind in kinds:
        for reader in ("verified", "read_regular"):
            def run(d: Path, kind: str = kind, reader: str = reader) -> Any:
                from endoik import _io
                from endoik.kernels import cache

                path = d / "endoik_index_0.sig"
                if kind == "fifo":
                    os.mkfifo(path)
                elif kind == "dev zero":
                    path.symlink_to("/dev/zero")
                elif kind == "folder":
                    path.mkdir()
                elif kind == "dangling":
                    path.symlink_to(d / "nowhere")
                elif kind == "large":
                    with open(path, "wb") as fh:
                        fh.truncate(cache.CACHE_FILE_LIMIT + 1)
                elif kind == "empty":
                    path.write_bytes(b"")
                else:
                    path.write_bytes(os.urandom(4096))
                if reader == "verified":
                    if cache.verified(path) is not None:
                        raise AssertionError("an unsigned file verified")
                else:
                    with contextlib.suppress(OSError):
                        _io.read_regular(path, cache.CACHE_FILE_LIMIT)

            cases.append(Case("cache files", f"{kind} via {reader}", run, frozenset({0})))
    return cases


def all_cases() -> list[Case]:
    return [*numbers_cli(), *problem_files(), *sweeps(), *outputs(), *view_files(),
            *urdf_trees(), *texts_and_api(), *cache_files()]


def main() -> None:
    global HANG_S
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="write every case and its outcome as JSON")
    ap.add_argument("--only", help="run only the surfaces whose name contains this")
    ap.add_argument("--list", action="store_true", help="list the cases and exit")
    ap.add_argument("--hang-s", type=int, default=HANG_S, help="seconds after which a case "
                    f"counts as a hang [{HANG_S}]")
    args = ap.parse_args()
    HANG_S = args.hang_s
    os.environ.setdefault("ENDOIK_CACHE_DIR", os.path.join(tempfile.gettempdir(),
                                                           "endoik-test-cache"))
    import matplotlib

    matplotlib.use("Agg")
    cases = [c for c in all_cases() if not args.only or args.only in c.surface]
    if args.list:
        for c in cases:
            print(f"{c.surface}: {c.name}")
        print(len(cases), "cases")
        return
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="endoik-hostile-") as tmp:
        for case in cases:
            execute(case, Path(tmp))
    table: Counter[tuple[str, str]] = Counter((c.surface, c.outcome) for c in cases)
    outcomes = ["refused", "handled", "foreign traceback", "exit 3", "exit contradicts",
                "data loss", "half-written", "hang"]
    surfaces = list(dict.fromkeys(c.surface for c in cases))
    print(f"| surface | cases | {' | '.join(outcomes)} |")
    print("|---|---|" + "---|" * len(outcomes))
    for s in surfaces:
        n = sum(v for (s2, _), v in table.items() if s2 == s)
        print(f"| {s} | {n} | " + " | ".join(str(table[(s, o)]) for o in outcomes) + " |")
    total = Counter(c.outcome for c in cases)
    print(f"| **all** | **{len(cases)}** | " + " | ".join(f"**{total[o]}**" for o in outcomes)
          + " |")
    bad = [c for c in cases if c.outcome not in ("refused", "handled")]
    for c in bad:
        print(f"FAIL {c.surface}: {c.name}: {c.outcome}: {c.detail}")
    print(f"{len(cases)} cases in {time.perf_counter() - t0:.0f} s; {len(bad)} failures")
    if args.out:
        args.out.write_text(json.dumps({"cases": len(cases), "failures": len(bad),
                                        "counts": {o: total[o] for o in outcomes},
                                        "rows": [{"surface": c.surface, "name": c.name,
                                                  "outcome": c.outcome, "detail": c.detail,
                                                  "seconds": round(c.seconds, 3)}
                                                 for c in cases]}, indent=1) + "\n")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
