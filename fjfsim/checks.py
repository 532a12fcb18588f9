"""Input checks shared by every layer: a value in its range, a whole-number count, a mapping without
unknown keys. Each failure is a :class:`ParameterError` that names the setting and what is allowed.

A leaf module (it imports only the other leaf, :mod:`fjfsim.errors`), so materials, extensions, scenes,
tasks and the calibration can all use it without importing each other.
"""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Iterable

import numpy as np

from .errors import UserError


FLOAT32_MAX = float(np.finfo(np.float32).max)
"""The largest number a simulation's float32 arrays hold (3.4e38); a setting beyond it would become infinite."""

MAX_SHOWN_CHARS = 80
"""A value longer than this is shown cut, with its length, in a refusal (a 100 kB value is not echoed whole)."""


def shown(value) -> str:
    """``repr(value)``, cut to :data:`MAX_SHOWN_CHARS` characters with the full length stated."""
    try:
        text = repr(value)
    except ValueError:  # an int of more than 4300 digits: Python refuses to print it
        return f"<a whole number of {int(value.bit_length() * math.log10(2)) + 1} digits>"
    return text if len(text) <= MAX_SHOWN_CHARS else f"{text[:MAX_SHOWN_CHARS - 20]}...{text[-10:]} ({len(text)} characters)"


def round_down(value: float, digits: int = 4) -> float:
    """``value`` > 0 cut (not rounded) to ``digits`` significant figures: a largest allowed value a refusal
    suggests, shown with ``:g``, is itself allowed (0.31349 -> 0.3134, where ``.4g`` would show 0.3135)."""
    if not (value > 0 and math.isfinite(value)):
        return value
    scale = 10.0 ** (digits - 1 - math.floor(math.log10(value)))
    cut = math.floor(value * scale * (1 + 1e-12)) / scale  # 1e-12: 0.3 stays 0.3, not 0.2999
    return cut if cut <= value else math.floor(value * scale) / scale


class ParameterError(UserError):
    """A setting is outside what is allowed (the message names the setting and the allowed values)."""



def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """``'; did you mean n_particles?'`` for the closest of ``choices`` to a mistyped ``word``, or ''."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"; did you mean {close[0]}?" if close else ""

def check_range(name: str, value, low=None, high=None, low_open=False, high_open=False) -> float:
    """Return ``float(value)`` or raise :class:`ParameterError` naming ``name`` and the allowed range.

    A number or a string that spells one (PyYAML reads ``4.65e5`` as text); not a bool, which
    ``float`` would turn into 0 or 1."""
    try:
        if isinstance(value, (bool, np.bool_)):
            raise TypeError
        x = float(value)
    except OverflowError:  # a whole number too large for a float (a 400-digit density)
        raise ParameterError(f"{name} = {shown(value)} is beyond what the kernels' float32 holds (|x| <= 3.4e38)") from None
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {shown(value)} is not a number") from None
    ok = math.isfinite(x)
    spelt_finite = not isinstance(value, str) or not any(w in value.lower() for w in ("inf", "nan"))
    if (ok and abs(x) > FLOAT32_MAX) or (math.isinf(x) and spelt_finite):  # float32 (or float) would make it infinite
        raise ParameterError(f"{name} = {shown(value)} is beyond what the kernels' float32 holds (|x| <= 3.4e38)")
    if ok and low is not None:
        ok = x > low if low_open else x >= low
    if ok and high is not None:
        ok = x < high if high_open else x <= high
    if not ok:
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        interval = ("(" if low_open or low is None else "[") + f"{lo}, {hi}" + (")" if high_open or high is None else "]")
        raise ParameterError(f"{name} = {shown(value)} is outside the allowed range {interval}")
    return x


def check_count(name: str, value, minimum: int = 1, error: type[Exception] = ParameterError,
                maximum: int | None = None) -> int:
    """Return ``int(value)`` for a whole number (Python or NumPy integer, not bool) >= ``minimum`` (and <=
    ``maximum``, where a larger count could not be computed in reasonable memory or time), else raise ``error``
    naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise error(f"{name} = {shown(value)} must be a whole number >= {minimum}")
    if maximum is not None and value > maximum:
        raise error(f"{name} = {shown(value)} must be a whole number in [{minimum}, {maximum}]")
    return int(value)


def check_flag(name: str, value) -> bool:
    """Return ``value`` if it is ``True`` or ``False``, else raise :class:`ParameterError` naming ``name``
    (``bool("maybe")`` would be True)."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ParameterError(f"{name} = {shown(value)} must be true or false")


def check_keys(name: str, given: Iterable[str], known: Iterable[str]) -> None:
    """Raise :class:`ParameterError` if ``given`` holds a key that is not ``known`` (a misspelling),
    naming the section ``name`` and listing the known keys."""
    known = sorted(known)
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise ParameterError(f"{name} has no parameter(s) {unknown}; known: {known}{did_you_mean(unknown[0], known)}")
