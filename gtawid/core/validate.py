"""Argument checks with one message form: ``<name> must be <expected>, got <value!r>``.

Every library check of a scalar argument or file field goes through these, so messages
read alike everywhere (``max_order must be an int >= 1, got 0``). Each check returns the
value converted (``int``, ``float``) or raises ``error`` (a :class:`GtawidError` subclass;
the caller picks which), whose message names the argument, the value and what was
expected.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping
from typing import Any

from gtawid.errors import GtawidError


def is_int(x: Any) -> bool:
    """True for Python and numpy integers, not for bool.

    Examples
    --------
    >>> is_int(3), is_int(True), is_int(3.0)
    (True, False, False)
    """
    return isinstance(x, numbers.Integral) and not isinstance(x, bool) \
        and type(x).__name__ != "bool_"


def is_real(x: Any) -> bool:
    """True for finite Python and numpy real numbers, not for bool.

    Examples
    --------
    >>> is_real(0.5), is_real(float("nan")), is_real(False), is_real("1")
    (True, False, False, False)
    """
    return isinstance(x, numbers.Real) and not isinstance(x, bool) \
        and type(x).__name__ != "bool_" and math.isfinite(x)


def invalid(name: str, expected: str, value: Any,
            error: type[Exception] = GtawidError) -> Exception:
    """The uniform error: ``error(f"{name} must be {expected}, got {value!r}")``."""
    return error(f"{name} must be {expected}, got {value!r}")


def _bounds(low: float | None, high: float | None, low_open: bool, high_open: bool,
            what: str) -> str:
    if low is not None and high is not None:
        return (f"{what} in {'(' if low_open else '['}{low:g}, {high:g}"
                f"{')' if high_open else ']'}")
    if low is not None:
        return f"{what} {'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f"{what} {'<' if high_open else '<='} {high:g}"
    return f"a finite {what.split()[-1]}" if what == "a number" else what


def check_int(value: Any, name: str, minimum: int | None = None,
              maximum: int | None = None, *, whole: bool = False,
              error: type[Exception] = GtawidError) -> int:
    """``value`` as an int within ``minimum .. maximum`` (either may be None); with
    ``whole``, a float with an integral value (``3.0``) counts as an int.

    Examples
    --------
    >>> check_int(3, "max_order", 1)
    3
    >>> check_int(0, "max_order", 1)
    Traceback (most recent call last):
    ...
    gtawid.errors.GtawidError: max_order must be an int >= 1, got 0
    """
    expected = (f"an int in {minimum}..{maximum}" if minimum is not None and maximum is not None
                else _bounds(minimum, maximum, False, False, "an int"))
    if whole and is_real(value) and float(value).is_integer():
        value = int(value)
    if not is_int(value) or (minimum is not None and value < minimum) \
            or (maximum is not None and value > maximum):
        raise invalid(name, expected, value, error)
    return int(value)


def check_real(value: Any, name: str, low: float | None = None, high: float | None = None,
               *, low_open: bool = False, high_open: bool = False, unit: str = "",
               error: type[Exception] = GtawidError) -> float:
    """``value`` as a finite float within ``low .. high`` (open ends as asked).

    Examples
    --------
    >>> check_real(0.5, "alpha", 0, 1, low_open=True, high_open=True)
    0.5
    >>> check_real(1.5, "alpha", 0, 1, low_open=True, high_open=True)
    Traceback (most recent call last):
    ...
    gtawid.errors.GtawidError: alpha must be a number in (0, 1), got 1.5
    """
    expected = _bounds(low, high, low_open, high_open, "a number") + (f" ({unit})" if unit
                                                                      else "")
    if not is_real(value) or (low is not None and (value <= low if low_open else value < low)) \
            or (high is not None and (value >= high if high_open else value > high)):
        raise invalid(name, expected, value, error)
    return float(value)


def check_fraction(value: Any, name: str, *,
                   error: type[Exception] = GtawidError) -> float:
    """``value`` as a float in the open interval (0, 1)."""
    return check_real(value, name, 0, 1, low_open=True, high_open=True, error=error)


def check_choice(value: Any, name: str, choices: Iterable[str], *,
                 error: type[Exception] = GtawidError) -> str:
    """``value`` if it is one of ``choices``.

    Examples
    --------
    >>> check_choice("aic", "criterion", ("bic", "aic"))
    'aic'
    """
    choices = tuple(choices)
    if value not in choices:
        raise invalid(name, "one of " + ", ".join(choices), value, error)
    return value


def refuse_given(unused: Mapping[str, str], given: Mapping[str, str], *,
                 error: type[GtawidError] = GtawidError) -> None:
    """Refuse an option that would do nothing: for the first name of ``unused``
    (``{name: why it does nothing here}``) that ``given`` holds (``{name: option}`` of
    the options the user set; an option given counts, not its value), raise
    ``error("<option> does nothing <why>")``.

    >>> refuse_given({"alpha": "with --criterion bic"}, {"top": "--top"})
    >>> refuse_given({"alpha": "with --criterion bic"}, {"alpha": "--alpha"})
    Traceback (most recent call last):
    ...
    gtawid.errors.GtawidError: --alpha does nothing with --criterion bic
    """
    for name, why in unused.items():
        if name in given:
            raise error(f"{given[name]} does nothing {why}")
