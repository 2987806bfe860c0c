"""A mounted chain's model recalled from the kernel cache: known by its numbers, no SymPy.

A chain mounted on a catalogue platform (:func:`~endoik.models.mounting.mount_chain` with
``kinematics="chain"``) is solved from numbers: the chain's (:class:`ChainKinematics`), the
platform's parameter values, the sizes and the structure digest that keys its compiled
kernels. What of that comes from the platform's SymPy expressions (its symbols' names, its
parameters, its units and pose descriptor, and the model's structure digest) is kept, after a
model was built the usual way, in a signed record of the kernel cache; a later process
rebuilds the model from the record and the chain as a :class:`RecordedMount`, whose SymPy
expressions (``q, u, x, G, k, params, points`` and all derived from them) are built the
usual way when first read, and checked against the record then.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import ModelError
from endoik.models.kinematics import ChainKinematics, end_selection
from endoik.models.spatial import Chain
from endoik.problem.model import Model
from endoik.problem.tasks import Task

__all__ = ["BUILT", "EAGER", "RecordedKinematics", "RecordedMount", "same_model"]

#: What a :class:`RecordedMount` holds from the start.
EAGER = ("name", "description", "task", "limits", "units", "platform", "robot",
         "kinematics", "structure_digest", "driven_digest", "names")
#: What it builds, with the whole model, on first read.
BUILT = ("q", "u", "x", "G", "k", "params", "points")


class RecordedKinematics(ChainKinematics):
    """The :class:`ChainKinematics` of a recorded model: its numbers at once, its platform
    model and joint symbols those of the model built the usual way, on first read.

    Parameters
    ----------
    chain : Chain
        The arm.
    mount : ndarray
        The 4x4 mount.
    task : Task
        The task.
    arm : {"driven", "static"}
        The arm's mode.
    n0 : int
        Postures of the platform.
    built : callable
        The model built the usual way.
    """

    def __init__(self, chain: Chain, mount: NDArray[np.float64], task: Task, arm: str,
                 n0: int, built: Callable[[], Model]) -> None:
        self.chain = chain
        self.mount = np.array(mount, dtype=np.float64)
        self.task = task
        self.arm = arm
        self.selection = end_selection(task)
        self._n0 = n0
        self._built = built

    @property
    def platform(self) -> Model | None:
        """The platform's model (built now, with the whole model, if not yet)."""
        return self._built().kinematics.platform  # type: ignore[no-any-return]

    @property
    def joints(self) -> list[Any]:
        """The joints' symbols (built now, with the whole model, if not yet)."""
        return list(self._built().kinematics.joints)

    @property
    def n0(self) -> int:
        return self._n0


class RecordedMount(Model):
    """A mounted chain's :class:`~endoik.Model` rebuilt from its record (see the module's
    text): the fields of :data:`EAGER`, the sizes and the parameter values at once, everything
    else built by ``build`` on first read and checked against the record then.

    Parameters
    ----------
    fields : mapping
        The values of :data:`EAGER`.
    values : ndarray
        The platform's parameter values in the order of ``param_symbols``.
    named : mapping
        The platform's parameter values by name, in the order of ``params``.
    build : callable
        Builds the model the usual way.
    rates : dict, optional
        The record of its ``G`` (:func:`~endoik.constraints.rates.rates_record`), from which
        the speed bounds are made without SymPy.
    """

    def __init__(self, fields: Mapping[str, Any], values: NDArray[np.float64],
                 named: Mapping[str, float], build: Callable[[], Model],
                 rates: Mapping[str, Any] | None = None) -> None:
        set_ = object.__setattr__
        for key in EAGER:
            set_(self, key, fields[key])
        set_(self, "_record_values", np.array(values, dtype=np.float64))
        set_(self, "_record_named", dict(named))
        set_(self, "_build", build)
        set_(self, "_built", None)
        set_(self, "recorded_rates", None if rates is None else dict(rates))

    @property
    def n(self) -> int:
        return len(self.names.q)

    @property
    def m(self) -> int:
        return len(self.names.u)

    @property
    def p(self) -> int:
        return len(self.names.x)

    @property
    def param_values(self) -> np.ndarray:
        return np.concatenate([self._record_values, self.kinematics.numbers])

    @property
    def named_params(self) -> dict[str, float]:
        return dict(self._record_named)

    def built(self) -> Model:
        """The model itself, built the usual way (once) and checked against the record
        (:func:`same_model`); its expressions are this model's from then on.

        Returns
        -------
        Model

        Raises
        ------
        ModelError
            When the model built does not match the record.
        """
        model = self.__dict__["_built"]
        if model is None:
            model = self.__dict__["_build"]()
            if not same_model(self, model):
                from endoik.kernels.cache import cache_dir

                raise ModelError(f"model {self.name!r}: the kernel cache's record of it does "
                                 "not match the model built afresh; remove the cache folder "
                                 f"{cache_dir()}")
            for key, val in vars(model).items():
                if key not in EAGER:
                    object.__setattr__(self, key, val)
            object.__setattr__(self, "_built", model)
        return model

    def __getattr__(self, name: str) -> Any:
        # only for what the record does not hold: the expressions (what derives from them is
        # a property of the class, which reads them)
        if name not in BUILT:
            raise AttributeError(name)
        model = self.built()
        if name in self.__dict__:
            return self.__dict__[name]
        value = getattr(model, name)  # k and points, built from the kinematics when read
        object.__setattr__(self, name, value)
        return value

    def renamed(self, name: str, description: str, build: Callable[[], Model]
                ) -> RecordedMount:
        """The same model under another name and description, ``build`` building it so.

        Parameters
        ----------
        name, description : str
            The new name and description.
        build : callable
            Builds the renamed model the usual way.

        Returns
        -------
        RecordedMount
        """
        fields = {**{key: self.__dict__[key] for key in EAGER}, "name": name,
                  "description": description}
        return RecordedMount(fields, self._record_values, self._record_named, build,
                             self.recorded_rates)

    def __reduce__(self) -> tuple[Any, ...]:
        return (_unpickled, (self.built(),))  # pickled as the model itself

    def __repr__(self) -> str:
        return (f"Model({self.name!r}, n={self.n}, m={self.m}, p={self.p}, r={self.r}, "
                f"params={self.named_params})")


def _unpickled(model: Model) -> Model:
    """A recorded model unpickled: the model it was built as."""
    return model


def same_model(a: Model, b: Model) -> bool:
    """Whether two mounted chains' models are the same for everything a solve reads of them,
    bit for bit: names, sizes, parameter values, digest, task, limits, units, platform,
    robot, the chain's numbers and the key of their compiled kernels.

    Parameters
    ----------
    a, b : Model
        The models.

    Returns
    -------
    bool
    """
    from endoik.kernels.codegen import index_key

    ka, kb = a.kinematics, b.kinematics
    if ka is None or kb is None:
        return False
    return (all(getattr(a, f) == getattr(b, f) for f in (
                "name", "description", "task", "limits", "units", "platform", "robot",
                "structure_digest", "driven_digest", "names", "n", "m", "p", "r"))
            and np.array_equal(a.param_values, b.param_values)
            and list(a.named_params.items()) == list(b.named_params.items())
            and (ka.arm, ka.selection, ka.n0, ka.p, ka.r) == (kb.arm, kb.selection, kb.n0,
                                                               kb.p, kb.r)
            and np.array_equal(ka.numbers, kb.numbers) and np.array_equal(ka.mount, kb.mount)
            and index_key(a, None) == index_key(b, None))
