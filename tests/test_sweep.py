"""Sweeps: TOML as data, seeded samples, Dask equals serial, interrupted sweeps resume."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from endoik.errors import ChoiceError, InvalidInputError
from endoik.sweep import load_results, load_sweep, run_sweep

GRID = """
[problem]
model = "chained-form"
steps = 40

[solver]
tol = 1e-6
max_iter = 400
step = "adaptive"

[sweep]
kind = "grid"
chunk = 4
target = { values = [[1, 1, 1], [-1, 1, -1], [2, 3, 4]] }
c0 = [0.1, 0.1, 0.1, 0.1]
kappa = { values = [0.2, 0.5] }
h = { values = [0.1, "1/2"] }
"""

RANDOM = """
[problem]
model = "unicycle-2r"
basis = "fourier"
basis_size = 1
T = 1.0
steps = 30

[solver]
max_iter = 300

[sweep]
kind = "random"
seed = {seed}
samples = 10
chunk = 3
target = {{ low = [-2, -2], high = [2, 2] }}
kappa = {{ values = [0.25, 0.5] }}
h = 0.5
"""


def _write(folder: Path, text: str, name: str = "sweep.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def test_grid_rows_and_chunks(tmp_path: Path) -> None:
    sw = load_sweep(_write(tmp_path, GRID))
    assert sw.rows == 12 and sw.chunks == 3
    assert sw.targets.shape == (12, 3) and sw.c0s.shape == (12, 4)
    # cartesian product in file order: target slowest, h fastest
    np.testing.assert_array_equal(sw.hs[:4], [0.1, 0.5, 0.1, 0.5])
    np.testing.assert_array_equal(sw.kappas[:4], [0.2, 0.2, 0.5, 0.5])
    np.testing.assert_array_equal(sw.targets[4], [-1, 1, -1])


def test_random_sample_is_seeded(tmp_path: Path) -> None:
    a = load_sweep(_write(tmp_path, RANDOM.format(seed=3), "a.toml"))
    b = load_sweep(_write(tmp_path, RANDOM.format(seed=3), "b.toml"))
    c = load_sweep(_write(tmp_path, RANDOM.format(seed=4), "c.toml"))
    np.testing.assert_array_equal(a.targets, b.targets)
    np.testing.assert_array_equal(a.kappas, b.kappas)
    assert a.digest == b.digest != c.digest
    assert not np.array_equal(a.targets, c.targets)
    assert np.all(np.abs(a.targets) <= 2) and set(a.kappas) <= {0.25, 0.5}
    assert a.chunks == 4


def test_serial_rows_equal_single_solves(tmp_path: Path) -> None:
    """Each row of a chunk is what solve_many (hence solve) gives for its inputs."""
    import endoik as ek

    sw = load_sweep(_write(tmp_path, GRID))
    frame = sw.solve_serial()
    assert list(frame["row"]) == list(range(12))
    pr = sw.problem()
    for i in (0, 5, 11):
        one = ek.solve(pr, sw.targets[i], sw.c0s[i], kappa=sw.kappas[i], h=sw.hs[i],
                       tol=1e-6, max_iter=400, step="adaptive")
        row = frame.iloc[i]
        assert row["status"] == one.status and row["iterations"] == one.iterations
        assert row["final_error"] == one.final_error
        np.testing.assert_array_equal(row[[f"c_{j}" for j in range(4)]].to_numpy(float), one.c)
    assert (frame["status"] == "converged").all()


def test_dask_equals_serial_and_resume(tmp_path: Path) -> None:
    """A sweep on a local Dask cluster equals the serial result; a sweep stopped after one
    chunk (and leaving a half-written temporary file) resumes without redoing that chunk."""
    path = _write(tmp_path, GRID)
    serial = load_sweep(path).solve_serial()

    out = tmp_path / "out"
    first = run_sweep(path, out, chunks=[1])
    assert first.ran == [1] and first.skipped == [] and not first.complete
    done = out / "chunk-00001.parquet"
    stamp = done.stat().st_mtime_ns
    (out / ".chunk-00002.parquet.999.tmp").write_bytes(b"partial")  # a killed writer's leftover

    second = run_sweep(path, out)
    assert second.skipped == [1] and second.ran == [0, 2] and second.complete
    assert done.stat().st_mtime_ns == stamp
    pd.testing.assert_frame_equal(load_results(out), serial)

    third = run_sweep(path, out, progress=True)
    assert third.ran == [] and third.skipped == [0, 1, 2]
    pd.testing.assert_frame_equal(load_results(out), serial)


def test_other_sweep_in_same_folder_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "sweep.json").write_text('{"digest": "0000"}')
    with pytest.raises(InvalidInputError, match="out_dir"):
        run_sweep(_write(tmp_path, GRID), out)


@pytest.mark.parametrize(("edit", "match"), [
    (('kind = "grid"', 'kind = "lattice"'), "sweep.kind"),
    (("kappa = { values = [0.2, 0.5] }", "kappa = { low = 0.1, high = 1 }"), "sweep.kappa"),
    (("chunk = 4", "chunk = 0"), "sweep.chunk"),
    (("steps = 40", "steps = 40\nstep = 3"), "problem.step"),
    (("c0 = [0.1, 0.1, 0.1, 0.1]", "c0 = [0.1, 0.1]"), "sweep.c0"),
    (("h = { values = [0.1, \"1/2\"] }", 'h = "__import__(1)"'), "sweep.h"),
])
def test_invalid_sweep_files(tmp_path: Path, edit: tuple[str, str], match: str) -> None:
    text = GRID.replace(*edit)
    assert text != GRID
    with pytest.raises((InvalidInputError, ChoiceError), match=match):
        load_sweep(_write(tmp_path, text))


def test_missing_sweep_file_is_invalid_input(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="sweep: expected a readable sweep file"):
        load_sweep(tmp_path / "missing.toml")
