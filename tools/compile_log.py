"""Which test compiles which kernel module: a pytest plugin and its summary.

Numba's ``numba:compile`` events, read per test (CPU seconds of each outermost compile, by the
module of the function compiled), tell where the suite's time goes on an empty cache: each
test model at each basis size, block layout and count of driven joints is a kernel module of
its own, whose first use compiles it. Run the suite with the plugin (``tools`` on the path),
then summarise::

    PYTHONPATH=src:tools COMPILE_LOG=/tmp/log python -m pytest -p compile_log -n 2 ...
    python tools/compile_log.py /tmp/log [--cache <ENDOIK_CACHE_DIR>]

Each worker writes ``<COMPILE_LOG>/<worker>.jsonl``: one row per test with its CPU and wall
seconds and the compile seconds by module. The summary lists the modules by compile time,
each with the model and basis size its text's first line names and the tests that compiled
it (a module two workers compile at once appears under both).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import pytest

_STATE: dict[str, Any] = {"test": None, "depth": 0, "start": 0.0, "module": "?", "rows": {}}


def _row(test: str) -> dict[str, Any]:
    return _STATE["rows"].setdefault(test, {"compile": {}})


def _listen() -> None:
    """Register the listener of Numba's compile events (outermost compiles only)."""
    from numba.core import event

    class Listener(event.Listener):  # type: ignore[misc]
        def on_start(self, ev: Any) -> None:
            _STATE["depth"] += 1
            if _STATE["depth"] == 1:
                fn = ev.data["dispatcher"].py_func
                _STATE["module"] = str(getattr(fn, "__module__", None) or "?")
                _STATE["start"] = time.process_time()

        def on_end(self, ev: Any) -> None:
            if _STATE["depth"] == 1:
                comp = _row(_STATE["test"] or "<outside a test>")["compile"]
                mod = _STATE["module"]
                comp[mod] = comp.get(mod, 0.0) + time.process_time() - _STATE["start"]
            _STATE["depth"] -= 1

    event.register("numba:compile", Listener())


def _out() -> Path:
    return Path(os.environ.get("COMPILE_LOG", "compile-log"))


def pytest_configure(config: pytest.Config) -> None:
    """Make the log folder and listen to Numba's compiles."""
    _out().mkdir(parents=True, exist_ok=True)
    _listen()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Any:
    """Time the test (setup, call and teardown) and write its row."""
    _STATE["test"] = item.nodeid
    cpu, wall = time.process_time(), time.perf_counter()
    yield
    row = _STATE["rows"].pop(item.nodeid, {"compile": {}})
    row.update(test=item.nodeid, cpu=time.process_time() - cpu,
               wall=time.perf_counter() - wall, load=os.getloadavg()[0])
    _STATE["test"] = None
    with open(_out() / f"{os.environ.get('PYTEST_XDIST_WORKER', 'main')}.jsonl", "a") as fh:
        fh.write(json.dumps(row) + "\n")


def pytest_unconfigure(config: pytest.Config) -> None:
    """Write the compiles that ran outside any test (collection, session fixtures' teardown)."""
    for test, row in _STATE["rows"].items():
        row.update(test=test, cpu=0.0, wall=0.0, load=os.getloadavg()[0])
        with open(_out() / f"{os.environ.get('PYTEST_XDIST_WORKER', 'main')}.jsonl", "a") as fh:
            fh.write(json.dumps(row) + "\n")


def _header(cache: Path | None, module: str) -> str:
    """The first line of a kernel module's text (its model, sizes and basis size)."""
    path = cache / f"{module}.py" if cache is not None else None
    if path is None or not path.is_file():
        return ""
    with open(path) as fh:
        return fh.readline().removeprefix("# endoik kernels for ").strip()


def main(argv: list[str] | None = None) -> int:
    """Print the summary of a log folder: totals, then the modules by compile time."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", type=Path)
    ap.add_argument("--cache", type=Path, default=None, help="the run's ENDOIK_CACHE_DIR")
    ap.add_argument("--top", type=int, default=40)
    args = ap.parse_args(argv)
    rows = [json.loads(line) for f in sorted(args.log.glob("*.jsonl"))
            for line in f.read_text().splitlines()]
    seconds: Counter[str] = Counter()
    tests: dict[str, set[str]] = defaultdict(set)
    for row in rows:
        for mod, s in row["compile"].items():
            seconds[mod] += s
            tests[mod].add(row["test"])
    print(f"{len(rows)} tests, {sum(r['cpu'] for r in rows):.0f} s CPU in the tests, "
          f"{sum(seconds.values()):.0f} s compiling, {len(seconds)} modules compiled")
    for mod, s in seconds.most_common(args.top):
        print(f"{s:6.1f} s  {mod}  {_header(args.cache, mod)}")
        for test in sorted(tests[mod]):
            print(f"           {test}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
