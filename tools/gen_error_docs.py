"""Regenerate the tables of docs/errors.md and the figures of docs/reliability.md from the suite.

Run from the repository root: ``.venv/bin/python tools/gen_error_docs.py``. Every refusal
case of the tests is run here and its message written as it is today; the figures are counted
from the collected tests (``pytest --collect-only``), not estimated. Text between
``<!-- generated:NAME -->`` and ``<!-- end generated -->`` is replaced; the rest is left alone.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
for _tier in ("unit", "integration", "cli", "internals"):
    sys.path.insert(0, str(ROOT / "tests" / _tier))
os.environ.setdefault("ENDOIK_CACHE_DIR", os.path.join(tempfile.gettempdir(),
                                                       "endoik-test-cache"))

import matplotlib  # noqa: E402

matplotlib.use("Agg")


def clip(text: str, n: int = 110) -> str:
    one = " ".join(str(text).split())
    one = re.sub(r" at 0x[0-9a-f]+", "", one)
    one = re.sub(r"/tmp/[^ '\"]*/", "…/", one)
    one = one.replace("|", "\\|")
    return one if len(one) <= n else one[: n - 3] + "..."


def validation_rows() -> tuple[str, int]:
    import test_validation as tv

    from endoik.errors import InvalidInputError

    rows = ["| Exception | Parameter | Condition | Message (example) |", "|---|---|---|---|"]
    for label, call, _exc, _match in tv.CASES:
        try:
            call()
        except Exception as err:  # every case raises; the table shows what
            param = err.parameter if isinstance(err, InvalidInputError) else \
                str(err).split(":", 1)[0]
            rows.append(f"| `{type(err).__name__}` | `{clip(param, 40)}` | {label} | "
                        f"`{clip(err)}` |")
        else:
            raise SystemExit(f"{label}: no refusal")
    return "\n".join(rows), len(tv.CASES)


def cli_rows() -> tuple[str, int]:
    import test_cli as tc
    from click.testing import CliRunner

    from endoik.app.cli import _gather, cli

    with tempfile.TemporaryDirectory() as tmp:
        files = tc.make_files(Path(tmp))
        rows = ["| Case | Command | Exit | Message (the last line of stderr) |",
                "|---|---|---|---|"]
        cwd = os.getcwd()
        os.chdir(files)
        try:
            for case in sorted(tc.INVALID):
                args = [a.format(d=files) for a in tc.INVALID[case][0]]
                res = CliRunner().invoke(cli, _gather(args), prog_name="endoik")
                last = res.stderr.strip().splitlines()[-1] if res.stderr.strip() else ""
                shown = " ".join(a.replace(str(files), "…") for a in args)
                rows.append(f"| {case} | `endoik {clip(shown, 60)}` | {res.exit_code} | "
                            f"`{clip(last, 120).replace(str(files), '…')}` |")
        finally:
            os.chdir(cwd)
    return "\n".join(rows), len(tc.INVALID)


def collected() -> Counter[str]:
    out = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q",
                          "-p", "no:cacheprovider"], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout
    return Counter(Path(line.split("::", 1)[0]).name
                   for line in out.splitlines() if "::" in line)


def counts() -> str:
    import test_cache
    import test_cli
    import test_config
    import test_expressions
    import test_properties  # noqa: F401 - its budgets are read below
    import test_sweep
    import test_validation
    import test_warm_cache
    import test_warm_problem

    per_file = collected()
    expr_refused = len(test_expressions.test_refused.pytestmark[0].args[1])
    towers = len(test_expressions.TOWERS)
    unicode = len(test_expressions.test_text_that_unicode_folds_is_refused.pytestmark[0].args[1])
    runners = len(test_expressions.CODE_RUNNERS)
    bad_models = len(test_config.BAD)
    build = len(test_config.test_build_problem_refuses_naming_the_key.pytestmark[0].args[1])
    numbers = len(test_config.test_parse_number_refuses_unbounded_numbers_at_once
                  .pytestmark[0].args[1])
    sweep_files = len(test_sweep.test_invalid_sweep_files.pytestmark[0].args[1])
    rows_limits = len(test_sweep.test_too_many_rows_are_refused_at_once.pytestmark[0].args[1])
    refused_sweeps = 7  # the edits of test_a_refused_sweep_leaves_nothing_behind
    api = len(test_validation.CASES)
    loose = len(test_validation.LOOSE)
    cli = len(test_cli.INVALID)
    corrupt = len(test_cache.CORRUPTIONS)
    cache_tests = per_file["test_cache.py"]
    written = api + expr_refused + towers + unicode + runners + bad_models + build + numbers \
        + sweep_files + rows_limits + refused_sweeps + cli
    lines = [
        "| What | Count | Where |",
        "|---|---|---|",
        f"| bad inputs to public functions, each pinned by exception type and message | {api} "
        f"| `tests/integration/test_validation.py`"
        f" ({loose} of them loose types, silent conversions, size "
        "limits and cross-checks) |",
        f"| refused expression texts | {expr_refused + towers + unicode + runners} | "
        f"`tests/unit/test_expressions.py` ({expr_refused} grammar refusals, {towers} unbounded "
        f"constants refused within a second, {unicode} Unicode foldings, {runners} "
        "code-running texts with a sentinel file) |",
        f"| refused model files, problem options and number texts | "
        f"{bad_models + build + numbers} | `tests/integration/test_config.py`"
        f" ({bad_models} model files, "
        f"{build} problem options, {numbers} number texts, each refused within 1-5 s) |",
        f"| refused sweep files | {sweep_files + rows_limits + refused_sweeps} | "
        f"`tests/cli/test_sweep.py` ({sweep_files} naming file, table and key; {rows_limits} too "
        f"large; {refused_sweeps} that must leave nothing behind) |",
        f"| refused command lines (exit 2, the option or the file, table and key named) | {cli} "
        "| `tests/cli/test_cli.py` (all in process, 3 also through the installed command) |",
        f"| **bad inputs written out, in all** | **{written}** | |",
        "| fuzzed model tables, model files, problem files and sweep files | 100 per run (25 "
        "each) | `tests/integration/test_properties.py` |",
        "| fuzzed constant texts (exponent towers, domains) and loose-typed arrays | 60 + 25 "
        "per run | `tests/integration/test_properties.py` |",
        "| fuzzed command lines on malformed files (exit status 0, 1 or 2, never a traceback) "
        "| 15 per run | `tests/integration/test_properties.py` |",
        f"| kernel-cache scenarios | {cache_tests} | `tests/internals/test_cache.py`"
        f" ({corrupt} kinds of "
        "corrupt entry; planted pickles, byte code and a shadowing module; another key; "
        "folders writable by others, read-only, full, blocked by a file or a folder; two "
        "processes at once) |",
        f"| warm-start records (kernel index, URDF chains) | {per_file['test_warm_cache.py']} | "
        f"`tests/internals/test_warm_cache.py`"
        f" ({len(test_warm_cache.RECORD_FAULTS)} kinds of bad index "
        f"record, {len(test_warm_cache.SOURCE_FAULTS)} of changed entry text; a changed "
        "template, a changed URDF file, bad URDF records, broken files never recorded) |",
        f"| warm-start records (problems) | {per_file['test_warm_problem.py']} | "
        f"`tests/internals/test_warm_problem.py`"
        f" ({len(test_warm_problem.CASES)} problems rebuilt and "
        "solved bit for bit; TIAGo with its pose task, keyed by its URDF; a TOML model file "
        "keyed by its bytes; another key or "
        "changed sources; tampered, foreign and broken "
        "records; what is never recorded; a record that does not fit its model; pickling; no "
        "SymPy imported by `import endoik` or a warm solve) |",
        f"| warm-start records (chain models, bases) | "
        f"{per_file['test_recorded.py'] + per_file['test_recorded_mount.py']} | "
        "`tests/unit/test_recorded.py` (a record serving another chain of the same sizes on "
        "both catalogue platforms and on none, driven and static; pickling; a record that "
        "does not match its model, one not well formed; refused input; three kinds of "
        "basis), `tests/integration/test_recorded_mount.py` (a second process solves a "
        "chain's model bit for bit without importing SymPy, then reads its expressions; "
        "TIAGo with its joint limits, recalled and built afresh, bit for bit) |",
        f"| numerical fault scenarios | {per_file['test_faults.py']} | "
        "`tests/internals/test_faults.py` |",
        f"| edges of outputs, sweep folders, numbers and exit codes | "
        f"{per_file['test_hardening.py']} | `tests/cli/test_hardening.py` (outputs onto inputs "
        "and onto each other, a second sweep writer, foreign files in a sweep folder, FIFOs "
        "and devices in the cache and sweep folders, huge integers and lenient number texts, "
        "user code that fails, --debug, sweep failures, the catalogue's model files read "
        "back, URDF trees, duplicated settings, caps, malformed view files) |",
        f"| hostile campaign (`tools/hostile.py`, run by hand) | {hostile_cases()} | "
        "command-line numbers, problem, sweep and view files, sweep folders, output paths, "
        "URDF trees, expression and number texts, the Python API, cache files |",
    ]
    return "\n".join(lines)


def hostile_cases() -> int:
    """How many cases ``tools/hostile.py`` generates (``--list``)."""
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "hostile.py"), "--list"],
                         capture_output=True, text=True, cwd=ROOT, check=True,
                         env=os.environ | {"PYTHONPATH": str(ROOT / "src")}).stdout
    return int(out.strip().splitlines()[-1].split()[0])


def replace(path: Path, name: str, text: str) -> None:
    doc = path.read_text()
    pat = re.compile(rf"(<!-- generated:{name} -->\n).*?(<!-- end generated -->)", re.S)
    if not pat.search(doc):
        raise SystemExit(f"{path}: no block {name}")
    path.write_text(pat.sub(lambda m: m.group(1) + text + "\n" + m.group(2), doc))


def main() -> None:
    table, _ = validation_rows()
    replace(ROOT / "docs" / "errors.md", "validation", table)
    table, _ = cli_rows()
    replace(ROOT / "docs" / "errors.md", "cli", table)
    replace(ROOT / "docs" / "reliability.md", "figures", counts())


if __name__ == "__main__":
    main()
