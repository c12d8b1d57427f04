"""The configuration's base: its one-line error (:class:`ConfigError`, :func:`short`), the
junction's arms and pairs (:data:`ARMS`, :class:`Pair`), number ranges (:class:`Bounds`,
:func:`bounded`) and the validators every section's ``__post_init__`` runs.

Validation (one layer for every value that reaches SUMO, numpy or the file system): each
number field declares its allowed range with :func:`bounded` (the reason is in the field
comment) and every ``__post_init__`` runs :func:`_validate` over all fields first: a number
must be a finite int or float (never a bool, never a string) inside its range, an integer
field takes integers only (3.0 is refused, not truncated), a list has its length and each
item its range, an enum one of its values, a name the safe characters of
:data:`NAME_PATTERN`. Cross-field rules follow in the class. A bad value raises
:class:`ConfigError` naming the field, the value (shortened) and what is allowed, in one
line.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
import numbers
import re
import reprlib
import typing
from dataclasses import dataclass, field
from pathlib import PurePath
from typing import Any


class ConfigError(ValueError):
    """A configuration value outside what is allowed; the message is one line."""


class _Short(reprlib.Repr):
    """repr for error messages: long lists, strings and deep nesting shortened, and no
    integer so large that printing it fails (Python refuses > 4300 digits)."""

    def __init__(self) -> None:
        super().__init__()
        self.maxlevel, self.maxlist, self.maxtuple, self.maxdict = 3, 8, 8, 6
        self.maxstring, self.maxother, self.maxlong = 60, 60, 40

    def repr_int(self, x: int, level: int) -> str:
        if x.bit_length() > 128:
            return f"<an integer of {x.bit_length()} bits>"
        return super().repr_int(x, level)



_short = _Short().repr


def short(value: Any) -> str:
    """``repr(value)`` fit for a one-line error message."""
    try:
        return _short(value)
    except Exception:  # a broken __repr__ of a foreign object
        return f"<{type(value).__name__}>"


def _fail(where: str, value: Any, allowed: str) -> typing.NoReturn:
    raise ConfigError(f"{where}={short(value)}: must be {allowed}")


# The junction's arms (approaches, one lane each), defined here once: lane j of every
# per-lane tuple (queues, lane_factors, demand streams, the light's link j - 1) is arm j.
# protocol, network, demand, signal and the loop take theirs from here.
ARMS = (1, 2, 3, 4)
N_ARMS = len(ARMS)
# The pairs of opposite arms (arm j and j + N_ARMS / 2) that share a green, by the pair's
# number: {13: (1, 3), 24: (2, 4)}. Pair.lanes reads them; nothing else spells them out.
PAIR_ARMS: dict[int, tuple[int, int]] = {
    int(f"{j}{j + N_ARMS // 2}"): (j, j + N_ARMS // 2) for j in ARMS[:N_ARMS // 2]}


class Pair(enum.IntEnum):
    """A pair of opposite, non-conflicting arms that share a green (Section III-A.2)."""

    P13 = 13
    P24 = 24

    @property
    def lanes(self) -> tuple[int, int]:
        """The two arms (1..4) of the pair."""
        return PAIR_ARMS[self]

    @property
    def other(self) -> Pair:
        """The conflicting pair."""
        return Pair.P24 if self is Pair.P13 else Pair.P13

    @classmethod
    def parse(cls, value: Any, where: str) -> Pair:
        """A pair from the integer 13 or 24, else a ConfigError naming ``where`` (no floats,
        no strings: 13.7 is refused, not truncated)."""
        if isinstance(value, Pair):
            return value
        if (isinstance(value, numbers.Integral) and not isinstance(value, bool)
                and int(value) in (13, 24)):
            return cls(int(value))
        _fail(where, value, "13 or 24")


# --- number ranges -----------------------------------------------------------------------
@dataclass(frozen=True)
class Bounds:
    """The closed range [lo, hi] (or (lo, hi] with ``lo_open``) of a number, in ``unit``."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False

    def __contains__(self, x: Any) -> bool:
        return (self.lo < x if self.lo_open else self.lo <= x) and x <= self.hi

    def text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"in {'(' if self.lo_open else '['}{_num(self.lo)}, {_num(self.hi)}]{unit}"


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e7 else f"{x:g}"


def bounded(default: Any, lo: float, hi: float, unit: str = "", *, lo_open: bool = False,
            length: tuple[int, int] | None = None) -> Any:
    """A dataclass field whose number (or, for a tuple, each item) must lie in [lo, hi]
    (``lo_open``: (lo, hi]); ``length``: the (min, max) items of a tuple field."""
    return field(default=default, metadata={"bounds": Bounds(lo, hi, unit, lo_open),
                                            "length": length})


NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
NAME_RULE = ("a name of 1-64 letters, digits, '.', '-' or '_' starting with a letter or "
             "digit (it becomes a folder name)")


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _is_integer(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _finite(value: Any) -> bool:
    """A finite number (a Python int is, however large: math.isfinite would overflow)."""
    return _is_integer(value) or (_is_number(value) and math.isfinite(value))


def _finite_float(where: str, value: Any, b: Bounds, what: str = "a finite number") -> float:
    if not _finite(value) or value not in b:
        _fail(where, value, f"{what} {b.text()}")
    return float(value)


def _bounded_int(where: str, value: Any, b: Bounds, what: str = "an integer") -> int:
    if not _is_integer(value) or value not in b:
        _fail(where, value, f"{what} {b.text()}")
    return int(value)


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _checked(where: str, value: Any, hint: Any, meta: typing.Mapping[str, Any]) -> Any:
    """``value`` checked against the field's annotation and bounds, in its canonical type
    (int -> float for float fields, list -> tuple, strings -> enum members)."""
    b: Bounds | None = meta.get("bounds")
    if hint is bool:
        if not isinstance(value, bool):
            _fail(where, value, "true or false")
        return value
    if hint is float:
        assert b is not None, f"{where}: a float field needs bounded(...)"
        return _finite_float(where, value, b)
    if hint is int:
        assert b is not None, f"{where}: an int field needs bounded(...)"
        return _bounded_int(where, value, b)
    if hint is str:
        if not isinstance(value, str) or not NAME_PATTERN.fullmatch(value):
            _fail(where, value, NAME_RULE)
        return value
    if hint is Pair:
        return Pair.parse(value, where)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return _enum(where, value, hint)
    if typing.get_origin(hint) is tuple:
        args = typing.get_args(hint)
        item = args[0]
        lo, hi = meta.get("length") or ((len(args),) * 2 if args[-1] is not Ellipsis
                                        else (0, 10**6))
        n = f"{lo}" if lo == hi else f"{lo} to {hi}"
        kind = ("finite numbers" if item is float else "integers" if item is int
                else "pairs (13 or 24)")
        rule = f"a list of {n} {kind}" + (f" {b.text()}" if b is not None else "")
        if not isinstance(value, (list, tuple)) or not lo <= len(value) <= hi:
            _fail(where, value, rule)
        out = []
        for i, x in enumerate(value):
            if item is float or item is int:
                assert b is not None, f"{where}: a tuple of numbers needs bounded(...)"
                if item is float and (not _finite(x) or x not in b):
                    _fail(where, value, rule)
                if item is int and (not _is_integer(x) or x not in b):
                    _fail(where, value, rule)
            out.append(_checked(f"{where}[{i}]", x, item, meta))
        return tuple(out)
    raise AssertionError(f"unhandled config type {hint!r} at {where}")


MAX_KEYED = 10_000  # entries of a keyed table (a lane per entry: more than any net's signals)


def _keyed(where: str, value: Any, b: Bounds) -> tuple[tuple[str, float], ...]:
    """A table of ids to numbers in ``b`` (TOML's table, or config.json's [id, number]
    pairs), as (id, number) pairs sorted by id: ids are SUMO's (any non-empty string)."""
    rule = (f"a table of ids (non-empty strings) to finite numbers {b.text()}, at most "
            f"{MAX_KEYED} entries")
    items = list(value.items()) if isinstance(value, dict) else value
    if not isinstance(items, (list, tuple)) or len(items) > MAX_KEYED or not all(
            isinstance(kv, (list, tuple)) and len(kv) == 2 for kv in items):
        _fail(where, value, rule)
    out: dict[str, float] = {}
    for key, x in items:
        if not isinstance(key, str) or not key:
            _fail(where, value, rule)
        if key in out:
            _fail(where, value, f"{rule}, each id once ({key!r} twice)")
        out[key] = _finite_float(f"{where}[{key!r}]", x, b)
    return tuple(sorted(out.items()))


def _validate(obj: Any, section: str) -> None:
    """Every field of the config dataclass ``obj`` checked and stored in its canonical type."""
    hints = _hints(obj.__class__)
    for f in dataclasses.fields(obj):
        where = f"{section}.{f.name}" if section else f.name
        hint = hints[f.name]
        value = getattr(obj, f.name)
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            if not isinstance(value, hint):
                _fail(where, value, f"a {hint.__name__} (a table of its fields)")
            continue
        object.__setattr__(obj, f.name, _keyed(where, value, f.metadata["bounds"])
                           if f.metadata.get("keyed") else
                           _checked(where, value, hint, f.metadata))


def _check_number(name: str, value: Any, *, positive: bool = True) -> None:
    """A finite number > 0 (``positive``) or >= 0; for arguments outside the dataclasses."""
    if not _finite(value) or (value <= 0 if positive else value < 0):
        _fail(name, value, "a finite number > 0" if positive else "a finite number >= 0")


def whole_steps(where: str, duration: float, step: float, unit: str = "the step") -> int:
    """``duration`` as an integer number of ``step``; a ConfigError if it is not a multiple."""
    if not _finite(duration) or duration <= 0:
        _fail(where, duration, f"a whole positive multiple of {unit} ({step} s)")
    if duration > 1e15:  # a number of steps no run reaches (and an int too large for floats)
        _fail(where, duration, f"a whole positive multiple of {unit} ({step} s), at most 1e15 s")
    n = round(duration / step)
    if n < 1 or abs(n * step - duration) > 1e-9 * max(1.0, duration):
        _fail(where, duration, f"a whole positive multiple of {unit} ({step} s)")
    return n


def _enum(where: str, value: Any, cls: type[enum.Enum]) -> Any:
    if isinstance(value, cls):
        return value
    try:
        if isinstance(value, str):
            return cls(value)
    except ValueError:
        pass
    _fail(where, value, f"one of {', '.join(str(m.value) for m in cls)}")


def plain(obj: Any) -> Any:
    """``obj`` (dicts, lists, tuples, enums, paths) as JSON-ready data."""
    if isinstance(obj, dict):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, PurePath):
        return str(obj)
    if isinstance(obj, enum.IntEnum):
        return int(obj)
    if isinstance(obj, enum.Enum):
        return obj.value
    return obj
