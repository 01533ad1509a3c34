"""Configuration errors and YAML reading shared by every package (no ROS).

:class:`ConfigError` is what every bad configuration value raises: it names the file, the key
and what is allowed. :func:`read_yaml_file` turns every way a YAML file can fail into one.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import yaml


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


def read_yaml_file(file: Path) -> Any:
    """Parse a YAML file; every way it can fail (missing, unreadable, not UTF-8, bad YAML) is a ConfigError."""
    try:
        return yaml.safe_load(file.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(file, "(file)", "not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(file, "(file)", f"cannot be read as UTF-8 text: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(file, "(file)", f"invalid YAML: {exc}") from None


def finite_float(value: Any, file: str | Path, key: str, allowed: str) -> float:
    """float(value) for an int/float that fits a finite double, else a ConfigError (huge YAML ints overflow)."""
    try:
        x = float(value)
    except (OverflowError, TypeError, ValueError):
        raise ConfigError(file, key, f"must be {allowed}, got {value!r}") from None
    if not math.isfinite(x):
        raise ConfigError(file, key, f"must be {allowed}, got {value!r}")
    return x
