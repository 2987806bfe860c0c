"""The constraint kinds a problem file and the command line can name, one parser per kind.

A kind registers a :class:`ConstraintParser` (its problem-file key, the fields it reads and the
class it builds) with :func:`register`, in the module that defines it. A problem file's
``[constraints]`` table (:func:`constraints_from_dict`) and the command line's texts
(:func:`constraint_from_text`) are both read through this one registry, so a registered kind is
read in both places and named in both places' messages.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from endoik.constraints.base import Constraint
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError, relabel

__all__ = ["CONSTRAINT_KINDS", "ConstraintParser", "constraint_from_text",
           "constraints_from_dict", "parser_for", "parsers", "register", "unregister"]


class ConstraintParser:
    """How one constraint kind is read from a problem file and from the command line.

    A kind whose fields need more than the table's values as they are (a required key, a word
    read as an integer) subclasses it and overrides :meth:`check`, :meth:`text_value` or
    :meth:`entries`.

    Parameters
    ----------
    key : str
        The kind's key in a problem file's ``[constraints]`` table (``"state_bounds"``); with
        dashes for underscores it is also a command-line word.
    build : callable
        The constraint class (or any callable taking the fields as keywords).
    fields : sequence of str
        The keys a table of this kind may hold, in the order messages list them.
    word : str, optional
        The kind's command-line word, as messages list it (default ``key`` with dashes).
    aliases : sequence of str
        Other names of the kind, in problem files and on the command line.
    """

    def __init__(self, key: str, build: Callable[..., Constraint], fields: Sequence[str], *,
                 word: str | None = None, aliases: Sequence[str] = ()) -> None:
        self.key = key
        self.build = build
        self.fields = tuple(fields)
        self.word = word if word is not None else key.replace("_", "-")
        names = [key, key.replace("_", "-"), self.word, *aliases]
        self.names = tuple(dict.fromkeys(names))

    def entries(self, value: Any, where: str) -> list[Constraint]:
        """The constraints of one problem-file value: a table or a list of tables.

        Parameters
        ----------
        value : object
            The value under this kind's key.
        where : str
            Its place in the file, for messages.

        Returns
        -------
        list of Constraint
            One constraint per table.
        """
        entries = value if isinstance(value, (list, tuple)) else [value]
        return [self.table(entry, at)
                for entry, at in zip(entries, self.places(value, where), strict=True)]

    def places(self, value: Any, where: str) -> list[str]:
        """The place of each table of one problem-file value, as messages name it: ``where``
        for a single table, ``where[i]`` for each of several.

        Parameters
        ----------
        value : object
            The value under this kind's key.
        where : str
            Its place in the file.

        Returns
        -------
        list of str
            One place per table.
        """
        n = len(value) if isinstance(value, (list, tuple)) else 1
        return [where] if n == 1 else [f"{where}[{i}]" for i in range(n)]

    def table(self, entry: Any, where: str) -> Constraint:
        """One constraint from one table of fields.

        Parameters
        ----------
        entry : Mapping
            The fields (keys with dashes or underscores).
        where : str
            Its place, for messages.

        Returns
        -------
        Constraint
            The constraint built from the fields.

        Raises
        ------
        InvalidTypeError
            Not a table, or a field of a type the constraint refuses.
        InvalidInputError
            An unknown key, or one missing that :meth:`check` requires.
        """
        if not isinstance(entry, Mapping):
            raise InvalidTypeError(where, entry, "a table of " + ", ".join(self.fields))
        norm = {str(k).replace("-", "_"): val for k, val in entry.items()}
        unknown = sorted(set(norm) - set(self.fields))
        if unknown:
            raise InvalidInputError(where, f"key {unknown[0]!r}",
                                    "keys among " + ", ".join(self.fields))
        self.check(norm, entry, where)
        try:
            return self.build(**norm)
        except InvalidInputError as exc:
            raise self._at(exc, where) from None
        except TypeError as exc:  # a wrong type that the dataclass itself refused
            raise InvalidTypeError(where, entry, str(exc)) from exc

    def _at(self, exc: InvalidInputError, where: str) -> InvalidInputError:
        """``exc`` naming the field at its place in the file (``constraints.obstacles[0].center``)
        where it names the field as the class's keyword (``Obstacle.center``) or bare."""
        name = exc.parameter
        _, dot, field = name.partition(".")
        for candidate in ((field,) if dot else ()) + (name,):
            if candidate.split("[")[0] in self.fields:
                return relabel(exc, f"{where}.{candidate}")
        return exc

    def check(self, fields: dict[str, Any], entry: Any, where: str) -> None:
        """Refuse a table that lacks a key the kind requires (none by default).

        Parameters
        ----------
        fields : dict
            The table's fields, keys with underscores.
        entry : object
            The table as given, for messages.
        where : str
            Its place, for messages.

        Raises
        ------
        InvalidInputError
            A required key is missing.
        """

    def text_value(self, key: str, value: Any, pair: str) -> Any:
        """A command-line value as this kind's field ``key`` takes it (as read by default).

        Parameters
        ----------
        key : str
            The field.
        value : object
            The value read: a number, a list of numbers or a word.
        pair : str
            The ``key=value`` text, for messages.

        Returns
        -------
        object
            The field's value.

        Raises
        ------
        InvalidInputError
            A value the field cannot take.
        """
        return value


_PARSERS: dict[str, ConstraintParser] = {}
_NAMES: dict[str, str] = {}

#: The class of each registered kind, by its problem-file key.
CONSTRAINT_KINDS: dict[str, Any] = {}


