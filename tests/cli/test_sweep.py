"""Sweeps: TOML as data, seeded samples, Dask equals serial, interrupted sweeps resume, chunks
verified, everything checked before a cluster starts, messages naming file, table and key."""

from __future__ import annotations

import errno
import json
import os
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from budget import bounded_work

import endoik as ek
from endoik.errors import ChoiceError, InvalidInputError
from endoik.io import config as mf
from endoik.io import sweep as sweep_mod
from endoik.io.sweep import MANIFEST, chunk_ok, load_results, load_sweep, run_sweep

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

pytestmark = pytest.mark.usefixtures("generic_kernels")  # sweeps vary the basis size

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
basis_size = 3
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


ROBOT = """
[problem]
model = "tiago"
steps = 50
T = 5
[solver]
tol = 1e-6
max_iter = 200
{solver}
[sweep]
kind = "grid"
chunk = 2
target = {{ values = [[0.6, 0.1, 0.8, 0, 0, 0], [0.7, 0.0, 0.75, 0, 0, 0]] }}
{sweep}
"""


def test_a_robots_sweep_takes_the_robots_solver_defaults(tmp_path: Path) -> None:
    """As ``endoik solve`` takes a robot's problem: kappa 1e-3 and the adaptive step where the
    file gives neither; what it gives is kept; the paper's models keep 0.5 and the fixed
    step."""
    sw = load_sweep(_write(tmp_path, ROBOT.format(solver="", sweep="")))
    np.testing.assert_array_equal(sw.kappas, [1e-3, 1e-3])
    assert sw.solver["step"] == "adaptive"
    given = load_sweep(_write(tmp_path, ROBOT.format(solver='step = "fixed"',
                                                     sweep="kappa = 0.5"), "given.toml"))
    np.testing.assert_array_equal(given.kappas, [0.5, 0.5])
    assert given.solver["step"] == "fixed"
    pinv = load_sweep(_write(tmp_path, ROBOT.format(solver='inverse = "pinv"', sweep=""),
                             "pinv.toml"))
    assert pinv.solver["inverse"] == "pinv" and pinv.solver["step"] == "adaptive"
    paper = load_sweep(_write(tmp_path, RANDOM.format(seed=1), "paper.toml"))
    assert "step" not in paper.solver and 1e-3 not in paper.kappas


@pytest.mark.slow  # TIAGo's constrained rows
def test_a_robots_sweep_converges_with_its_defaults(tmp_path: Path) -> None:
    """Both rows converge in a few iterations (with the paper's 0.5 and fixed step h = 0.1
    they ended at the 200-iteration limit), each row as endoik.solve gives it."""
    path = _write(tmp_path, ROBOT.format(solver="", sweep=""))
    run_sweep(path, tmp_path / "out")
    df = load_results(tmp_path / "out")
    assert list(df["status"]) == ["converged", "converged"]
    assert df["iterations"].max() <= 20
    import bench_motions  # the motion integrated by SciPy from the SymPy model

    from endoik.problem.tasks import pose_from_xyz_rpy

    sw = load_sweep(path)
    pr = mf.build_problem({"model": "tiago", "steps": 50, "T": 5})
    for i, xyz in enumerate(([0.6, 0.1, 0.8], [0.7, 0.0, 0.75])):
        one = ek.solve(pr, sw.targets[i], kappa=1e-3, h=0.1, step="adaptive", tol=1e-6,
                       max_iter=200)
        assert one.converged and one.iterations == df["iterations"][i]
        checks = bench_motions.check_motion(one, pose_from_xyz_rpy(xyz, [0.0, 0.0, 0.0]))
        assert checks["ok"], checks  # at the target, within the limits, at rest at 0 and T


