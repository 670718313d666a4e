"""One validation layer for CLI flags, TOML keys and API arguments.

Each check raises :class:`refsync.errors.InputError` with a one-line message of the form
``<source>: <value> is <problem>; allowed: <range>``. ``source`` says where the value came from,
e.g. ``"--epsilon"``, ``"config key cases.T_u"`` or ``"argument t_end"``.
"""
from __future__ import annotations

import math
import numbers
from typing import Sequence

from .errors import InputError


def fail(source: str, value, allowed: str, problem: str = "not allowed") -> None:
    if value is None:
        raise InputError(f"{source}: missing; allowed: {allowed}")
    if hasattr(value, "item") and getattr(value, "ndim", 1) == 0:
        value = value.item()  # numpy scalars print as plain numbers
    raise InputError(f"{source}: {value!r} is {problem}; allowed: {allowed}")


def as_float(value, source: str) -> float:
    """A finite real number."""
    if isinstance(value, bool):
        fail(source, value, "a finite real number", "not a number")
    try:
        x = float(value)
    except (TypeError, ValueError):
        fail(source, value, "a finite real number", "not a number")
    if not math.isfinite(x):
        fail(source, value, "a finite real number", "not finite")
    return x


def as_int(value, source: str, lo: int | None = None, hi: int | None = None) -> int:
    """An integer (floats with a fractional part, booleans and strings like '1.5' are refused)."""
    allowed = _range_text(lo, hi, "an integer")
    if isinstance(value, bool):
        fail(source, value, allowed, "not an integer")
    if isinstance(value, numbers.Integral):
        n = int(value)
    elif isinstance(value, str):
        try:
            n = int(value.strip())
        except ValueError:
            fail(source, value, allowed, "not an integer")
    elif isinstance(value, float) and value.is_integer():
        n = int(value)
    else:
        fail(source, value, allowed, "not an integer")
    if (lo is not None and n < lo) or (hi is not None and n > hi):
        fail(source, n, allowed, "out of range")
    return n


def _range_text(lo, hi, kind="a number", lo_open=False, hi_open=False) -> str:
    if lo is None and hi is None:
        return kind
    if hi is None:
        return f"{kind} {'>' if lo_open else '>='} {lo:g}"
    if lo is None:
        return f"{kind} {'<' if hi_open else '<='} {hi:g}"
    return f"{kind} in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def in_range(value, source: str, lo: float | None = None, hi: float | None = None,
             lo_open: bool = False, hi_open: bool = False) -> float:
    """A finite float in [lo, hi] (bounds optional, open with lo_open / hi_open)."""
    allowed = _range_text(lo, hi, "a finite number", lo_open, hi_open)
    if isinstance(value, bool):
        fail(source, value, allowed, "not a number")
    try:
        x = float(value)
    except (TypeError, ValueError):
        fail(source, value, allowed, "not a number")
    if not math.isfinite(x):
        fail(source, value, allowed, "not finite")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        fail(source, value, allowed, "out of range")
    if hi is not None and (x > hi or (hi_open and x == hi)):
        fail(source, value, allowed, "out of range")
    return x


def positive(value, source: str) -> float:
    return in_range(value, source, 0.0, None, lo_open=True)


def float_list(text, source: str, length: int | None = None) -> list[float]:
    """A comma-separated list (or a sequence) of finite floats, optionally of a given length."""
    if isinstance(text, str):
        parts = [p.strip() for p in text.split(",")]
        if parts == [""]:
            parts = []
    else:
        parts = list(text)
    if not parts:
        fail(source, text, "a non-empty comma-separated list of numbers", "empty")
    values = []
    for p in parts:
        if isinstance(p, str) and p == "":
            fail(source, text, "a comma-separated list of numbers", "malformed")
        values.append(as_float(p, source))
    if length is not None and len(values) != length:
        fail(source, text, f"exactly {length} values", f"of length {len(values)}")
    return values


def choice(value, source: str, options: Sequence[str]) -> str:
    """One of ``options``; the error suggests the closest option ("did you mean paper?")."""
    if value not in options:
        allowed = "one of " + ", ".join(options)
        hint = suggestion(value, options)
        fail(source, value, allowed + (f" (did you mean {hint}?)" if hint else ""), "unknown")
    return value


def suggestion(value, options: Sequence[str]) -> str | None:
    """The option closest to a mistyped ``value`` (difflib), or None."""
    import difflib
    if not isinstance(value, str):
        return None
    close = difflib.get_close_matches(value, [str(o) for o in options], n=1, cutoff=0.6)
    return close[0] if close else None
