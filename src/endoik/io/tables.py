"""The motion as a table: one row per sample, with each column's unit; CSV and Parquet files.

Column order of :func:`to_dataframe`: ``t``, the posture (the model's q names), the controls
(u names), the arm joints (x names), the task coordinates. For a spatial task (URDF and DH
arms, TIAGo, the UR5) the task columns are the end effector's pose, named: ``ee_x, ee_y,
ee_z`` (metres), the orientation as a unit quaternion ``ee_qx, ee_qy, ee_qz, ee_qw`` (scalar
last, as ROS writes it) and as URDF's fixed-axis ``ee_roll, ee_pitch, ee_yaw`` (radians), and
``ee_yaw`` for a yaw component; any other task keeps its raw coordinates ``y0 .. y{r-1}`` (or
the model's output names). :func:`units` gives each column's unit (from ``Model.units``; an
empty text where the model declares none); CSV files state them in ``#`` comment lines above
the header, Parquet files in each field's metadata (``unit``) and in the schema's metadata
(``endoik``, a JSON object).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.io.atomic import replace_file
from endoik.io.motion import as_result, motion, motion_meta, output_names

__all__ = ["task_table", "to_dataframe", "units", "write_csv", "write_parquet"]


def task_table(model: Any, y: NDArray[np.float64]
               ) -> tuple[tuple[str, ...], NDArray[np.float64], tuple[str, ...]]:
    """The task coordinates of N samples as a person reads them: names, values (N, k), units.

    A spatial task (``Model.task`` built by :meth:`endoik.problem.tasks.Task.of`: URDF and DH arms)
    gives the end effector's position ``ee_x, ee_y, ee_z`` (m), for a rotation its unit
    quaternion ``ee_qx, ee_qy, ee_qz, ee_qw`` (scalar last) and URDF's fixed-axis
    ``ee_roll, ee_pitch, ee_yaw`` (rad, ``R = Rz(yaw) Ry(pitch) Rx(roll)``), for a yaw
    component ``ee_yaw`` (rad). Any other task: its raw coordinates with :func:`output_names`
    and the units the model gives them (none).

    Examples
    --------
    >>> from endoik.models import unicycle_2r
    >>> task_table(unicycle_2r(), np.zeros((1, 2)))[0]
    ('y0', 'y1')

    Parameters
    ----------
    model : Model
        The model.
    y : ndarray
        Task coordinates (N, r).

    Returns
    -------
    tuple
        ``(names, values, units)``.
    """
    from scipy.spatial.transform import Rotation

    y = np.asarray(y, dtype=np.float64).reshape(-1, model.r)
    task = getattr(model, "task", None)
    comps = getattr(task, "components", None) or ()
    spatial = comps and all((c.kind == "linear" and c.name in ("x", "y", "z"))
                            or c.kind in ("yaw", "rotation") for c in comps)
    if not spatial:
        names = output_names(model)
        return names, y, tuple(model.units.get(nm, "") for nm in names)
    cols: list[NDArray[np.float64]] = []
    names_out: list[str] = []
    units_out: list[str] = []
    for c in comps:
        if c.kind == "linear":
            cols.append(y[:, c.raw])
            names_out.append(f"ee_{c.name}")
            units_out.append("m")
        elif c.kind == "yaw":
            cols.append(np.arctan2(y[:, c.raw + 1], y[:, c.raw]))
            names_out.append("ee_yaw")
            units_out.append("rad")
        else:
            R = y[:, c.raw:c.raw + 9].reshape(-1, 3, 3)
            rot = Rotation.from_matrix(R)
            quat = rot.as_quat()  # (x, y, z, w)
            rpy = rot.as_euler("xyz")  # extrinsic x, y, z: R = Rz(yaw) Ry(pitch) Rx(roll)
            cols += [quat[:, i] for i in range(4)] + [rpy[:, i] for i in range(3)]
            names_out += ["ee_qx", "ee_qy", "ee_qz", "ee_qw", "ee_roll", "ee_pitch", "ee_yaw"]
            units_out += ["1"] * 4 + ["rad"] * 3
    taken = {"t", *map(str, model.q), *map(str, model.u), *map(str, model.x)}
    names_out = [f"y_{nm}" if nm in taken else nm for nm in names_out]
    return tuple(names_out), np.column_stack(cols), tuple(units_out)


def units(result: Any, rate: float | None = None) -> dict[str, str]:
    """The unit of every column of :func:`to_dataframe` (``t`` in s; postures, controls and
    joints from ``Model.units``; the task's from :func:`task_table`); ``""`` where the model
    declares none (its own units).

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    rate : float, optional
        Samples per second; None: the RK4 grid.

    Returns
    -------
    dict
        Unit by column name.
    """
    return dict(to_dataframe(result, rate).attrs["units"])


def to_dataframe(result: Any, rate: float | None = None) -> Any:
    """The motion as a pandas table: one row per sample of :func:`motion`.

    Columns: ``t``, the posture (q names), the controls (u names), the arm joints (x names,
    constant for the paper's static arm), the task coordinates (:func:`task_table`: the end
    effector's position, quaternion and roll-pitch-yaw for a pose task). ``df.attrs`` holds the
    model name, status, horizon T, the sampling, the target and ``units`` (column -> unit).

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    rate : float, optional
        Samples per second; None: the RK4 grid.

    Returns
    -------
    pandas.DataFrame
        One row per sample.

    Raises
    ------
    InvalidTypeError
        ``result`` is not a solve's result.
    """
    import pandas as pd

    result = as_result(result)
    model = result.problem.model
    mo = motion(result, rate)
    y_names, y_vals, y_units = task_table(model, mo.y)
    columns = ["t", *mo.q_names, *mo.u_names, *mo.x_names, *y_names]
    df = pd.DataFrame(np.column_stack([mo.t, mo.q, mo.u, mo.x, y_vals]), columns=columns)
    df.attrs.update(motion_meta(result, mo, rate))
    declared = model.units
    df.attrs["units"] = {"t": "s", **{nm: declared.get(nm, "") for nm in
                                      (*mo.q_names, *mo.u_names, *mo.x_names)},
                         **dict(zip(y_names, y_units, strict=True))}
    return df


def write_csv(result: Any, path: str | Path, rate: float | None = None) -> Path:
    """Write :func:`to_dataframe` as CSV (full float precision, a header row); returns the path.

    Above the header, ``#`` comment lines say what the table is (model, status, T, sampling)
    and the unit of each column (``# units: t [s], px [m], ...``); read it back with
    ``pandas.read_csv(path, comment="#")``.

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    path : str or Path
        The file.
    rate : float, optional
        Samples per second; None: the RK4 grid.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    InvalidInputError
        The file cannot be written.
    """
    df = to_dataframe(result, rate)
    a = df.attrs
    head = (f"# endoik motion of {a['model']}: status {a['status']}, T = {a['T']:g} s, "
            f"{a['rows']} samples ({a['samples']})\n"
            "# units: " + ", ".join(f"{c} [{u or '-'}]" for c, u in a["units"].items()) + "\n")

    def write(p: Path) -> None:
        with open(p, "w", newline="") as fh:
            fh.write(head)
            df.to_csv(fh, index=False)

    return replace_file(Path(path), write)


def write_parquet(result: Any, path: str | Path, rate: float | None = None) -> Path:
    """Write :func:`to_dataframe` as Parquet (pyarrow); returns the path.

    ``df.attrs`` is kept (pandas reads it back), each field's metadata holds its ``unit`` and
    the schema's metadata key ``endoik`` holds the attributes and units as JSON.

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    path : str or Path
        The file.
    rate : float, optional
        Samples per second; None: the RK4 grid.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    InvalidInputError
        The file cannot be written.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    df = to_dataframe(result, rate)
    table = pa.Table.from_pandas(df, preserve_index=False)
    col_units = df.attrs["units"]
    fields = [f.with_metadata({"unit": col_units.get(f.name, "")}) for f in table.schema]
    meta = dict(table.schema.metadata or {})
    meta[b"endoik"] = json.dumps(dict(df.attrs)).encode()
    table = table.cast(pa.schema(fields, metadata=meta))
    return replace_file(Path(path), lambda p: pq.write_table(table, p))