def register(parser: ConstraintParser) -> ConstraintParser:
    """Make a constraint kind readable from problem files and the command line.

    Parameters
    ----------
    parser : ConstraintParser
        The kind's parser; messages list the kinds in the order they are registered.

    Returns
    -------
    ConstraintParser
        ``parser``.

    Raises
    ------
    InvalidTypeError
        Not a ConstraintParser.
    InvalidInputError
        Its key or one of its names is taken by a kind already registered.
    """
    if not isinstance(parser, ConstraintParser):
        raise InvalidTypeError("parser", parser, "an endoik.constraints.ConstraintParser")
    taken = [n for n in parser.names if n in _NAMES]
    if parser.key in _PARSERS or taken:
        raise InvalidInputError("parser", parser.key, "a kind whose names are not registered "
                                f"yet ({(taken or [parser.key])[0]!r} is)")
    _PARSERS[parser.key] = parser
    for name in parser.names:
        _NAMES[name] = parser.key
    CONSTRAINT_KINDS[parser.key] = parser.build
    return parser


def unregister(key: str) -> None:
    """Forget a registered kind (its key and names).

    Parameters
    ----------
    key : str
        The kind's problem-file key.

    Raises
    ------
    ChoiceError
        No kind is registered under ``key``.
    """
    if key not in _PARSERS:
        raise ChoiceError("key", key, sorted(_PARSERS))
    parser = _PARSERS.pop(key)
    for name in parser.names:
        _NAMES.pop(name, None)
    CONSTRAINT_KINDS.pop(key, None)


def parsers() -> tuple[ConstraintParser, ...]:
    """The registered parsers, in the order they were registered.

    Returns
    -------
    tuple of ConstraintParser
        One per kind.
    """
    return tuple(_PARSERS.values())


def parser_for(name: str) -> ConstraintParser | None:
    """The parser of the kind called ``name`` (its key, a word or an alias).

    Parameters
    ----------
    name : str
        A kind's name.

    Returns
    -------
    ConstraintParser or None
        None when no kind has that name.
    """
    key = _NAMES.get(name)
    return None if key is None else _PARSERS[key]


def constraints_from_dict(data: Mapping[str, Any] | None, *,
                          source: str = "constraints") -> list[Constraint]:
    """Constraints from a problem file's ``[constraints]`` table (or the same as a dict).

    Keys (dashes or underscores): ``control_bounds = {lower, upper}``,
    ``joint_limits = {lower, upper, joints}`` (``joint_limits = "model"`` takes the model's own
    limits, see :func:`~endoik.constraints.model_limits`, resolved when bound),
    ``state_bounds = [{state, lower, upper}, ...]`` and ``obstacles = [{center, radius, on},
    ...]``, and those of any other registered kind; each value a table or a list of tables.

    Parameters
    ----------
    data : Mapping or None
        The table (None: no constraints).
    source : str
        The prefix of messages.

    Returns
    -------
    list of Constraint
        In the table's order.

    Raises
    ------
    InvalidTypeError, InvalidInputError
        Not a table, an unknown key (the message names the valid ones), or a bad entry.
    """
    if data is None:
        return []
    if not isinstance(data, Mapping):
        raise InvalidTypeError(source, data, "a table of constraints")
    out: list[Constraint] = []
    for key, val in data.items():
        parser = parser_for(str(key))
        if parser is None:
            raise InvalidInputError(source, f"key {key!r}",
                                    "keys among " + ", ".join(sorted(_PARSERS)))
        out += parser.entries(val, f"{source}.{key}")
    return out


def _value(text: str) -> Any:
    """A command-line value: a number, a comma-separated list of numbers, or a word."""
    from endoik.expressions import parse_number

    parts = [p.strip() for p in text.split(",")]
    nums: list[float] = []
    for p in parts:
        if len(parts) == 1 and p[:1] not in tuple("+-.0123456789"):
            return p  # a word: a state, a joint or a part of the robot
        try:
            nums.append(parse_number("constraint", p))
        except InvalidInputError:
            raise InvalidInputError("constraint", text, "numbers separated by commas") from None
    return nums[0] if len(nums) == 1 and "," not in text else nums


def constraint_from_text(text: str) -> Constraint:
    """One constraint from its command-line form: a kind followed by ``key=value`` pairs.

    Lists are comma-separated, e.g. ``"control-bounds lower=-1 upper=1"``,
    ``"joint-limits lower=-1,-1 upper=1,1"``, ``"state-bounds state=phi lower=-0.5
    upper=0.5"``, ``"obstacle center=1,0 radius=0.3 on=platform"``; any registered kind is
    read by its word.

    Parameters
    ----------
    text : str
        The command-line text.

    Returns
    -------
    Constraint
        The constraint it names.

    Raises
    ------
    InvalidInputError, ChoiceError
        Empty text, an unknown kind, a pair that is not ``key=value``, a key given twice, or a
        bad value.
    """
    words = [p.word for p in parsers()]
    if not isinstance(text, str) or not text.strip():
        raise InvalidInputError("constraint", text, "KIND key=value ... (kinds: "
                                + ", ".join(words) + ")")
    head, *pairs = text.split()
    parser = parser_for(head)
    if parser is None:
        raise ChoiceError("constraint", head, words)
    entry: dict[str, Any] = {}
    for pair in pairs:
        key, sep, val = pair.partition("=")
        if not sep or not key or not val:
            raise InvalidInputError("constraint", pair, "key=value")
        if key in entry:
            raise InvalidInputError("constraint", text, f"each key once ({key!r} is given "
                                    "twice)")
        entry[key] = parser.text_value(key, _value(val), pair)
    return parser.table(entry, "constraint")
