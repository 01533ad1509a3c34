"""The replay's analysis: phi_true from the valve, phi_hat against it, the shadow command
against the DCS's, and the replay's trace.csv and metrics.json document.

Definitions (phi_true, lag, time to within, end state, shadow pairing): docs/method-notes.md.
"""
from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from hrsg_bags.provenance import data_kind
from hrsg_core.duty import ValveLike, command_duty
from hrsg_core.names import TOPIC_FAULT, TOPIC_STATE
from hrsg_core.trace import COLUMNS, Trace, TraceBuilder
from hrsg_harness.closed_loop import percentiles_us
from hrsg_replay.inprocess import ReplayResult
from hrsg_replay.plan import CONTROLLER, OBSERVER, PINN
from hrsg_replay.regression import Comparison, compare_with_recording

#: phi_true only where u_cmd >= this fraction of the valve range.
PHI_TRUE_U_MIN_FRAC = 0.10
#: Centred running-median window of phi_true, s, and the usable ratios it needs.
PHI_TRUE_WINDOW_S = 60.0
PHI_TRUE_MIN_POINTS = 20
#: |phi_hat - phi_true| tolerance, and how long it must hold (also the end-state window), s.
PHI_TOL = 0.05
PHI_HOLD_S = 60.0
#: Lag search range, s, and the phi_true spread below which no lag is reported.
LAG_MAX_S = 600.0
LAG_MIN_STD = 0.02
#: Shadow "same as the DCS" tolerance, fraction of the valve range.
SHADOW_TOL_FRAC = 0.005

#: Columns a replay trace adds after :data:`hrsg_core.trace.COLUMNS`.
REPLAY_COLUMNS: tuple[str, ...] = ("source_index", "u_rec_kg_s", "phi_true_raw", "phi_true",
                                   "phi_true_usable")


