"""The plant-fidelity sections of a scenario: ``actuator``, ``sensor`` and ``plant``.

Each is optional and defaults to the ideal plant (today's 2-state model, ideal valve and
transmitter). :func:`read_fidelity` checks a scenario's sections against the ranges below and
returns the specs the plant core (:mod:`hrsg_plant_sim.instruments`, :mod:`hrsg_plant_sim.lumped`)
runs; docs/method-notes.md "Plant fidelity" has the models and their sources.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hrsg_core.config import ConfigError, check_mapping, check_number
from hrsg_plant_sim.instruments import ActuatorSpec, SensorSpec

#: Plant models of the ``plant.model`` key.
PLANT_MODELS = ("two_state", "lumped")
#: Allowed range of each fidelity key (units in the key's name: % of valve range, s, degC).
ACTUATOR_RANGES: dict[str, tuple[float, float]] = {
    "stiction_s_pct": (0.0, 25.0), "stiction_j_pct": (0.0, 25.0), "deadband_pct": (0.0, 25.0),
    "lag_s": (0.0, 120.0), "resolution_pct": (0.0, 10.0)}
SENSOR_RANGES: dict[str, tuple[float, float]] = {"x1_lag_s": (0.0, 600.0),
                                                 "x1_resolution_c": (0.0, 10.0),
                                                 "x1_drift_c_per_s": (-1.0, 1.0),
                                                 "x1_drift_from_s": (0.0, 1e7),
                                                 "x1_frozen_from_s": (0.0, 1e7),
                                                 "x2_lag_s": (0.0, 600.0),
                                                 "x2_resolution_c": (0.0, 10.0)}
#: The ``sensor`` key that gives the plant an attemperator-outlet (x2) transmitter (a boolean).
SENSOR_X2_MEASURED = "x2_measured"
LUMPS_RANGE = (1, 50)
TRANSPORT_DELAY_RANGE_S = (0.0, 600.0)


@dataclass(frozen=True)
class PlantSpec:
    """Scenario ``plant`` section: the plant model, its cells, the spray's transport delay."""

    model: str = "two_state"
    lumps: int = 0                 # cells of the lumped superheater (0 with two_state)
    transport_delay_s: float = 0.0

    @property
    def ideal(self) -> bool:
        return self.model == "two_state" and self.transport_delay_s == 0.0


def read_fidelity(raw: Mapping[str, Any], file: Path) -> tuple[ActuatorSpec, SensorSpec, PlantSpec]:
    """The ``actuator``, ``sensor`` and ``plant`` sections (each optional, default ideal)."""
    actuator = ActuatorSpec()
    if raw.get("actuator") is not None:
        sec = check_mapping(raw["actuator"], file, "actuator", ACTUATOR_RANGES)
        actuator = ActuatorSpec(**{k: check_number(v, file, f"actuator.{k}", *ACTUATOR_RANGES[k])
                                   for k, v in sec.items()})
        if actuator.stiction_j_pct > 0.0 and actuator.stiction_s_pct == 0.0:
            raise ConfigError(file, "actuator.stiction_j_pct",
                              f"{actuator.stiction_j_pct} needs stiction_s_pct > 0 (the slip "
                              "jump J of the S/J model belongs to a stickband S)")
    sensor = SensorSpec()
    if raw.get("sensor") is not None:
        sec = dict(check_mapping(raw["sensor"], file, "sensor",
                                 (*SENSOR_RANGES, SENSOR_X2_MEASURED)))
        measured = sec.pop(SENSOR_X2_MEASURED, False)
        if not isinstance(measured, bool):
            raise ConfigError(file, f"sensor.{SENSOR_X2_MEASURED}",
                              f"must be true or false, got {measured!r}")
        values = {k: check_number(v, file, f"sensor.{k}", *SENSOR_RANGES[k])
                  for k, v in sec.items()}
        if "x1_drift_from_s" in values and "x1_drift_c_per_s" not in values:
            raise ConfigError(file, "sensor.x1_drift_from_s",
                              "only with sensor.x1_drift_c_per_s (the drift's rate, degC/s)")
        for k in ("x2_lag_s", "x2_resolution_c"):
            if k in values and not measured:
                raise ConfigError(file, f"sensor.{k}", f"only with sensor.{SENSOR_X2_MEASURED}: "
                                  "true (a plant without an x2 transmitter has no x2 element)")
        sensor = SensorSpec(x2_measured=measured, **values)
    plant = PlantSpec()
    if raw.get("plant") is not None:
        sec = check_mapping(raw["plant"], file, "plant", ("model", "lumps", "transport_delay_s"))
        model = sec.get("model", "two_state")
        if model not in PLANT_MODELS:
            raise ConfigError(file, "plant.model",
                              f"must be one of {list(PLANT_MODELS)}, got {model!r}")
        lumps = 0
        if model == "lumped":
            if "lumps" not in sec:
                raise ConfigError(file, "plant.lumps",
                                  "missing (model: lumped needs the number of cells, an integer "
                                  f"in [{LUMPS_RANGE[0]}, {LUMPS_RANGE[1]}])")
            v = sec["lumps"]
            if (isinstance(v, bool) or not isinstance(v, (int, float))
                    or (isinstance(v, float) and not v.is_integer())):
                raise ConfigError(file, "plant.lumps", f"must be an integer in "
                                  f"[{LUMPS_RANGE[0]}, {LUMPS_RANGE[1]}], got {v!r}")
            lumps = int(check_number(v, file, "plant.lumps", *LUMPS_RANGE))
        elif "lumps" in sec:
            raise ConfigError(file, "plant.lumps", "only with plant.model: lumped "
                              "(model two_state has no cells)")
        delay = check_number(sec.get("transport_delay_s", 0.0), file, "plant.transport_delay_s",
                             *TRANSPORT_DELAY_RANGE_S)
        plant = PlantSpec(model=model, lumps=lumps, transport_delay_s=delay)
    return actuator, sensor, plant
