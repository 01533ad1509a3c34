"""Write an identified plant.yaml: the project's format (config/plant.yaml) with provenance.

The file holds the base configuration's sections with the ``model`` coefficients replaced by
the identified ones (those not identified keep the base value, marked so with the reason) and,
when the data show it, the valve rate limit. Comments name the source files, window, tag map,
method, fit quality and the held-back validation. The written file is read back through
:func:`hrsg_plant_sim.model.load_model_config` before it is moved into place.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from hrsg_identify.identifiability import IDENT_HALF_WIDTH, PRIOR_HALF_WIDTH
from hrsg_identify.pipeline import Identification
from hrsg_plant_sim.model import ModelConfig, load_model_config

_UNITS = {"K1": "H/Cp, K*(kg/s steam)/(kg/s fuel)", "K2": "1/(rho_s V_s), 1/kg",
          "K3": "1/m_out, 1/kg", "m_in_kg": "paper's m_in, kg"}


def _coefficient_lines(ident: Identification) -> list[str]:
    out = ["model:"]
    for k in ("K1", "K2", "K3", "m_in_kg"):
        v = getattr(ident.params, k)
        if k in ident.fit.free:
            lo, hi = ident.fit.ci95[k]
            note = f"identified, 95 % CI [{lo:.6g}, {hi:.6g}]"
        else:
            reason = ident.not_identified.get(k, "fixed").replace("\n", " ").removeprefix(
                "not identifiable from this record: ")
            note = f"NOT IDENTIFIABLE from this record, base value kept ({reason})"
        out.append(f"  {k}: {v!r}   # {_UNITS[k]}; {note}")
    return out


def plant_yaml_text(ident: Identification, base_file: str) -> str:
    """The text of the identified plant.yaml."""
    rec, base, fit, val = ident.record, ident.base, ident.fit, ident.validation
    vf = ident.valve
    rate = (float(f"{vf.rate_limit_kg_s2:.6g}") if vf.rate_limit_kg_s2 is not None
            else base.valve.rate_limit_kg_s2)
    fit_s = sum(b - a for a, b in ident.fit_ranges) * rec.dt_s
    val_s = sum(b - a for a, b in ident.validation_ranges) * rec.dt_s
    head = [
        "# Plant model identified by `hrsg identify` from historian data (paper eq. 1-2).",
        f"# Source files: {', '.join(rec.files)}",
        f"# Tag map: {ident.tags_file}; {rec.window}: {rec.stretch(0, rec.n - 1)}",
        f"# Base configuration (sections and unidentified values): {base_file}",
        "# Method: simulation-error least squares of eq. 2 (plant RK4 integrator) on x1"
        + (" and x2 (x2_c)" if rec.x2_c is not None else "")
        + f", {fit_s:.0f} s in {len(ident.fit_ranges)} stretches; 95 % CIs: HAC sandwich over"
          f" {ident.block_s:.0f}-s blocks plus the prior (+-{100 * PRIOR_HALF_WIDTH:.0f} %) of"
          f" held coefficients; identified = every eigen-direction within"
          f" +-{100 * IDENT_HALF_WIDTH:.0f} % (docs/identify.md).",
        f"# Fit: x1 RMSE {fit.rmse_x1_c:.3f} degC"
        + (f", x2 RMSE {fit.rmse_x2_c:.3f} degC" if fit.rmse_x2_c is not None else "")
        + f"; held-back validation ({val_s:.0f} s): x1 RMSE {val.rmse_x1_c:.3f} degC "
          f"(base model {val.rmse_x1_base_c:.3f} degC).",
        f"# Valve: {vf.summary}.",
        "# Valve rate limit: " + (f"{rate:.4g} kg/s^2 shown by the data (largest command rate)."
                                   if vf.rate_limit_kg_s2 is not None else
                                   "not shown by the data; base value kept."),
        "# Range u_max, nominal disturbances, setpoint, integrator: base values (the valve range"
        " converts % tags to kg/s).",
    ]
    n = base.nominal
    body = _coefficient_lines(ident) + [
        "nominal_disturbances:",
        *(f"  {k}: {getattr(n, k)!r}" for k in ("d1", "d2", "d3", "d4", "d5", "d6", "d7")),
        "valve:",
        f"  u_max_kg_s: {base.valve.u_max_kg_s!r}",
        f"  rate_limit_kg_s2: {rate!r}",
        f"  position_noise_kg_s: {base.valve.position_noise_kg_s!r}",
        f"setpoint_c: {base.setpoint_c!r}",
        "integrator:",
        f"  substeps: {base.substeps}",
    ]
    return "\n".join(head + body) + "\n"


def write_plant_yaml(ident: Identification, path: str | Path, base_file: str) -> ModelConfig:
    """Write, check by reading back (ConfigError on failure, nothing left), move into place."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".plant-", suffix=".yaml", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(plant_yaml_text(ident, base_file))
        cfg = load_model_config(tmp)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return cfg
