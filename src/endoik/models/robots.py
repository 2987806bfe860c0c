"""Real robots, shipped: TIAGo on its differential-drive base, and a UR5 on a car-like base.

The URDF files come from the ``example-robot-data`` package (the ``robots`` extra: ``pip
install 'endoik[robots]'``), which installs the robot descriptions as data files; it is
looked up lazily, only when one of these models is built, and nothing is downloaded.
"""

from __future__ import annotations

import functools
import importlib.metadata
from pathlib import Path
from typing import Any

from endoik.errors import ModelError
from endoik.models.recorded import RecordedMount
from endoik.models.urdf import from_urdf
from endoik.problem.model import Model

__all__ = ["TIAGO_ARM", "TIAGO_URDF", "UR5_URDF", "example_robot_data", "tiago", "ur5_car"]

#: TIAGo's arm joints, shoulder to wrist, after the torso lift ``torso_lift_joint``.
TIAGO_ARM = tuple(f"arm_{i}_joint" for i in range(1, 8))
#: The URDF files of ``example-robot-data`` that :func:`tiago` and :func:`ur5_car` read.
TIAGO_URDF = "tiago_description/robots/tiago.urdf"
UR5_URDF = "ur_description/urdf/ur5_robot.urdf"


def example_robot_data(relative: str) -> Path:
    """Path of a file shipped by ``example-robot-data``, e.g.
    ``"tiago_description/robots/tiago.urdf"``; ModelError if the package is missing.

    Parameters
    ----------
    relative : str
        The file's path inside the package's ``robots`` folder tree.

    Returns
    -------
    Path
        The file's path.

    Raises
    ------
    ModelError
        ``example-robot-data`` is not installed, or does not ship the file.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise ModelError("the shipped robots need the example-robot-data package: install "
                         "the 'robots' extra (pip install 'endoik[robots]')") from exc
    root = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    path = root / relative
    if not path.is_file():
        raise ModelError(f"example-robot-data {dist.version} has no {relative!r} (looked in "
                         f"{root})")
    return path


def tiago(platform: Any = "unicycle", mount: Any = None, task: Any = "pose",
          arm: str = "driven", kinematics: str = "chain") -> Model:
    """TIAGo: torso lift and 7-DOF arm from ``base_footprint`` to ``arm_tool_link``.

    ``base_footprint`` is the ground point midway between the drive wheels, which is the
    reference point of the differential-drive (unicycle) platform, so the default mount is the
    identity; the URDF's own fixed joints then place the torso (0.0985 + 0.193 + 0.597 m up,
    0.062 m back). Joints ``x``: ``torso_lift_joint`` (prismatic, [0, 0.35] m) and
    ``arm_1_joint`` .. ``arm_7_joint``, with the URDF's limits in ``Model.limits``. By default
    the arm is driven (its joints move from the start state) and the model is a robot whose
    joint speeds are the URDF's and whose base is limited to 1 m/s and 1 rad/s; ``arm="static"``
    gives the paper's constant joints.

    Parameters
    ----------
    platform, mount, task, arm, kinematics
        As for :func:`~endoik.models.mounting.mount_chain`.

    Returns
    -------
    Model
        The robot's model.
    """
    path = example_robot_data(TIAGO_URDF)
    model = from_urdf(path, tip="arm_tool_link", base_link="base_footprint",
                      platform=platform, mount=mount, task=task, arm=arm,
                      kinematics=kinematics)
    return _renamed(model, "tiago", "TIAGo (torso lift + 7-DOF arm)")


def ur5_car(platform: Any = "kinematic-car", mount: Any = ((0.5, 0.0, 0.6), (0.0, 0.0, 0.0)),
            task: Any = "pose", arm: str = "driven", kinematics: str = "chain") -> Model:
    """A UR5 (``base_link`` to ``ee_link``, 6 revolute joints) on a kinematic car, its arm
    driven by default (``arm="static"``: the paper's constant joints).

    The default mount puts the arm's base 0.5 m ahead of the rear axle (the car's reference
    point, wheelbase 1 m) and 0.6 m above the ground, as on a deck.

    Parameters
    ----------
    platform, mount, task, arm, kinematics
        As for :func:`~endoik.models.mounting.mount_chain`.

    Returns
    -------
    Model
        The robot's model.
    """
    path = example_robot_data(UR5_URDF)
    model = from_urdf(path, tip="ee_link", base_link="base_link", platform=platform,
                      mount=mount, task=task, arm=arm, kinematics=kinematics)
    return _renamed(model, "ur5-car", "UR5 arm")


def _renamed(model: Model, name: str, what: str) -> Model:
    new_name = name if "driven" not in model.name else f"{name}-driven"
    if isinstance(model, RecordedMount):  # its expressions stay unbuilt until read
        return model.renamed(new_name, f"{what}: {model.description}",
                             functools.cache(lambda: _renamed(model.built(), name, what)))
    chain = model.kinematics is not None
    return Model(model.q, model.u, model.x, model.G, None if chain else model.k,
                 params=model.params, name=new_name,
                 description=f"{what}: {model.description}",
                 points={} if chain else model.points, kinematics=model.kinematics,
                 limits=model.limits, task=model.task,
                 platform=model.platform, units=model.units, robot=model.robot)
