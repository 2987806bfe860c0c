"""A campaign of solves whose every status is judged against an independent judge.

Each chunk of 100 cases holds, by position, 48 ``catalogue`` cases, 11 ``functions``, 30
``closed``, 8 ``constrained`` and 3 ``robots`` (see tools/reliability_cases.py and
tools/reliability_constrained.py); case ``i`` of seed ``s`` depends on ``(s, i)`` only
(the robots on ``(s, chunk)``). The judge (tools/reliability_judge.py) integrates the motion
with SciPy's DOP853 from the model's SymPy equations and samples it densely for the
constraints; ``stalled``, ``local_minimum``, ``infeasible`` and ``step_underflow`` are judged
by bounded least squares (or endoik with other strategies and ``restarts`` for constraints
that are not bounds on ``c``) from the returned ``c``, the same start and other starts.

Verdicts: ``true`` (a converged result whose motion reaches within tol and keeps every
constraint) or ``false_converged``; ``confirmed`` (no other method reaches the target),
``false_no_local_minimum`` (least squares from the returned ``c`` reaches it),
``false_stalled_reached_from_same_start``, ``false_infeasible_reached_from_same_start``,
``false_infeasible_reached_elsewhere``; ``reached_from_same_start`` and
``reached_from_another_start`` for ``local_minimum`` and ``stalled`` (a local minimum speaks
of the point its start led to); ``underflow_unreached`` / ``underflow_reachable``;
``not_judged`` for the statuses that promise nothing (max_iter, singular, diverged, ...).

    nice -n 10 python tools/reliability_campaign.py --solves 10000 --seed 0 --out rel/
    python tools/reliability_campaign.py --summary --out rel/      # the tables
    python tools/reliability_campaign.py --quick --out /tmp/q       # 97 cases
    python tools/reliability_campaign.py --rerun-false --out rel/  # its false verdicts again

Chunks are written atomically to ``--out`` (``chunk-<seed>-<k>.json``) and skipped when
present, so a run resumes; ``--chunks a:b`` runs only those.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

os.environ.setdefault("ENDOIK_SPECIALISE", "0")
sys.path.insert(0, str(Path(__file__).resolve().parent))

from reliability_cases import catalogue, closed_case, functions_case
from reliability_constrained import constrained_case, robots_chunk

CHUNK = 100
#: (family, cases per chunk) in the order they occupy a chunk.
LAYOUT = (("catalogue", 48), ("functions", 11), ("closed", 30), ("constrained", 8),
          ("robots", 3))
FAMILIES = {"catalogue": catalogue, "functions": functions_case, "closed": closed_case,
            "constrained": constrained_case}
FALSE = ("false_converged", "false_no_local_minimum", "false_stalled_reached_from_same_start",
         "false_infeasible_reached_from_same_start", "false_infeasible_reached_elsewhere",
         "judge_disagrees_with_pinocchio", "crash")


def family_of(index: int) -> str:
    pos = index % CHUNK
    for name, count in LAYOUT:
        if pos < count:
            return name
        pos -= count
    raise AssertionError(index)


def run_chunk(seed: int, chunk: int, quick: bool = False) -> list[dict[str, Any]]:
    indices = range(chunk * CHUNK, (chunk + 1) * CHUNK)
    rows: list[dict[str, Any]] = []
    robots: list[int] = []
    for i in indices:
        fam = family_of(i)
        if fam == "robots":
            robots.append(i)
            continue
        row = {"index": i, "family": fam}
        row.update(FAMILIES[fam](seed, i, quick))
        rows.append(row)
    if robots and not quick:
        rows += robots_chunk(seed, chunk, robots)
    return rows


def _write(path: Path, data: Any) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-")
    with os.fdopen(fd, "w") as fh:
        json.dump(data, fh, default=str)
    os.replace(tmp, path)


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    by_family: dict[str, Counter[str]] = defaultdict(Counter)
    verdicts: dict[str, Counter[str]] = defaultdict(Counter)
    for r in rows:
        by_family[r["family"]][r["status"]] += 1
        verdicts[r["family"]][r.get("verdict", "not_judged")] += 1
    false = [r for r in rows if r.get("verdict") in FALSE]
    conv = [r for r in rows if r["status"] == "converged" and r.get("true_error") is not None]
    return {"solves": len(rows), "false": len(false),
            "statuses": {f: dict(c.most_common()) for f, c in sorted(by_family.items())},
            "verdicts": {f: dict(c.most_common()) for f, c in sorted(verdicts.items())},
            "cpu_s": round(sum(r.get("cpu_s", 0.0) for r in rows), 1),
            "largest_true_error_over_tol": max(
                (r["true_error"] / r.get("tol", 1.0) for r in conv if "tol" in r),
                default=None),
            "false_rows": false}


def markdown(summary: dict[str, Any]) -> str:
    lines = [f"solves: {summary['solves']}; false verdicts: **{summary['false']}**; "
             f"CPU {summary['cpu_s']} s", ""]
    for key in ("statuses", "verdicts"):
        tab = summary[key]
        cols = sorted({c for f in tab.values() for c in f})
        lines += [f"| family | {' | '.join(cols)} |", "|---|" + "---|" * len(cols)]
        totals: Counter[str] = Counter()
        for fam, c in tab.items():
            totals.update(c)
            lines.append(f"| {fam} | " + " | ".join(str(c.get(x, 0)) for x in cols) + " |")
        lines.append("| **all** | " + " | ".join(f"**{totals.get(x, 0)}**" for x in cols)
                     + " |")
        lines.append("")
    return "\n".join(lines)


def load(out: Path, seed: int) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for p in sorted(out.glob(f"chunk-{seed}-*.json")):
        rows += json.loads(p.read_text())["rows"]
    return rows


def rerun_false(out: Path, seed: int) -> int:
    """Each stored case with a false verdict, solved and judged again now."""
    rows = [r for r in load(out, seed) if r.get("verdict") in FALSE
            and r["family"] in FAMILIES]
    again = []
    for r in rows:
        new = {"index": r["index"], "family": r["family"]}
        new.update(FAMILIES[r["family"]](seed, r["index"], False))
        again.append(new)
        print(f"{r['family']} {r['index']}: {r['status']} {r['verdict']} -> {new['status']} "
              f"{new['verdict']}", flush=True)
    _write(out / f"rerun-{seed}.json", again)
    return 1 if any(r.get("verdict") in FALSE for r in again) else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--solves", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--chunks", default=None, help="a:b, the chunks to run")
    ap.add_argument("--quick", action="store_true", help="one chunk of 100, no robots")
    ap.add_argument("--summary", action="store_true", help="only summarise --out")
    ap.add_argument("--rerun-false", action="store_true",
                    help="rerun the false verdicts stored in --out with this code")
    args = ap.parse_args(argv)
    if args.rerun_false:
        return rerun_false(args.out, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    n_chunks = 1 if args.quick else -(-args.solves // CHUNK)
    a, b = (0, n_chunks) if args.chunks is None else map(int, args.chunks.split(":"))
    if not args.summary:
        for k in range(a, min(b, n_chunks)):
            path = args.out / f"chunk-{args.seed}-{k}.json"
            if path.exists():
                continue
            t0, w0 = time.process_time(), time.perf_counter()
            rows = run_chunk(args.seed, k, args.quick)
            _write(path, {"seed": args.seed, "chunk": k, "cpu_s": time.process_time() - t0,
                          "wall_s": time.perf_counter() - w0, "load": os.getloadavg(),
                          "rows": rows})
            print(f"chunk {k}: {len(rows)} cases, {time.process_time() - t0:.0f} s CPU, "
                  f"load {os.getloadavg()[0]:.1f}", file=sys.stderr, flush=True)
    summary = summarize(load(args.out, args.seed))
    print(markdown(summary))
    for r in summary["false_rows"][:30]:
        print(json.dumps({k: v for k, v in r.items() if k != "traceback"}, default=str))
    _write(args.out / f"summary-{args.seed}.json", summary)
    return 1 if summary["false"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