def phi_true_series(t_s: np.ndarray, u_cmd_kg_s: np.ndarray, valve_pos_kg_s: np.ndarray,
                    valve_pos_valid: np.ndarray, u_max_kg_s: float, *,
                    u_min_frac: float = PHI_TRUE_U_MIN_FRAC, window_s: float = PHI_TRUE_WINDOW_S,
                    min_points: int = PHI_TRUE_MIN_POINTS
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(raw ratio, robust smoothed phi_true, usable mask).

    ``raw = 1 - valve_pos/u_cmd`` where ``u_cmd >= u_min_frac * u_max`` and the position is
    valid (NaN elsewhere); ``smooth`` = centred running median of ``raw`` over ``window_s``,
    where the sample is usable and >= ``min_points`` usable ratios are in the window.
    """
    t = np.asarray(t_s, dtype=float)
    u = np.asarray(u_cmd_kg_s, dtype=float)
    pos = np.asarray(valve_pos_kg_s, dtype=float)
    ok = np.asarray(valve_pos_valid, dtype=bool) & np.isfinite(pos) & np.isfinite(u) & \
        (u >= u_min_frac * u_max_kg_s)
    raw = np.full(t.shape, np.nan)
    raw[ok] = 1.0 - pos[ok] / u[ok]
    smooth = np.full(t.shape, np.nan)
    half = 0.5 * window_s
    lo = np.searchsorted(t, t - half, side="left")
    hi = np.searchsorted(t, t + half, side="right")
    csum = np.concatenate(([0], np.cumsum(ok)))
    for i in np.flatnonzero(ok):
        a, b = lo[i], hi[i]
        if csum[b] - csum[a] >= min_points:
            seg = raw[a:b]
            smooth[i] = float(np.median(seg[np.isfinite(seg)]))
    return raw, smooth, np.isfinite(smooth)


def build_trace(result: ReplayResult) -> Trace:
    """trace.csv of a replay: the columns of ``hrsg sim`` where they exist, plus
    :data:`REPLAY_COLUMNS`.

    ``u_cmd_kg_s`` (row k) is the DCS's command for [t_k, t_k+1) (``u_cmd`` of sample k+1,
    NaN on the last row and before a gap); the recommendation is ``u_rec_kg_s`` and the
    command-derived columns ``v_unclamped_kg_s``, ``phi_hat_used``, ``mode``, ``saturated`` are
    the recommendation's. Truth columns only where the recording has /hrsg/truth; ``x1_ref_c``
    is the controller's setpoint when it does not.
    """
    n = result.n_samples
    b = TraceBuilder(n)
    for i, s in enumerate(result.samples):
        b.record_measurement(s.meas)
        if s.truth is not None:
            b.record_truth(s.truth)
        st, fa = result.states[i], result.faults[i]
        if st is not None:
            b.record_state(st)
        if fa is not None:
            b.record_fault(fa)
        rec = result.recommendations[i] if result.recommendations is not None else None
        if rec is not None:
            b.record_command(rec)
    closing = result.source.closing_truth()
    if closing is not None and closing.sample_index == n:
        b.record_truth(closing)
    tr = b.build()
    data = dict(tr.data)
    u_next = data["u_meas_cmd_kg_s"][1:]
    contiguous = np.isclose(np.diff(data["t_s"]), data_dt(result), rtol=1e-6, atol=1e-9)
    dcs = np.full(n, np.nan)
    if n > 1:
        dcs[:-1] = np.where(contiguous, u_next, np.nan)
    data["u_rec_kg_s"] = data["u_cmd_kg_s"].copy()
    data["u_cmd_kg_s"] = dcs
    if not any(s.truth is not None for s in result.samples):
        data["x1_ref_c"] = np.asarray(result.reference_c, dtype=float)
    data["source_index"] = np.array([s.source_index for s in result.samples], dtype=np.int64)
    raw, smooth, usable = phi_true_series(data["t_s"], data["u_meas_cmd_kg_s"],
                                          data["valve_pos_kg_s"], data["valve_pos_valid"],
                                          result.model_cfg.valve.u_max_kg_s)
    data["phi_true_raw"], data["phi_true"], data["phi_true_usable"] = raw, smooth, usable
    return Trace(data=data, columns=COLUMNS + REPLAY_COLUMNS)


def data_dt(result: ReplayResult) -> float:
    return float(result.source.dt_s)


def _rmse(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def lag_minimising_rmse(t_s: np.ndarray, est: np.ndarray, ref: np.ndarray, dt_s: float,
                        max_lag_s: float = LAG_MAX_S) -> tuple[float | None, float | None]:
    """The shift tau in [0, max_lag_s] minimising RMSE(est(t) - ref(t - tau)) and that RMSE.

    Uses sample shifts (uniform ``t_s`` assumed; a replay with gaps shifts by samples). Only
    shifts that keep at least half of the usable pairs count. None when ``ref`` does not vary
    (std < LAG_MIN_STD over its usable samples) or the best shift is the end of the range
    (no minimum inside it: no meaningful lag).
    """
    ok = np.isfinite(ref) & np.isfinite(est)
    if ok.sum() < 10 or float(np.nanstd(ref[ok])) < LAG_MIN_STD:
        return None, None
    best: tuple[float, float] | None = None
    n0 = ok.sum()
    for j in range(0, int(max_lag_s / dt_s) + 1):
        a = est[j:]
        r = ref[:len(ref) - j] if j else ref
        m = np.isfinite(a) & np.isfinite(r)
        if m.sum() < 0.5 * n0:
            break
        e = float(np.sqrt(np.mean((a[m] - r[m]) ** 2)))
        if best is None or e < best[1] - 1e-15:
            best = (j * dt_s, e)
    if best is None or best[0] >= max_lag_s:
        return None, None          # no minimum inside the search range: no meaningful lag
    return best[0], best[1]


def time_to_within(t_s: np.ndarray, est: np.ndarray, ref: np.ndarray, *, tol: float = PHI_TOL,
                   hold_s: float = PHI_HOLD_S) -> dict[str, Any]:
    """Event = first usable t where ``ref`` leaves its initial median (first 120 s of usable
    samples) by more than ``tol``; then the time until |est - ref| <= tol on every usable
    sample for ``hold_s``. Values None when there is no event / it never settles."""
    ok = np.isfinite(ref) & np.isfinite(est)
    out: dict[str, Any] = {"t_event_s": None, "time_to_within_s": None, "tol": tol,
                           "hold_s": hold_s, "status": "no_event"}
    if ok.sum() < 2:
        return out
    t_ok = t_s[ok]
    base_mask = ok & (t_s <= t_ok[0] + 120.0)
    base = float(np.median(ref[base_mask]))
    dep = np.flatnonzero(ok & (np.abs(ref - base) > tol))
    if dep.size == 0:
        return out
    i_ev = int(dep[0])
    t_ev = float(t_s[i_ev])
    out["t_event_s"] = t_ev
    out["status"] = "not_within"
    err_ok = ok & (np.abs(est - ref) <= tol)
    bad = np.concatenate(([0], np.cumsum(ok & ~err_ok)))
    t_last = float(t_s[ok][-1])
    for i in np.flatnonzero(err_ok & (t_s >= t_ev)):
        if t_s[i] + hold_s > t_last:
            break
        j = int(np.searchsorted(t_s, t_s[i] + hold_s, side="right"))
        if bad[j] - bad[i] == 0:
            out["time_to_within_s"] = float(t_s[i] - t_ev)
            out["status"] = "within"
            break
    return out


def end_error(t_s: np.ndarray, est: np.ndarray, ref: np.ndarray, *,
              window_s: float = PHI_HOLD_S, tol: float = PHI_TOL) -> dict[str, Any]:
    """``est - ref`` over the last ``window_s`` of usable samples: ``end_mean_err``,
    ``end_max_abs_err``, ``within_at_end`` (max |err| <= ``tol``); values None without samples."""
    ok = np.isfinite(ref) & np.isfinite(est)
    out: dict[str, Any] = {"end_window_s": window_s, "end_mean_err": None,
                           "end_max_abs_err": None, "within_at_end": None}
    if not ok.any():
        return out
    last = ok & (t_s >= float(t_s[ok][-1]) - window_s)
    err = est[last] - ref[last]
    out.update({"end_mean_err": float(err.mean()), "end_max_abs_err": float(np.abs(err).max()),
                "within_at_end": bool(np.abs(err).max() <= tol)})
    return out


def phi_metrics(trace: Trace, ref_col: str, dt_s: float) -> dict[str, Any]:
    """phi_hat against ``trace[ref_col]`` (phi_true or the simulator's phi)."""
    est = trace["phi_hat"]
    ref = trace[ref_col]
    t = trace["t_s"]
    ok = np.isfinite(est) & np.isfinite(ref)
    err = est[ok] - ref[ok]
    lag, rmse_lag = lag_minimising_rmse(t, est, ref, dt_s)
    doc: dict[str, Any] = {
        "reference": ref_col,
        "n_compared": int(ok.sum()),
        "frac_compared": float(ok.sum() / max(1, len(t))),
        "rmse": _rmse(err),
        "bias": float(err.mean()) if err.size else None,
        "max_abs_err": float(np.abs(err).max()) if err.size else None,
        "ref_min": float(ref[ok].min()) if ok.any() else None,
        "ref_max": float(ref[ok].max()) if ok.any() else None,
        "lag_s": lag, "rmse_at_lag": rmse_lag,
    }
    doc.update(time_to_within(t, est, ref))
    doc.update(end_error(t, est, ref))
    return doc


def shadow_metrics(trace: Trace, u_max_kg_s: float,
                   tol_frac: float = SHADOW_TOL_FRAC) -> dict[str, Any]:
    """Recommendation (``u_rec_kg_s``) against the DCS command of the same interval
    (``u_cmd_kg_s``): differences in kg/s, correlation, fractions more / less / same spray."""
    rec, dcs = trace["u_rec_kg_s"], trace["u_cmd_kg_s"]
    ok = np.isfinite(rec) & np.isfinite(dcs)
    tol = tol_frac * u_max_kg_s
    doc: dict[str, Any] = {"n_compared": int(ok.sum()), "tolerance_kg_s": tol,
                           "pairing": "recommendation of sample k vs DCS u_cmd of sample k+1 "
                                      "(both for [t_k, t_k+1))"}
    if not ok.any():
        return doc
    d = rec[ok] - dcs[ok]
    corr = None
    if np.std(rec[ok]) > 0 and np.std(dcs[ok]) > 0:
        corr = float(np.corrcoef(rec[ok], dcs[ok])[0, 1])
    doc.update({
        "mean_diff_kg_s": float(d.mean()), "mean_abs_diff_kg_s": float(np.abs(d).mean()),
        "max_abs_diff_kg_s": float(np.abs(d).max()),
        "rms_diff_kg_s": float(np.sqrt(np.mean(d * d))),
        "correlation": corr,
        "frac_more_spray": float((d > tol).mean()), "frac_less_spray": float((d < -tol).mean()),
        "frac_same": float((np.abs(d) <= tol).mean()),
        "mean_rec_kg_s": float(rec[ok].mean()), "mean_dcs_kg_s": float(dcs[ok].mean()),
    })
    return doc


def valve_duty(trace: Trace, dt_s: float, valve: ValveLike) -> dict[str, Any]:
    """Duty (:func:`hrsg_core.duty.command_duty`) of the recorded command (``recorded``:
    the DCS's output over the recording) and, in shadow mode, of the recommendation."""
    out = {"recorded": command_duty(trace["u_cmd_kg_s"], dt_s, valve.u_max_kg_s,
                                    valve.rate_limit_kg_s2)}
    rec = trace["u_rec_kg_s"] if "u_rec_kg_s" in trace.columns else None
    if rec is not None and np.isfinite(rec).any():
        out["recommendation"] = command_duty(rec, dt_s, valve.u_max_kg_s,
                                             valve.rate_limit_kg_s2)
    return out


def replay_metrics(result: ReplayResult, trace: Trace | None = None,
                   comparison: Comparison | None = None) -> dict[str, Any]:
    """The replay's metrics.json document (``trace``/``comparison`` computed when not given)."""
    tr = trace if trace is not None else build_trace(result)
    src = result.source
    dt = data_dt(result)
    u_max = result.model_cfg.valve.u_max_kg_s
    doc: dict[str, Any] = {
        "data": data_kind(src.synthetic) + f" — {src.description}",
        "replay": {"runner": result.runner, "source_kind": src.kind,
                   "nodes": list(result.cfg.nodes),
                   "controller": result.cfg.controller if CONTROLLER in result.cfg.nodes else None,
                   "formulation": result.cfg.formulation, "shadow": True,
                   "fed_from_recording": [t for t, f in (
                       (TOPIC_STATE, result.feeds.state_from_recording),
                       (TOPIC_FAULT, result.feeds.fault_from_recording)) if f],
                   "initial_phi_hat": result.feeds.initial_phi_hat,
                   "setpoint": result.setpoint.origin},
        "n_samples": result.n_samples, "dt_s": dt,
        "skipped_samples": len(src.skipped),
        "skipped_by_reason": _count_by(s.reason for s in src.skipped),
        "gaps": [{"after_sample": g.after_index, "t_before_s": g.t_before_s,
                  "t_after_s": g.t_after_s, "missing_samples": g.missing_samples}
                 for g in src.gaps()],
        "wall_s": result.wall_s, "recording_s": result.simulated_s, "rtf": result.rtf,
        "phi_true": {"definition": "1 - valve_pos_kg_s / u_cmd_kg_s (same sample)",
                     "u_min_kg_s": PHI_TRUE_U_MIN_FRAC * u_max,
                     "u_min_frac_of_range": PHI_TRUE_U_MIN_FRAC,
                     "smoothing": f"centred running median over {PHI_TRUE_WINDOW_S:g} s, "
                                  f">= {PHI_TRUE_MIN_POINTS} usable ratios",
                     "frac_usable": float(np.mean(tr["phi_true_usable"])) if len(tr) else 0.0},
    }
    if result.produced(PINN) or result.feeds.fault_from_recording:
        doc["phi_hat_vs_phi_true"] = phi_metrics(tr, "phi_true", dt)
        if np.isfinite(tr["phi"]).any():
            doc["phi_hat_vs_truth"] = phi_metrics(tr, "phi", dt)
    if result.produced(OBSERVER) and np.isfinite(tr["x2_c"]).any():
        e = tr["x2_hat_c"] - tr["x2_c"]
        doc["x2_rmse_c"] = _rmse(e)
    if result.recommendations is not None:
        doc["shadow"] = shadow_metrics(tr, u_max)
    doc["valve_duty"] = valve_duty(tr, dt, result.model_cfg.valve)
    cmp_ = comparison if comparison is not None else compare_with_recording(result)
    if cmp_.compared or cmp_.not_compared:
        doc["regression"] = {"agrees": cmp_.agrees, "identical": cmp_.exact,
                             "tolerance": cmp_.tolerance.describe(),
                             "largest": cmp_.largest_text(),
                             "compared": cmp_.compared, "max_abs_diff": cmp_.max_abs_diff(),
                             "n_differences": len(cmp_.differences),
                             "not_compared": cmp_.not_compared,
                             "first_differences": [d.text() for d in cmp_.differences[:5]]}
    if result.timings_ns is not None:

        doc["timings_us"] = {k: percentiles_us(v) for k, v in result.timings_ns.items()
                             if k == "smo" and result.produced(OBSERVER)
                             or k == "pinn" and result.produced(PINN)
                             or k == "controller" and result.produced(CONTROLLER)}
    if result.graph:
        doc["graph"] = result.graph
    return doc


def _count_by(items: Iterable[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for it in items:
        out[it] = out.get(it, 0) + 1
    return out
