"""The README's Python example and command-line example do what the README says."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import PAPER_ITERATIONS

README = Path(__file__).resolve().parents[2] / "README.md"


def block(marker: str, lang: str) -> str:
    text = README.read_text()
    m = re.search(rf"<!-- {marker} -->\s*```{lang}\n(.*?)```", text, re.S)
    assert m, f"no {lang} block after <!-- {marker} --> in README.md"
    return m.group(1)


def test_python_example(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                        capsys: pytest.CaptureFixture) -> None:
    code = block("readme-python", "python")
    assert len(code.strip().splitlines()) <= 12
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    assert scope["result"].converged and scope["result"].iterations == PAPER_ITERATIONS[2]
    assert f"status='converged', iterations={PAPER_ITERATIONS[2]}" in capsys.readouterr().out
    assert (tmp_path / "errors.png").stat().st_size > 1000


@pytest.mark.slow
def test_cli_example(tmp_path: Path) -> None:
    line = block("readme-cli", "sh").strip()
    args = shlex.split(line)
    assert args[0] == "endoik" and len(line.splitlines()) == 1
    exe = Path(sys.executable).with_name("endoik")
    res = subprocess.run([str(exe), *args[1:]], cwd=tmp_path, capture_output=True, text=True,
                         timeout=120, env=os.environ.copy())
    assert res.returncode == 0, res.stderr
    for name in re.findall(r"`figs/(\w+\.png)`", README.read_text()):
        assert (tmp_path / "figs" / name).stat().st_size > 1000
    assert "status       converged" in res.stdout


def test_readme_figures_are_checked_in() -> None:
    for name in re.findall(r"\]\((docs/figures/[\w.-]+)\)", README.read_text()):
        assert (README.parent / name).stat().st_size > 1000, name
