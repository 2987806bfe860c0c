"""The built-in catalogue: stationary arms, bare platforms, mobile manipulators."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from endoik.errors import ChoiceError
from endoik.models.arms import planar_arm
from endoik.models.dh import from_dh
from endoik.models.mobile import unicycle_2r, unicycle_3r
from endoik.models.mounting import mount_chain, start_configuration, start_posture
from endoik.models.platforms import chained_form, kinematic_car, unicycle
from endoik.models.robots import TIAGO_URDF, UR5_URDF, tiago, ur5_car
from endoik.models.urdf import from_urdf
from endoik.problem.model import Model

__all__ = ["CATALOGUE", "CatalogueEntry", "chained_form", "from_dh", "from_urdf", "get",
           "kinematic_car", "mount_chain", "planar_arm", "start_configuration", "start_posture",
           "tiago", "unicycle", "unicycle_2r", "unicycle_3r", "ur5_car"]


@dataclass(frozen=True)
class CatalogueEntry:
    """A built-in model: its command-line name, factory, a one-line description, for a
    platform its default control basis ``(kind, functions per control, T)`` (None: the
    general default of :data:`endoik.io.config.DEFAULT_BASIS`), and the files of
    ``example-robot-data`` its factory reads (their bytes are part of the key of the
    command's warm-start record, see :mod:`endoik.io.warm`).

    Parameters
    ----------
    name : str
        The command-line (kebab-case) name.
    factory : callable
        Builds the model; its keywords are the model's options.
    kind : str
        ``"platform"``, ``"stationary arm"`` or ``"mobile manipulator"``.
    summary : str
        One line for listings.
    basis : tuple of (str, int, float), optional
        A platform's default control basis ``(kind, functions per control, T)``.
    files : tuple of str
        The files of ``example-robot-data`` the factory reads.
    """

    name: str
    factory: Callable[..., Model]
    kind: str
    summary: str
    basis: tuple[str, int, float] | None = None
    files: tuple[str, ...] = ()


CATALOGUE: dict[str, CatalogueEntry] = {e.name: e for e in [
    CatalogueEntry("planar-arm", planar_arm, "stationary arm",
                   "planar nR arm (default 3R, unit links), task (x, y); paper Section 5.1"),
    CatalogueEntry("chained-form", chained_form, "platform",
                   "chained form q1'=u1, q2'=u2, q3'=u1 q2, y = q; paper Section 5.2",
                   basis=("paper", 2, 2 * math.pi)),
    CatalogueEntry("unicycle", unicycle, "platform", "unicycle, task (x, y, heading)"),
    CatalogueEntry("kinematic-car", kinematic_car, "platform",
                   "kinematic car with steering, task (x, y, heading)"),
    CatalogueEntry("unicycle-2r", unicycle_2r, "mobile manipulator",
                   "unicycle + planar 2R arm, task end effector (x, y)"),
    CatalogueEntry("unicycle-3r", unicycle_3r, "mobile manipulator",
                   "unicycle + spatial 3R arm, task end effector (x, y, z)"),
    CatalogueEntry("tiago", tiago, "mobile manipulator",
                   "TIAGo: differential drive + torso lift + 7-DOF arm (URDF), 6-D pose task",
                   files=(TIAGO_URDF,)),
    CatalogueEntry("ur5-car", ur5_car, "mobile manipulator",
                   "UR5 arm (URDF) on a kinematic car, 6-D pose task", files=(UR5_URDF,)),
]}


def get(name: str, **kwargs: object) -> Model:
    """Build a catalogue model by its kebab-case name, e.g. ``get("chained-form")``.

    Parameters
    ----------
    name : str
        A name of :data:`CATALOGUE`.
    **kwargs
        The factory's own options (``lengths=...``, ``arm=...``).

    Returns
    -------
    Model
        The built model.

    Raises
    ------
    ChoiceError
        ``name`` is not in the catalogue.
    TypeError
        An option the factory does not take.
    """
    if not isinstance(name, str) or name not in CATALOGUE:
        raise ChoiceError("model", name, sorted(CATALOGUE))
    return CATALOGUE[name].factory(**kwargs)
