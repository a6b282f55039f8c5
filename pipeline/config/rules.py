"""The value rules every configuration class checks with, and the error that names the
key, the value and the rule."""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from typing import Any


class ConfigError(ValueError):
    """A configuration value breaks a rule; the message names the key, value and rule."""


def _fail(key: str, value: Any, rule: str) -> None:
    raise ConfigError(f"`{key}` must be {rule}; got {value!r}")


def _number(key: str, value: Any, *, positive: bool = False, unit: str = "") -> float:
    u = f" {unit}" if unit else ""
    rule = f"finite and > 0{u}" if positive else f"finite and >= 0{u}"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(key, value, f"a number, {rule}")
    if not math.isfinite(value) or (value <= 0 if positive else value < 0):
        _fail(key, value, rule)
    return float(value)


def _grid(key: str, values: Any, *, positive: bool, unit: str) -> list[float]:
    if not isinstance(values, list) or not values:
        _fail(key, values, "a non-empty list of numbers")
    out = [_number(f"{key}[{i}]", v, positive=positive, unit=unit) for i, v in enumerate(values)]
    if len(set(out)) != len(out):
        _fail(key, values, "a list without repeated values")
    return out


def _plain_name(key: str, value: Any) -> None:
    """A name that becomes a file name: letters, digits, ``-``, ``_`` and ``.``, no path."""
    if not isinstance(value, str) or not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}", value):
        _fail(
            key,
            value,
            "a plain name of up to 64 letters, digits, '_', '-' and '.', not starting with "
            "'.' or '-' (it names the store's file; set `store` to put it elsewhere)",
        )


def _text(key: str, value: Any) -> None:
    """Text that reaches a shell script or a command line: no control characters (a newline
    would start a line of its own in the job script)."""
    if value is not None and re.search(r"[\x00-\x1f\x7f]", str(value)):
        _fail(key, value, "text without control characters (newlines, tabs, escapes)")


def _path(key: str, value: Any) -> None:
    """A path or URL the user gives: not empty (null takes the default), no control
    characters."""
    if value is not None and not str(value).strip():
        _fail(key, value, "a path or URL, or null for the default (an empty value is neither)")
    _text(key, value)


INT64_MAX = 2**63 - 1  # every count is stored, or reaches the kernels, as an int64


def _count(key: str, value: Any, minimum: int = 1, maximum: int = INT64_MAX) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not minimum <= value <= maximum:
        most = "2**63 - 1" if maximum == INT64_MAX else str(maximum)
        _fail(key, value, f"an integer >= {minimum} and <= {most}")
    return value


class _ReadOnly:
    """Read-only once built and checked: a value changed afterwards would bypass its rule
    and disagree with what was resolved from it (``Config.spec``, the hash).  Make a
    changed copy with ``dataclasses.replace``, which checks it anew."""

    def _seal(self) -> None:
        object.__setattr__(self, "_sealed", True)

    def __setattr__(self, name: str, value: Any) -> None:
        if self.__dict__.get("_sealed"):
            raise dataclasses.FrozenInstanceError(
                f"the configuration is read-only once loaded; use dataclasses.replace to "
                f"change `{name}`"
            )
        object.__setattr__(self, name, value)


def _closest(word: str, names) -> str:
    close = difflib.get_close_matches(word, list(names), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""
