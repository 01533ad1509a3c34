"""Configuration errors and the value checks shared by every package (no ROS).

:class:`ConfigError` is what every bad configuration value raises: it names the file, the key
and what is allowed. :func:`check_number` and :func:`check_mapping` are the one style in which
every YAML file's numbers and sections are checked; :func:`check_sample_period` holds the sample
periods the estimators are built for (:data:`SAMPLE_PERIOD_RANGE_S`). Reading files:
:mod:`hrsg_core.params`; checking a declared parameter table: :mod:`hrsg_core.schema`.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

#: Sample periods dt_s every core is built and tested for, s (inclusive): scenarios, DCS logs
#: and bags with another period are refused before anything starts.
SAMPLE_PERIOD_RANGE_S: tuple[float, float] = (0.5, 10.0)


class ConfigError(ValueError):
    """A configuration or scenario value is missing, unknown or out of range.

    The message always names the file, the key and, where there is one, the allowed range.
    """

    def __init__(self, file: str | Path, key: str, problem: str) -> None:
        self.file = str(file)
        self.key = key
        self.problem = problem
        super().__init__(f"{file}: {key}: {problem}")

    def __reduce__(self) -> tuple[type, tuple[str, str, str]]:
        """Picklable across process pools (the report's workers raise it)."""
        return (ConfigError, (self.file, self.key, self.problem))


def finite_float(value: Any, file: str | Path, key: str, allowed: str) -> float:
    """float(value) for an int/float that fits a finite double, else a ConfigError (huge YAML
    ints overflow)."""
    try:
        x = float(value)
    except (OverflowError, TypeError, ValueError):
        raise ConfigError(file, key, f"must be {allowed}, got {value!r}") from None
    if not math.isfinite(x):
        raise ConfigError(file, key, f"must be {allowed}, got {value!r}")
    return x


def range_text(lo: float | None, hi: float | None, lo_open: bool = False) -> str:
    """``[lo, hi]`` (``(lo, hi]`` with ``lo_open``), the form every range error uses."""
    return f"{'(' if lo_open else '['}{lo}, {hi}]"


def check_number(value: Any, file: str | Path, key: str, lo: float | None, hi: float | None, *,
                 lo_open: bool = False, kind: str = "number") -> float:
    """``value`` as a finite float within ``[lo, hi]`` (None: unbounded side), else ConfigError.

    Booleans and non-numbers: ``must be a <kind> in [lo, hi], got v``; outside the range:
    ``v is outside the allowed range [lo, hi]``.
    """
    rng = range_text(lo, hi, lo_open)
    article = "an" if kind[:1] in "aeiou" else "a"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(file, key, f"must be {article} {kind} in {rng}, got {value!r}")
    x = finite_float(value, file, key, f"{article} {kind} in {rng}")
    if (lo is not None and (x < lo or (lo_open and x == lo))) or (hi is not None and x > hi):
        raise ConfigError(file, key, f"{value} is outside the allowed range {rng}")
    return x


def check_mapping(value: Any, file: str | Path, key: str, allowed: Iterable[str],
                  required: Iterable[str] = ()) -> Mapping[str, Any]:
    """``value`` as a mapping whose keys are all in ``allowed`` and include every one of
    ``required``, else ConfigError naming the key (``key`` "" = the top level)."""
    names = sorted(allowed)
    if not isinstance(value, Mapping):
        raise ConfigError(file, key or "(file)",
                          f"must be a mapping with keys from {names}, got {value!r}")
    for k in value:
        if k not in names:
            raise ConfigError(file, f"{key}.{k}" if key else str(k),
                              f"unknown key (allowed: {names})")
    for k in required:
        if k not in value:
            raise ConfigError(file, f"{key}.{k}" if key else k, "missing (required)")
    return value


def check_choice(option: str, value: str, allowed: Iterable[str], where: str = "") -> str:
    """``value`` if it is one of ``allowed``, else ConfigError naming the option and the choices
    (``where``: an optional suffix, e.g. " in a replay")."""
    choices = list(allowed)
    if value not in choices:
        raise ConfigError(option, value, f"must be one of {choices}{where}")
    return value


def check_sample_period(dt_s: Any, file: str | Path, key: str = "dt_s") -> float:
    """``dt_s`` within :data:`SAMPLE_PERIOD_RANGE_S`, else ConfigError naming file, key, range."""
    return check_number(dt_s, file, key, *SAMPLE_PERIOD_RANGE_S)
