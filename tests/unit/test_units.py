"""The one unit table (hrsg_core.units) behind the historian and the OPC UA tag maps."""
from __future__ import annotations

import pytest
import yaml

from hrsg_core import units
from hrsg_core.config import ConfigError
from hrsg_core.paths import config_path
from hrsg_dcs_gateway.tagmap import parse_opcua_tag_map
from hrsg_historian.dcs_tags import normalize_unit, unit_conversion

U_MAX = 8.0


def _opcua_with(tag: str, unit: str) -> float:
    """36 raw of ``tag`` in ``unit``, converted by the OPC UA tag map."""
    doc = yaml.safe_load(config_path("dcs_opcua.yaml").read_text())
    doc["measurements"][tag]["unit"] = unit
    doc["measurements"][tag].pop("range", None)
    spec = next(s for s in parse_opcua_tag_map(doc, "x.yaml", U_MAX).measurements.values()
                if s.tag == tag)
    return spec.to_ours(36.0)


@pytest.mark.parametrize("tag, signal, unit", [
    ("TI-501", "x1_c", "degF"), ("TI-501", "x1_c", "K"), ("TI-501", "x1_c", "deg F"),
    ("FI-101", "d1", "t/h"), ("FI-101", "d1", "lb/h"), ("FI-101", "d1", "klb/h"),
    ("TI-401.ROC", "d6", "degC/min"), ("FC-601.OUT", "u_cmd_kg_s", "%"),
])
def test_both_tag_maps_convert_alike(tag: str, signal: str, unit: str) -> None:
    factor, offset = unit_conversion(unit, signal, U_MAX)
    assert _opcua_with(tag, unit) == pytest.approx(36.0 * factor + offset)


def test_conversions_and_normalisation() -> None:
    assert units.unit_conversion("degF", "x1_c", "temperature") == pytest.approx(
        (5.0 / 9.0, -32.0 * 5.0 / 9.0))
    assert units.unit_conversion("%", "u", "mass_flow", U_MAX) == (0.08, 0.0)
    assert units.unit_conversion("%", "aux:x", None, U_MAX) == (1.0, 0.0)
    assert units.unit_conversion("", "phi_hat", "dimensionless") == (1.0, 0.0)
    assert normalize_unit(" Deg  C ") == "degc" and normalize_unit("K * kg / s") == "k*kg/s"
    assert units.unit_quantity("kPa") == "pressure"
    assert "" not in units.known_units() and "degc" in units.known_units()


def test_errors_say_why() -> None:
    with pytest.raises(ValueError, match=r"unknown unit 'furlongs' \(known: \["):
        unit_conversion("furlongs", "x1_c", U_MAX)
    with pytest.raises(ValueError, match=r"unit 't/h' \(mass_flow\) does not fit signal x1_c"):
        unit_conversion("t/h", "x1_c", U_MAX)
    with pytest.raises(ValueError, match="does not fit signal d1"):     # % is of a valve only
        unit_conversion("%", "d1", U_MAX)
    doc = yaml.safe_load(config_path("dcs_opcua.yaml").read_text())
    doc["measurements"]["TI-501"]["unit"] = "furlongs"
    with pytest.raises(ConfigError, match="unknown unit 'furlongs'") as err:
        parse_opcua_tag_map(doc, "x.yaml", U_MAX)
    assert err.value.key == "measurements.TI-501.unit"
    doc["measurements"]["TI-501"]["unit"] = ""
    with pytest.raises(ConfigError, match=r"unit '' \(dimensionless\) does not fit signal x1_c"):
        parse_opcua_tag_map(doc, "x.yaml", U_MAX)