@pytest.mark.slow  # TIAGo's timed rows
def test_a_robots_sweep_without_a_horizon_times_each_row_as_solve_does(tmp_path: Path) -> None:
    """Without ``T`` a robot's sweep takes its defaults, timed: each row is endoik.solve of
    the robot's problem (status, iterations and ``c`` bit for bit), its motion on the
    horizon its own speed limits give, in the column ``T``; the motion reaches the target
    within the URDF's limits, at rest at 0 and T, on SciPy's integration of the model."""
    import bench_motions

    from endoik.problem.tasks import pose_from_xyz_rpy

    path = _write(tmp_path, ROBOT.format(solver="", sweep="").replace("T = 5\n", ""))
    sw = load_sweep(path)
    assert sw.problem().timing == "auto"
    frame = sw.solve_serial()
    pr = mf.build_problem({"model": "tiago", "steps": 50})
    horizons = []
    for i, xyz in enumerate(([0.6, 0.1, 0.8], [0.7, 0.0, 0.75])):
        one = ek.solve(pr, sw.targets[i])
        row = frame.iloc[i]
        assert one.converged and row["status"] == "converged"
        assert row["iterations"] == one.iterations and row["T"] == one.problem.T
        np.testing.assert_array_equal(row[[f"c_{j}" for j in range(pr.s)]].to_numpy(float),
                                      one.c)
        checks = bench_motions.check_motion(one, pose_from_xyz_rpy(xyz, [0.0, 0.0, 0.0]))
        assert checks["ok"], checks
        horizons.append(row["T"])
    assert horizons[0] != horizons[1]  # each row timed to a horizon of its own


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
    assert (frame["status"] == "converged").all() and (frame["T"] == pr.T).all()


def test_a_sweep_with_constraints_solves_each_row_as_solve_does(tmp_path: Path) -> None:
    """A ``[problem.constraints]`` table is the problem's constraints: each row is what
    endoik.solve gives for its inputs (status, iterations, ``c`` bit for bit), its motion
    within the bound along the whole motion where the row converged; the bound is part of
    the sweep's digest."""
    text = GRID.replace("steps = 40\n", "steps = 40\n[problem.constraints]\n"
                        "control_bounds = { lower = -0.6, upper = 0.6 }\n")
    sw = load_sweep(_write(tmp_path, text))
    pr = sw.problem()
    assert pr.constraints == (ek.ControlBounds(-0.6, 0.6),)
    frame = sw.solve_serial()
    for i in range(sw.rows):
        one = ek.solve(pr, sw.targets[i], sw.c0s[i], kappa=sw.kappas[i], h=sw.hs[i],
                       tol=1e-6, max_iter=400, step="adaptive")
        row = frame.iloc[i]
        assert row["status"] == one.status and row["iterations"] == one.iterations
        np.testing.assert_array_equal(row[[f"c_{j}" for j in range(4)]].to_numpy(float), one.c)
    converged = frame[frame["status"] == "converged"]
    assert len(converged) >= 6
    ts = np.linspace(0.0, pr.T, 4001)
    for _, row in converged.iterrows():
        u = pr.controls(row[[f"c_{j}" for j in range(4)]].to_numpy(float), ts)
        assert np.abs(u).max() <= 0.6 + 1e-9
    free = load_sweep(_write(tmp_path, GRID, "free.toml")).solve_serial()
    assert (free["status"] == "converged").all()
    assert any(np.abs(pr.controls(r[[f"c_{j}" for j in range(4)]].to_numpy(float), ts)).max()
               > 0.6 for _, r in free.iterrows())  # the bound binds on some rows
    other = load_sweep(_write(tmp_path, text.replace("0.6", "0.7"), "other.toml"))
    assert other.digest != sw.digest


def test_an_edited_scene_file_is_a_new_sweep(tmp_path: Path) -> None:
    """A collision's scene file is part of a sweep's digest, as its model file is: after the
    box moves, results of the old scene are not mixed with the new, and the sweep's problem
    (kept per process for its workers) is built again from the edited file."""
    scene = tmp_path / "box.toml"
    scene.write_text('[[scene.box]]\nname = "box"\nsize = [0.3, 0.6, 0.35]\n'
                     "pose = { xyz = [2.05, 0.0, 0.175] }\n")
    path = _write(tmp_path, ROBOT.format(solver="", sweep="").replace(
        "T = 5\n", 'T = 5\n[problem.constraints.collision]\nscene = "box.toml"\n'))
    before = load_sweep(path)
    assert any(con.kind == "collision" for con in before.problem().constraints)
    scene.write_text(scene.read_text().replace("2.05", "2.15"))
    after = load_sweep(path)
    assert after.digest != before.digest
    # and the problem is built again from the edited file, not recalled from the old one
    [con] = [c for c in after.problem().constraints if c.kind == "collision"]
    assert con.describe()["scene"][0]["pose"]["xyz"][0] == 2.15


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    """A Dask cluster in this process (threads, no worker processes to start)."""
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=":0") as cluster:
        yield cluster.scheduler_address


