"""attrs validators whose errors name the parameter, the value and what is allowed."""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = [
    "Validator",
    "as_bool",
    "as_float",
    "as_int",
    "at_least",
    "in_interval",
    "is_bool",
    "one_of",
    "optional_at_least",
    "positive_finite",
]

Validator = Callable[[Any, Any, Any], None]


def as_int(value: Any) -> Any:
    """A NumPy (or other) integer as a Python int; anything else unchanged, for the validator.

    Parameters
    ----------
    value : Any
        The value given for a parameter.

    Returns
    -------
    Any
        ``int(value)`` for an integer (not a bool), else ``value``.
    """
    if isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_):
        return int(value)
    return value


def as_bool(value: Any) -> Any:
    """A NumPy bool as a Python bool; anything else unchanged, for the validator.

    Parameters
    ----------
    value : Any
        The value given for a parameter.

    Returns
    -------
    Any
        ``bool(value)`` for a ``numpy.bool_``, else ``value``.
    """
    return bool(value) if isinstance(value, np.bool_) else value


def as_float(value: Any) -> Any:
    """A real number (NumPy scalars included) as a Python float; anything else unchanged.

    Parameters
    ----------
    value : Any
        The value given for a parameter.

    Returns
    -------
    Any
        ``float(value)`` for a real number (not a bool), else ``value``.
    """
    if isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_):
        return float(value)
    return value


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_real(value: Any) -> bool:
    # NumPy's integers and floats too (np.float32(0.5), a value taken from an array); no bools.
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def at_least(name: str, low: int) -> Validator:
    """An integer ``>= low``.

    Parameters
    ----------
    name : str
        The parameter's name, for the error message.
    low : int
        The smallest allowed value.

    Returns
    -------
    Validator
        An attrs validator raising ``ValueError`` on any other value.
    """

    def check(_inst: Any, _attr: Any, value: Any) -> None:
        if not _is_int(value) or value < low:
            raise ValueError(f"{name}={value!r} is not allowed: {name} must be an integer >= {low}")

    return check


def int_in(name: str, low: int, high: int, why: str = "") -> Validator:
    """An integer in ``[low, high]``.

    Parameters
    ----------
    name : str
        The parameter's name, for the error message.
    low, high : int
        The smallest and largest allowed values.
    why : str, optional
        Appended to the error message: where the upper end comes from.

    Returns
    -------
    Validator
        An attrs validator raising ``ValueError`` on any other value.
    """

    def check(_inst: Any, _attr: Any, value: Any) -> None:
        if not _is_int(value) or not low <= value <= high:
            raise ValueError(
                f"{name}={value!r} is not allowed: {name} must be an integer in [{low}, {high}]{why}"
            )

    return check


def optional_at_least(name: str, low: int) -> Validator:
    """``None`` or an integer ``>= low``.

    Parameters
    ----------
    name : str
        The parameter's name, for the error message.
    low : int
        The smallest allowed value.

    Returns
    -------
    Validator
        An attrs validator raising ``ValueError`` on any other value.
    """
    inner = at_least(name, low)

    def check(inst: Any, attr: Any, value: Any) -> None:
        if value is not None:
            inner(inst, attr, value)

    return check


def in_interval(
    name: str,
    low: float,
    high: float,
    *,
    low_open: bool = False,
    high_open: bool = False,
    optional: bool = False,
) -> Validator:
    """A finite real number in the interval from ``low`` to ``high``.

    Parameters
    ----------
    name : str
        The parameter's name, for the error message.
    low, high : float
        The interval's ends.
    low_open, high_open : bool, optional
        Whether ``low`` (``high``) itself is excluded; default both included.
    optional : bool, optional
        Whether ``None`` is allowed too.

    Returns
    -------
    Validator
        An attrs validator raising ``ValueError`` on any other value.
    """
    lb = "(" if low_open else "["
    hb = ")" if high_open else "]"
    allowed = f"a finite number in {lb}{low}, {high}{hb}"

    def check(_inst: Any, _attr: Any, value: Any) -> None:
        if value is None and optional:
            return
        ok = _is_real(value) and math.isfinite(value)
        if ok:
            ok = (value > low if low_open else value >= low) and (
                value < high if high_open else value <= high
            )
        if not ok:
            raise ValueError(f"{name}={value!r} is not allowed: {name} must be {allowed}")

    return check


def positive_finite(name: str) -> Validator:
    """A finite real number ``> 0``.

    Parameters
    ----------
    name : str
        The parameter's name, for the error message.

    Returns
    -------
    Validator
        An attrs validator raising ``ValueError`` on any other value.
    """

    def check(_inst: Any, _attr: Any, value: Any) -> None:
        if not (_is_real(value) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name}={value!r} is not allowed: {name} must be a finite number > 0")

    return check


def is_bool(name: str) -> Validator:
    """``True`` or ``False`` (not 0 or 1).

    Parameters
    ----------
    name : str
        The parameter's name, for the error message.

    Returns
    -------
    Validator
        An attrs validator raising ``ValueError`` on any other value.
    """

    def check(_inst: Any, _attr: Any, value: Any) -> None:
        if not isinstance(value, bool | np.bool_):
            raise ValueError(f"{name}={value!r} is not allowed: {name} must be true or false")

    return check


def one_of(name: str, allowed: tuple[str, ...]) -> Validator:
    """One of a fixed set of strings.

    Parameters
    ----------
    name : str
        The parameter's name, for the error message.
    allowed : tuple of str
        The allowed values.

    Returns
    -------
    Validator
        An attrs validator raising ``ValueError`` on any other value.
    """

    def check(_inst: Any, _attr: Any, value: Any) -> None:
        if value not in allowed:
            raise ValueError(f"{name}={value!r} is not allowed: {name} must be one of {', '.join(allowed)}")

    return check
