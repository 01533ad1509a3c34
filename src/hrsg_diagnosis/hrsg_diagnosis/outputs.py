"""Files of an offline diagnosis: one PNG, one markdown summary, one JSON.

:func:`write_outputs` writes ``diagnosis.png`` (class timeline with levels, phi_hat and the leak
with +-2 std bands, outlet and command), ``diagnosis.md`` (verdict, forecast, episodes, where
the diagnosis could not judge) and ``diagnosis.json`` (:meth:`Timeline.summary` plus the source
description and the forecast) into an existing directory. Headless (matplotlib Agg).
Both also carry the recording's valve duty (:func:`valve_duty`: command reversals and full
strokes per hour, time at the stroke rate, hrsg_core.metrics) and Hägglund's oscillation index
of the measured outlet error, so a site sees its own valve's duty from its historian.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hrsg_core.duty import OscillationDetector, ValveLike, command_duty
from hrsg_core.health import Level
from hrsg_diagnosis import wording
from hrsg_diagnosis.isolation import CLASSES
from hrsg_diagnosis.timeline import Timeline, json_value
from hrsg_diagnosis.trend import Forecast
from hrsg_plant_sim.model import load_model_config

_COLOURS = {"healthy": "#4caf50", "loss_of_effectiveness": "#ff9800",
            "passing_valve": "#2196f3", "stuck": "#9c27b0", "sensor_fault_x1": "#f44336",
            "unknown": "#9e9e9e", "model_mismatch": "#795548", "stiction": "#009688"}


def forecast_dict(f: Forecast) -> dict[str, Any]:
    """The forecast as JSON-ready numbers."""
    return {k: json_value(float(getattr(f, k))) for k in
            ("value", "rate_per_h", "rate_std_per_h", "threshold", "hours_to_threshold",
             "hours_low", "hours_high")} | {"n_points": f.n_points}


def valve_duty(tl: Timeline, dt_s: float, valve: ValveLike) -> dict[str, Any]:
    """Duty of the recorded command (:func:`hrsg_core.duty.command_duty`) and the
    oscillation index of the measured x1 - setpoint (:class:`OscillationDetector`), over every
    sample of the timeline (samples after a gap follow the one before it)."""
    e = np.asarray(tl.x1_c, dtype=float) - np.asarray(tl.x1_ref_c, dtype=float)
    return (command_duty(tl.u_kg_s, dt_s, valve.u_max_kg_s, valve.rate_limit_kg_s2)
            | OscillationDetector(dt_s).update(e).result())


def _duty_lines(d: dict[str, Any]) -> list[str]:
    def f(key: str, fmt: str, scale: float = 1.0) -> str:
        v = d.get(key)
        return "—" if v is None else format(scale * v, fmt)
    return ["## Valve duty", "",
            f"- {f('valve_reversals_per_h', '.0f')} command reversals per hour (turns larger "
            f"than {f('valve_reversal_resolution_kg_s', '.3g')} kg/s, 0.1 % of the range), "
            f"{f('valve_strokes_per_h', '.2f')} full strokes per hour, "
            f"{f('frac_at_rate_limit', '.1f', 100.0)} % of the steps at the stroke rate",
            f"- oscillation index of the outlet (Hägglund, > 10: oscillating): "
            f"{f('x1_osc_index', '.2f')}", ""]


def stiction_lines(st: dict[str, Any]) -> list[str]:
    """The stiction section of the maintenance summary (:meth:`Timeline.stiction_summary`)."""
    lines = ["## Valve stiction (S/J, curve fit of the valve response on the command)", ""]
    if not st.get("samples_seen"):
        return lines + ["No stiction seen (or no window the fit could judge: it needs the valve "
                        "position tag and command reversals larger than S)."]
    return lines + [
        f"- seen on {st['samples_seen']} samples from {st['t_first_s']:.0f} s: S = "
        f"{st['s_pct']:.2f} +- {2 * st['s_std_pct']:.2f} % of range (deadband + stickband), "
        f"J = {st['j_pct']:.2f} % (slip jump), median confidence {st['confidence']:.2f}",
        "- " + wording.stiction_text(st["s_pct"], st["j_pct"])]


def _hours(h: float) -> str:
    if math.isnan(h):
        return "n/a"
    return "not approaching" if math.isinf(h) else f"{h:.1f} h"


def _pm(std: float) -> str:
    """Two standard deviations, or '(not seen)' for an unbounded one."""
    return f"{2 * std:.3f}" if math.isfinite(std) else "(not seen)"


def plot(tl: Timeline, path: Path, title: str) -> None:
    """The one figure a maintenance engineer reads (module docstring)."""
    import matplotlib  # lazy: matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib

    t_h = tl.column("t_s") / 3600.0
    fig, ax = plt.subplots(3, 1, figsize=(11, 8), sharex=True,
                           gridspec_kw={"height_ratios": [1, 2, 2]})
    judged = tl.judged()
    classes = tl.classes()
    levels = tl.column("level")
    for i, cls in enumerate(CLASSES):
        sel = judged & np.array([c == cls for c in classes])
        if sel.any():
            ax[0].scatter(t_h[sel], np.full(sel.sum(), i), s=4, c=_COLOURS[cls], marker="s")
    bad = judged & (levels >= Level.WARN)
    ax[0].scatter(t_h[bad], np.full(bad.sum(), -2), s=3,
                  c=["#f44336" if v >= Level.ERROR else "#ffc107" for v in levels[bad]])
    ax[0].scatter(t_h[~judged], np.full((~judged).sum(), -1), s=3, c="k")
    ax[0].set_yticks(range(-2, len(CLASSES)), ["level", "not judged"] + list(CLASSES),
                     fontsize=7)
    ax[0].set_ylim(-2.5, len(CLASSES) - 0.5)
    ax[0].set_title(title, fontsize=9)
    v, s = tl.column("phi_hat"), tl.column("phi_std")
    ax[1].plot(t_h, v, color="tab:orange", lw=1)
    ax[1].fill_between(t_h, v - 2 * s, v + 2 * s, color="tab:orange", alpha=0.2)
    ax[1].set_ylabel("phi_hat (orange, +-2 std)")
    ax[1].set_ylim(-0.5, 1.2)
    axl = ax[1].twinx()
    lk, ls = tl.column("leak_hat_kg_s"), tl.column("leak_std_kg_s")
    axl.plot(t_h, lk, color="tab:blue", lw=1)
    axl.fill_between(t_h, lk - 2 * ls, lk + 2 * ls, color="tab:blue", alpha=0.15)
    axl.set_ylabel("leak_hat, kg/s (blue)")
    ax[2].plot(t_h, tl.x1_c, lw=0.8, label="x1 measured, degC")
    ax[2].plot(t_h, tl.x1_ref_c, "k--", lw=0.8, label="setpoint")
    ax[2].set_ylabel("degC")
    axu = ax[2].twinx()
    axu.plot(t_h, tl.u_kg_s, color="tab:green", lw=0.8)
    axu.set_ylabel("command, kg/s (green)")
    ax[2].legend(loc="upper left", fontsize=7)
    ax[2].set_xlabel("time, h")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown(tl: Timeline, source: str, forecast: Forecast, dt_s: float,
             skipped: list[dict[str, Any]], duty: dict[str, Any] | None = None) -> str:
    """The summary an operator or maintenance planner reads."""
    last = tl.records[-1]
    lines = [f"# Valve and sensor diagnosis: {source}", "",
             f"**Now ({last.t_s:.0f} s):** {last.fault_class} "
             f"(confidence {last.class_confidence:.2f}, level {Level(last.level).name}): "
             f"{last.message}", "",
             f"- phi_hat {last.phi_hat:.3f} +- {_pm(last.phi_std)} (confidence "
             f"{last.phi_confidence:.2f}); leak {last.leak_hat_kg_s:.3f} +- "
             f"{_pm(last.leak_std_kg_s)} kg/s (confidence {last.leak_confidence:.2f})",
             f"- trend {forecast.rate_per_h:.4g} +- {forecast.rate_std_per_h:.2g} per h over "
             f"{forecast.n_points} points; time to the maintenance threshold "
             f"({forecast.threshold:g}): {_hours(forecast.hours_to_threshold)} (band "
             f"{_hours(forecast.hours_low)} .. {_hours(forecast.hours_high)})", "",
             "## Timeline", "", "| class | worst level | from, s | to, s | last message |",
             "|---|---|---|---|---|"]
    for e in tl.episodes():
        lines.append(f"| {e.fault_class} | {Level(e.level).name} | {e.t_start_s:.0f} | "
                     f"{e.t_end_s:.0f} | {e.message} |")
    lines += [""] + stiction_lines(tl.stiction_summary())
    spans = tl.unjudged_spans(dt_s)
    lines += ["", "## Where the diagnosis could not judge", ""]
    if not spans and not skipped:
        lines.append("Nowhere after start-up.")
    for a, b, kind in spans:
        lines.append(f"- {a:.0f} .. {b:.0f} s: " + (
            "gap in the record (no valid samples)" if kind == "gap" else
            "not judged: the windows refill after start-up, a gap or a rejected sample"))
    if skipped:
        lines.append(f"- {len(skipped)} source samples skipped by the validator, first: "
                     + "; ".join(f"{s['t_s']:.0f} s {s['reason']}" for s in skipped[:5]))
    if duty is not None:
        lines += [""] + _duty_lines(duty)
    lines += ["", "![diagnosis](diagnosis.png)", ""]
    return "\n".join(lines)


def write_outputs(tl: Timeline, out: Path, source: str, forecast: Forecast, dt_s: float,
                  skipped: list[dict[str, Any]], valve: ValveLike | None = None) -> list[Path]:
    """Write the three files into ``out`` (an existing directory); their paths. ``valve``:
    range and stroke rate for the duty (default config/plant.yaml's valve)."""
    if valve is None:
        valve = load_model_config().valve
    png, md, js = out / "diagnosis.png", out / "diagnosis.md", out / "diagnosis.json"
    duty = valve_duty(tl, dt_s, valve)
    plot(tl, png, f"{source}: class timeline, level (amber WARN, red ERROR)")
    md.write_text(markdown(tl, source, forecast, dt_s, skipped, duty))
    summary = tl.summary(dt_s) | {"source": source, "forecast": forecast_dict(forecast),
                                  "skipped_samples": [{k: json_value(v) for k, v in s.items()}
                                                      for s in skipped],
                                  "valve_duty": duty}
    js.write_text(json.dumps(summary, indent=2, allow_nan=False, default=json_value))
    return [png, md, js]