def test_dask_equals_serial_and_resume(tmp_path: Path, scheduler: str) -> None:
    """A sweep on Dask equals the serial result; a sweep stopped after one chunk (and leaving
    a half-written temporary file) resumes without redoing that chunk; a truncated chunk is
    redone; the folder reads as one table with pandas; the summary counts convergence."""
    path = _write(tmp_path, GRID)
    serial = load_sweep(path).solve_serial()

    out = tmp_path / "out"
    first = run_sweep(path, out, chunks=[1], scheduler=scheduler)
    assert first.ran == [1] and first.skipped == [] and not first.complete
    done = out / "chunk-00001.parquet"
    stamp = done.stat().st_mtime_ns
    (out / ".chunk-00002.parquet.999.tmp").write_bytes(b"partial")  # a killed writer's leftover

    second = run_sweep(path, out, scheduler=scheduler)
    assert second.skipped == [1] and second.ran == [0, 2] and second.complete
    assert done.stat().st_mtime_ns == stamp
    pd.testing.assert_frame_equal(load_results(out), serial)
    assert second.written == 12 and second.converged == 12 and second.converged_fraction == 1.0
    assert second.iterations["50%"] == serial["iterations"].median()
    assert "converged 12 of 12 rows (100.0 %); iterations: median" in str(second)

    # the folder is a Parquet dataset as it is (the records start with "_", skipped)
    assert (out / MANIFEST).is_file() and not (out / "sweep.json").exists()
    # the manifest names exactly the chunk files pandas reads
    assert json.loads((out / MANIFEST).read_text())["files"] == \
        [f"chunk-{i:05d}.parquet" for i in range(3)]
    frame = pd.read_parquet(out).sort_values("row").reset_index(drop=True)
    pd.testing.assert_frame_equal(frame, serial, check_dtype=False)

    # a truncated chunk does not count as done: it is redone
    chunk0 = out / "chunk-00000.parquet"
    good = chunk0.read_bytes()
    chunk0.write_bytes(good[: len(good) // 2])
    sw = load_sweep(path)
    assert not chunk_ok(sw, out, 0) and chunk_ok(sw, out, 1)
    assert load_results(out).attrs["missing_chunks"] == [0]
    third = run_sweep(path, out, progress=True, scheduler=scheduler)
    assert third.ran == [0] and third.skipped == [1, 2]
    assert chunk0.read_bytes() == good  # the same bytes again: rows are deterministic
    pd.testing.assert_frame_equal(load_results(out), serial)


def test_a_changed_model_file_is_detected(tmp_path: Path) -> None:
    """The digest covers the model file a sweep names: after an edit of the model, results of
    the old model are not mixed with the new."""
    model = tmp_path / "robot.toml"
    model.write_text(mf.model_to_toml(ek.models.unicycle()))
    text = GRID.replace('model = "chained-form"', 'model = "robot.toml"').replace(
        "target = { values = [[1, 1, 1], [-1, 1, -1], [2, 3, 4]] }",
        "target = { values = [[1, 1, 1], [-1, 1, -1], [2, 3, 4]] }").replace(
        "c0 = [0.1, 0.1, 0.1, 0.1]\n", "")
    path = _write(tmp_path, text)
    before = load_sweep(path)
    out = tmp_path / "out"
    run_sweep(path, out, chunks=[])  # writes the manifest, runs nothing
    (out / "chunk-00000.parquet").write_bytes(b"PAR1")  # results of this model
    model.write_text(model.read_text().replace('name = "unicycle"', 'name = "unicycle-v2"'))
    after = load_sweep(path)
    assert after.digest != before.digest
    with pytest.raises(InvalidInputError, match="out: expected an empty folder or one holding "
                       "this same sweep .*the sweep file or its model changed"):
        run_sweep(path, out, chunks=[])


def test_a_refused_sweep_leaves_nothing_behind(tmp_path: Path) -> None:
    out = tmp_path / "out"
    for edit, match in [
        (("tol = 1e-6", "tol = -1"), r"\[solver\] tol: expected a number in \(0.0, inf\]"),
        (("max_iter = 400", 'max_iter = "abc"'), r"\[solver\] max_iter: expected an integer"),
        (("kappa = { values = [0.2, 0.5] }", "kappa = -1"),
         r"\[sweep\] kappa: expected a number in \(0.0, inf\]"),
        (('h = { values = [0.1, "1/2"] }', "h = 0"), r"\[sweep\] h: expected a number in"),
        (('h = { values = [0.1, "1/2"] }', "h = 2"), r"\[sweep\] h: expected at most h_max"),
        (("steps = 40", 'steps = 40\nbasis_size = "3"'),
         r"\[problem\] basis_size: expected an integer"),
        (("tol = 1e-6", "tol = 1e-6\ntime_limit = 1"), r"\[solver\] key: expected one of"),
    ]:
        path = _write(tmp_path, GRID.replace(*edit))
        with pytest.raises(InvalidInputError, match=f"{path}: {match}"):
            run_sweep(path, out)
        assert not out.exists()


def test_a_manifest_without_results_does_not_block(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / MANIFEST).write_text('{"digest": "0000"}')  # left by some other sweep, no chunks
    summary = run_sweep(_write(tmp_path, GRID), out, chunks=[])
    assert summary.ran == [] and json.loads((out / MANIFEST).read_text())["digest"] != "0000"
    (out / MANIFEST).write_text("{not json")
    run_sweep(_write(tmp_path, GRID), out, chunks=[])  # replaced: the folder held no results
    assert json.loads((out / MANIFEST).read_text())["rows"] == 12
    (out / "chunk-00000.parquet").write_bytes(b"x")
    (out / MANIFEST).write_text("{not json")
    with pytest.raises(InvalidInputError, match=f"out: expected a folder whose {MANIFEST} can "
                       "be read"):
        run_sweep(_write(tmp_path, GRID), out, chunks=[])


def test_output_folder_checked_before_any_work(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    path = _write(tmp_path, GRID)
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(InvalidInputError, match="out: expected a folder"):
        run_sweep(path, blocker)
    with pytest.raises(InvalidInputError, match="out: expected a folder whose parent"):
        run_sweep(path, blocker / "sub")

    def full(*_a: object, **_k: object) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(sweep_mod, "write_atomic", full)
    with pytest.raises(InvalidInputError, match="out: expected a writable folder .*No space"):
        run_sweep(path, tmp_path / "out", chunks=[])


@pytest.mark.slow
def test_an_unreachable_scheduler_is_invalid_input(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sweep_mod, "SCHEDULER_TIMEOUT", "1s")
    with pytest.raises(InvalidInputError, match="scheduler: expected a reachable Dask"):
        run_sweep(_write(tmp_path, GRID), tmp_path / "out", scheduler="tcp://127.0.0.1:9")
    assert not (tmp_path / "out").exists()


VARY = """
[problem]
model = "unicycle-2r"
basis = "fourier"
T = 1.0
steps = 20

[solver]
max_iter = 200

[sweep]
kind = "grid"
chunk = 3
target = { values = [[1.0, 1.5], [0.5, 0.8]] }
basis_size = { values = [1, 3] }
params = { l1 = { values = [0.8, 1.0] }, l2 = 0.4 }
h = 0.5
"""


def test_a_sweep_varies_model_parameters_and_basis_size(tmp_path: Path) -> None:
    sw = load_sweep(_write(tmp_path, VARY))
    assert sw.rows == 8 and len(sw.variants) == 4 and sw.varied == ("basis_size", "params.l1")
    frame = sw.solve_serial()
    assert list(frame["basis_size"]) == [1, 1, 1, 1, 3, 3, 3, 3]
    assert list(frame["param_l1"]) == [0.8, 0.8, 1.0, 1.0] * 2
    for i in range(sw.rows):
        row = frame.iloc[i]
        b = int(row["basis_size"])
        P = ek.Problem(ek.models.unicycle_2r(l1=float(row["param_l1"]), l2=0.4),
                       ek.Basis.fourier((b - 1) // 2, T=1.0), steps=20)
        y = [row["target_0"], row["target_1"]]
        one = ek.solve(P, y, max_iter=200, h=0.5, kappa=0.5)
        assert row["status"] == one.status and row["iterations"] == one.iterations
        c = row[[f"c_{j}" for j in range(P.s)]].to_numpy(float)
        np.testing.assert_array_equal(c, one.c)
        assert np.isnan(row[[f"c_{j}" for j in range(P.s, 8)]].to_numpy(float)).all()
    with pytest.raises(InvalidInputError, match=r"\[sweep\] c0: expected no c0 when "
                       "basis_size varies"):
        load_sweep(_write(tmp_path, VARY + "c0 = [0.1, 0.1]\n"))
    with pytest.raises(InvalidInputError, match=r"\[sweep\] params.l1: expected a number in "
                       r"\(0.0, inf\]"):
        load_sweep(_write(tmp_path, VARY.replace("[0.8, 1.0]", "[0.8, -1.0]")))
    with pytest.raises(InvalidInputError, match=r"\[sweep\] basis_size: expected an odd"):
        load_sweep(_write(tmp_path, VARY.replace("[1, 3]", "[1, 2]")))


@pytest.mark.parametrize(("edit", "match"), [
    (('kind = "grid"', 'kind = "random"\nseed = 1\nsamples = 1000000000000'),
     r"\[sweep\] samples/values: expected at most 10000000 rows"),
    (("target = { values = [[1, 1, 1], [-1, 1, -1], [2, 3, 4]] }",
      "target = { axes = [" + ", ".join(["[" + ", ".join(["1"] * 1000) + "]"] * 3) + "] }"),
     r"\[sweep\] target.axes: expected at most 10000000 grid points"),
    (("kappa = { values = [0.2, 0.5] }", "kappa = { values = [" + ", ".join(["0.5"] * 5000)
      + "] }\nh = { values = [" + ", ".join(["0.1"] * 5000) + "] }"),
     r"\[sweep\] samples/values: expected at most 10000000 rows"),
])
def test_too_many_rows_are_refused_at_once(tmp_path: Path, edit: tuple[str, str],
                                           match: str) -> None:
    text = GRID.replace(*edit)
    if "h = { values" in edit[1]:
        text = text.replace('h = { values = [0.1, "1/2"] }\n', "")
    with bounded_work(50, "refused before the rows are made"), \
            pytest.raises(InvalidInputError, match=match):
        load_sweep(_write(tmp_path, text))


def test_other_files_given_as_a_sweep_are_named(tmp_path: Path) -> None:
    model = _write(tmp_path, mf.model_to_toml(ek.models.unicycle()), "m.toml")
    with pytest.raises(InvalidInputError, match="this is a model file"):
        load_sweep(model)
    problem = _write(tmp_path, 'model = "unicycle"\ntarget = [1, 1, 1]\n', "p.toml")
    with pytest.raises(InvalidInputError, match="this is a problem file"):
        load_sweep(problem)


def test_other_sweep_in_same_folder_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / MANIFEST).write_text('{"digest": "0000"}')
    (out / "chunk-00000.parquet").write_bytes(b"PAR1")
    with pytest.raises(InvalidInputError, match="out: expected an empty folder .*digest 0000"):
        run_sweep(_write(tmp_path, GRID), out)


@pytest.mark.parametrize(("edit", "match"), [
    (('kind = "grid"', 'kind = "lattice"'), r"\[sweep\] kind: expected one of 'grid'"),
    (("kappa = { values = [0.2, 0.5] }", "kappa = { low = 0.1, high = 1 }"),
     r"\[sweep\] kappa: expected values or axes in a grid sweep"),
    (("chunk = 4", "chunk = 0"), r"\[sweep\] chunk: expected an integer in \[1"),
    (("steps = 40", "steps = 40\nstep = 3"), r"\[problem\] key: expected one of .*got 'step'"),
    (("c0 = [0.1, 0.1, 0.1, 0.1]", "c0 = [0.1, 0.1]"), r"\[sweep\] c0: expected starts of 4"),
    (("h = { values = [0.1, \"1/2\"] }", 'h = "__import__(1)"'), r"\[sweep\] h: expected a "
     "real number or a constant expression"),
    (("target = { values = [[1, 1, 1], [-1, 1, -1], [2, 3, 4]] }", "target = [1, 2]"),
     r"\[sweep\] target: expected points of 3 numbers"),
    (('model = "chained-form"', 'model = "nope"'), r"\[problem\] model: expected one of"),
    (('model = "chained-form"', 'model = "chained-form"\nbasis = "wavelet"'),
     r"\[problem\] basis: expected one of 'paper', 'fourier', 'legendre', 'piecewise'"),
    (('step = "adaptive"', 'step = "adaptive"\nh_min = 2.0'),
     r"\[solver\] h_min: expected at most h_max"),
])
def test_invalid_sweep_files(tmp_path: Path, edit: tuple[str, str], match: str) -> None:
    text = GRID.replace(*edit)
    assert text != GRID
    path = _write(tmp_path, text)
    with pytest.raises((InvalidInputError, ChoiceError), match=match) as info:
        load_sweep(path)
    assert str(info.value).startswith(f"{path}: [")  # the file, the table and the key
    assert "--" not in str(info.value)  # no option that does not exist


def test_missing_sweep_file_is_invalid_input(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="sweep: expected a readable sweep file"):
        load_sweep(tmp_path / "missing.toml")


POSES = """
[problem]
model = "tiago"
basis = "fourier"
basis_size = 3
T = 2.0
steps = 100

[solver]
inverse = "sri"
step = "adaptive"
max_iter = 200

[sweep]
kind = "{kind}"
{extra}
target = {target}
c0 = {c0}
kappa = 1e-3
h = 1.0
"""


def _pose_sweep(tmp_path: Path, name: str, kind: str, target: str, extra: str = "") -> Path:
    c0 = ek.models.start_configuration(ek.Problem(ek.models.get("tiago"),
                                                  ek.Basis.fourier(1, T=2.0), steps=100))
    return _write(tmp_path, POSES.format(kind=kind, extra=extra, target=target,
                                         c0=json.dumps(list(map(float, c0)))), name)


def test_a_sweep_takes_poses_as_xyz_rpy_or_4x4(tmp_path: Path) -> None:
    """TIAGo's pose targets: x y z roll pitch yaw (listed, or sampled in a box) and 4x4
    matrices, each row the flat target (p, R row-major) of the same pose."""
    from endoik.problem.tasks import pose_from_xyz_rpy

    xyz_rpy = [[1.2, 0.6, 0.8, 0.1, -0.2, 0.3], [0.9, -0.4, 0.7, 0.0, 0.3, -0.5]]
    listed = load_sweep(_pose_sweep(tmp_path, "a.toml", "grid",
                                    "{ values = " + json.dumps(xyz_rpy) + " }"))
    mats = [pose_from_xyz_rpy(p[:3], p[3:]).ravel().tolist() for p in xyz_rpy]
    as_4x4 = load_sweep(_pose_sweep(tmp_path, "b.toml", "grid",
                                    "{ values = " + json.dumps(mats) + " }"))
    pr = listed.problem()
    assert listed.targets.shape == (2, pr.r) == as_4x4.targets.shape
    for i, p in enumerate(xyz_rpy):
        want = pr.target(pose_from_xyz_rpy(p[:3], p[3:]))
        np.testing.assert_array_equal(listed.targets[i], want)
        np.testing.assert_allclose(as_4x4.targets[i], want, atol=1e-15)
    # (that a sweep's rows solve as single solves do is checked on the chained form above;
    # a pose's row differs only in its target)
    sampled = load_sweep(_pose_sweep(
        tmp_path, "c.toml", "random",
        "{ low = [0.8, -0.5, 0.6, -0.2, -0.2, -0.5], high = [1.2, 0.5, 0.9, 0.2, 0.2, 0.5] }",
        "seed = 1\nsamples = 5"))
    assert sampled.targets.shape == (5, pr.r)
    for row in sampled.targets:
        R = row[3:].reshape(3, 3)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert 0.8 <= row[0] <= 1.2 and 0.6 <= row[2] <= 0.9
    with pytest.raises(InvalidInputError, match=r"\[sweep\] target.*poses: 6 numbers"):
        load_sweep(_pose_sweep(tmp_path, "d.toml", "grid", "[1.0, 0.5, 0.8]"))
