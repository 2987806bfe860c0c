"""The hostile-input campaign (tools/hostile.py) end to end: about 2,000 hostile command-line
numbers, problem, sweep, view and URDF files, output paths, texts, API calls and kernel-cache
files, each refused with exit 2 or handled, none leaving a foreign traceback, exit 3, lost
data, a half-written output or a hang."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

TOOL = Path(__file__).resolve().parents[2] / "tools" / "hostile.py"


@pytest.mark.slow  # about 2,000 cases, 15 s
def test_the_hostile_campaign_finds_no_failure(tmp_path: Path) -> None:
    out = tmp_path / "hostile.json"
    run = subprocess.run([sys.executable, str(TOOL), "--out", str(out)], capture_output=True,
                         text=True, timeout=600, check=False)
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-4000:]
    report = json.loads(out.read_text())
    assert report["failures"] == 0, [r for r in report["rows"]
                                     if r["outcome"] not in ("refused", "handled")]
    assert report["cases"] >= 2000
    assert report["counts"]["refused"] >= 1900 and report["counts"]["handled"] >= 50
