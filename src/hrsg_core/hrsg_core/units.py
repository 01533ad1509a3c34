"""Engineering units of DCS tags: the one table from a tag's unit to our unit of its quantity.

Used by the historian tag map (:mod:`hrsg_historian.dcs_tags`) and the OPC UA tag map
(:mod:`hrsg_dcs_gateway.tagmap`). Our units: degC, kg/s, bar, degC/s, K*kg/s. A unit is looked
up after :func:`normalize_unit` (case, spaces around ``/`` and ``*``, ``deg F``). ``%`` is
``percent_valve``: a share of the valve range, converted to kg/s only for a valve signal (the
caller passes the range). ``""`` (no unit) is a dimensionless value.
"""
from __future__ import annotations

import functools
import re

PERCENT_VALVE = "percent_valve"
DIMENSIONLESS = "dimensionless"

_F_TO_C = (5.0 / 9.0, -32.0 * 5.0 / 9.0)
_T_H = 1000.0 / 3600.0
_LB_H = 0.45359237 / 3600.0
#: normalized unit -> (quantity, factor, offset): value in our unit = raw * factor + offset
UNITS: dict[str, tuple[str, float, float]] = {
    "degc": ("temperature", 1.0, 0.0), "c": ("temperature", 1.0, 0.0),
    "°c": ("temperature", 1.0, 0.0), "deg c": ("temperature", 1.0, 0.0),
    "degf": ("temperature", *_F_TO_C), "f": ("temperature", *_F_TO_C),
    "°f": ("temperature", *_F_TO_C), "deg f": ("temperature", *_F_TO_C),
    "k": ("temperature", 1.0, -273.15),
    "kg/s": ("mass_flow", 1.0, 0.0), "t/h": ("mass_flow", _T_H, 0.0),
    "t/hr": ("mass_flow", _T_H, 0.0), "tph": ("mass_flow", _T_H, 0.0),
    "kg/h": ("mass_flow", 1.0 / 3600.0, 0.0), "kg/hr": ("mass_flow", 1.0 / 3600.0, 0.0),
    "lb/h": ("mass_flow", _LB_H, 0.0), "lb/hr": ("mass_flow", _LB_H, 0.0),
    "klb/h": ("mass_flow", 1000.0 * _LB_H, 0.0),
    "bar": ("pressure", 1.0, 0.0), "kpa": ("pressure", 0.01, 0.0), "mpa": ("pressure", 10.0, 0.0),
    "psi": ("pressure", 0.0689475729, 0.0), "pa": ("pressure", 1e-5, 0.0),
    "%": (PERCENT_VALVE, 1.0, 0.0), "pct": (PERCENT_VALVE, 1.0, 0.0),
    "degc/s": ("temperature_rate", 1.0, 0.0), "k/s": ("temperature_rate", 1.0, 0.0),
    "degf/s": ("temperature_rate", 5.0 / 9.0, 0.0),
    "degc/min": ("temperature_rate", 1.0 / 60.0, 0.0),
    "k*kg/s": ("heat_storage", 1.0, 0.0), "k kg/s": ("heat_storage", 1.0, 0.0),
    "": (DIMENSIONLESS, 1.0, 0.0),
}


def normalize_unit(unit: str) -> str:
    """Lower-case, no spaces around ``/`` and ``*``; ``deg F`` -> ``degf``."""
    u = unit.strip().lower()
    u = re.sub(r"\s*/\s*", "/", u)
    u = re.sub(r"\s*\*\s*", "*", u)
    return re.sub(r"^deg\s+", "deg", u)


def known_units() -> list[str]:
    """The units :data:`UNITS` knows, normalized and sorted (the empty unit not listed)."""
    return sorted(u for u in UNITS if u)


def unit_quantity(unit: str) -> str:
    """The quantity ``unit`` measures (temperature, mass_flow, ...); ValueError if unknown."""
    q = UNITS.get(normalize_unit(unit))
    if q is None:
        raise ValueError(f"unknown unit {unit!r} (known: {known_units()})")
    return q[0]


@functools.lru_cache(maxsize=256)
def unit_conversion(unit: str, signal: str, quantity: str | None,
                    valve_range_kg_s: float | None = None) -> tuple[float, float]:
    """(factor, offset) with ``our value = raw * factor + offset`` for ``signal`` of
    ``quantity`` (None: any quantity, e.g. an aux column) given in ``unit``.

    ``%`` becomes kg/s (``valve_range_kg_s / 100``) when ``valve_range_kg_s`` is given and the
    signal is a mass flow, else it stays a plain percentage. Raises ``ValueError`` saying why:
    unknown unit, or a unit of another quantity than the signal's.
    """
    have = unit_quantity(unit)
    _, factor, offset = UNITS[normalize_unit(unit)]
    if have == PERCENT_VALVE and valve_range_kg_s is not None and quantity == "mass_flow":
        return valve_range_kg_s / 100.0, 0.0
    if quantity is not None and have != quantity:
        raise ValueError(f"unit {unit!r} ({have}) does not fit signal {signal} ({quantity})")
    return factor, offset


#: normalized unit -> UN/CEFACT (UNECE Recommendation 20) common code, as OPC UA's
#: EUInformation.UnitId carries it (namespace http://www.opcfoundation.org/UA/units/un/cefact).
#: Units without a code (K*kg/s) are matched by their display name only.
UNECE_CODES: dict[str, str] = {
    "degc": "CEL", "c": "CEL", "°c": "CEL", "deg c": "CEL",
    "degf": "FAH", "f": "FAH", "°f": "FAH", "deg f": "FAH", "k": "KEL",
    "kg/s": "KGS", "t/h": "E18", "t/hr": "E18", "tph": "E18", "kg/h": "E93", "kg/hr": "E93",
    "lb/h": "4U", "lb/hr": "4U", "bar": "BAR", "kpa": "KPA", "mpa": "MPA", "psi": "PS",
    "pa": "PAL", "%": "P1", "pct": "P1", "degc/s": "H14", "k/s": "F12", "degc/min": "H13",
}
#: the namespace of UNECE UnitIds in OPC UA EUInformation
UNECE_NAMESPACE = "http://www.opcfoundation.org/UA/units/un/cefact"


def unece_unit_id(code: str) -> int:
    """OPC UA UnitId of a UNECE common code: its ASCII bytes as a big-endian integer."""
    return int.from_bytes(code.encode("ascii"), "big")


def unece_code(unit: str) -> str | None:
    """The UNECE common code of ``unit`` (:data:`UNECE_CODES`), None when it has none."""
    return UNECE_CODES.get(normalize_unit(unit))


def unit_of_unece_id(unit_id: int) -> str | None:
    """Our (normalized) unit name for an OPC UA UnitId, None for an id not in the table."""
    for unit, code in UNECE_CODES.items():
        if unece_unit_id(code) == unit_id:
            return unit
    return None


def same_unit(a: str, b: str) -> bool:
    """True when two unit names (either may be unknown) convert the same way (``°C`` =
    ``degC``; ``K*kg/s`` = ``K kg/s``)."""
    ua_, ub = UNITS.get(normalize_unit(a)), UNITS.get(normalize_unit(b))
    return ua_ is not None and ua_ == ub
