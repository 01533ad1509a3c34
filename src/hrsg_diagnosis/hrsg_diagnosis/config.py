"""Parameters of the valve and sensor diagnosis (``hrsg_diagnosis`` in config/diagnosis.yaml).

Windows and times are given in seconds (hours for the trend), so the diagnosis behaves the same
at every sample period of :data:`hrsg_core.config.SAMPLE_PERIOD_RANGE_S`. Values live in
config/diagnosis.yaml only; :func:`load_diagnosis_config` reads and checks them (ConfigError
naming file, key and allowed range).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hrsg_core.params import load_ros_parameters
from hrsg_core.paths import config_path
from hrsg_core.schema import ParamSpec, from_params, param, section, specs

NODE_NAME = "hrsg_diagnosis"
CONFIG_FILE = "diagnosis.yaml"


@dataclass(frozen=True)
class EstimateParams:
    """The two-parameter [phi, leak] estimate (effective spray = (1 - phi) u + leak)."""

    sg_window_s: float = param("Savitzky-Golay window for x1, x1', x1'' (odd number of samples: "
                               "2 round(sg_window_s / (2 dt)) + 1), s", 4.0, 1e4)
    sg_order: int = param("Savitzky-Golay polynomial order (>= 2 for x1'')", 2, 6)
    u_span_max_kg_s: float = param("learn only while max - min spray command over the SG window "
                                   "is at most this (valve rate limit, filter lag), kg/s",
                                   0.0, 1e3)
    u_low_kg_s: float = param("command at or below which the valve counts as closed/low (the "
                              "leak is learned); above it the valve sprays (phi is learned), kg/s",
                              0.0, 1e3)
    forgetting_tau_s: float = param("memory of the RLS: forgetting factor exp(-dt / tau), s",
                                    1.0, 1e7)
    p0: float = param("initial RLS covariance per parameter (P0 = p0 I), in (kg/s)^2 units of "
                      "the normalised regressor", 1e-6, 1e6)
    p_max: float = param("cap of trace(P) / 2 (windup guard while a parameter is unseen)",
                         1e-6, 1e9)
    noise_tau_s: float = param("time constant of the running variance of the RLS prediction "
                               "error (scales the parameter standard deviations), s", 1.0, 1e6)
    change_drift: float = param("CUSUM drift of the change test on the standardised RLS "
                                "prediction error (errors below it in size never add up)",
                                0.0, 100.0)
    change_threshold: float = param("CUSUM level at which a change is declared and the RLS "
                                    "covariance re-opened to p_max", 0.1, 1e6)
    phi_tol: float = param("phi standard deviation at which its confidence is 0.5", 1e-4, 1.0)
    leak_tol_kg_s: float = param("leak standard deviation at which its confidence is 0.5, kg/s",
                                 1e-4, 100.0)


@dataclass(frozen=True)
class SensorParams:
    """Outlet-transmitter (x1) residual tests."""

    window_s: float = param("window of the x1 fit-residual RMS (frozen test), s", 3.0, 1e4)
    noise_tau_s: float = param("time constant of the learned healthy residual RMS, s", 10.0, 1e7)
    frozen_ratio: float = param("frozen if the residual RMS falls below this fraction of the "
                                "learned healthy RMS", 0.0, 1.0)
    min_noise_c: float = param("the frozen test is armed only once the learned healthy RMS is at "
                               "least this, degC", 0.0, 10.0)
    track_window_s: float = param("window of the tracking and command-travel tests (a valve "
                                  "without effect while the measured outlet tracks the "
                                  "setpoint: the transmitter is wrong), s", 10.0, 1e5)
    track_tol_c: float = param("measured |x1 - setpoint| RMS below which the loop 'tracks', "
                               "degC", 0.0, 50.0)
    u_travel_min_kg_s: float = param("command travel (max - min) over the tracking window "
                                     "needed to call the valve ineffective, kg/s", 0.0, 1e3)


@dataclass(frozen=True)
class IsolationParams:
    """Classes, alarm levels and debouncing."""

    min_confidence: float = param("parameter confidence needed before it may raise a class",
                                  0.0, 1.0)
    phi_warn: float = param("phi_hat at or above which loss_of_effectiveness is raised (WARN)",
                            0.0, 1.0)
    stuck_window_s: float = param("window of the response test (does the spray follow the "
                                  "command?), s", 5.0, 1e5)
    stuck_travel_kg_s: float = param("command travel (max - min) over that window needed to "
                                     "judge the response, kg/s", 0.0, 1e3)
    stuck_slope_max: float = param("stuck if the slope of the effective spray on the command "
                                   "over that window is at most this", -1.0, 1.0)
    stuck_confirm_s: float = param("the stuck candidate must persist this long (longer than "
                                   "confirm_s: the transient of a compensated abrupt loss of "
                                   "effectiveness looks alike), s", 0.0, 1e5)
    phi_excess: float = param("phi_hat at or below minus this while spraying: more spray than "
                              "commanded, i.e. a passing valve seen while open", 0.0, 10.0)
    phi_impossible: float = param("phi_hat above 1 + this cannot come from a valve (unknown)",
                                  0.0, 10.0)
    leak_warn_frac: float = param("leak_hat at or above this fraction of the valve range: "
                                  "passing_valve (WARN)", 0.0, 1.0)
    leak_impossible_frac: float = param("leak_hat below minus this fraction of the range cannot "
                                        "come from the valve (unknown)", 0.0, 1.0)
    clear_fraction: float = param("hysteresis: a published loss_of_effectiveness or "
                                  "passing_valve clears only once its parameter is below this "
                                  "fraction of its WARN threshold", 0.0, 1.0)
    confirm_s: float = param("a new class must persist this long before it is published, s",
                             0.0, 1e5)
    cold_margin_c: float = param("outlet this far below the setpoint counts as 'cold' for the "
                                 "passing-valve message, degC", 0.0, 50.0)
    closed_frac: float = param("spray command at or below this fraction of the range counts as "
                               "'closed'", 0.0, 1.0)
    warmup_s: float = param("no class but healthy/unjudged before this much valid data, s",
                            0.0, 1e5)


@dataclass(frozen=True)
class MismatchParams:
    """Model-mismatch test on the valve position feedback (where it is mapped): a valve class
    from the model-based estimate while the position shows the valve delivering its command is
    ``model_mismatch``, not a valve fault."""

    window_s: float = param("window of the position test: mean(position - command) over it, s",
                            5.0, 1e5)
    min_fraction: float = param("fraction of the window's samples that need a valid position "
                                "before the test judges", 0.0, 1.0)
    phi_tol: float = param("the position follows the command if |mean(position - command)| is "
                           "at most this fraction of the mean command ...", 0.0, 1.0)
    leak_tol_kg_s: float = param("... or at most this, kg/s (the larger of the two)", 0.0, 100.0)


@dataclass(frozen=True)
class StictionParams:
    """Valve stiction (S, J) by curve fitting of the valve response against the command
    (:mod:`hrsg_diagnosis.stiction`), all in % of the valve range."""

    window_s: float = param("window of the fit (needs several command reversals), s",
                            60.0, 1e5)
    period_s: float = param("the fit is re-evaluated every this many s", 1.0, 1e5)
    s_max_pct: float = param("largest S of the grid, % of range", 0.5, 50.0)
    step_pct: float = param("grid step of S and J, % of range", 0.01, 5.0)
    s_min_pct: float = param("stiction is seen only with S at least this, % of range", 0.0,
                             50.0)
    min_gain: float = param("... and when the model explains at least this share of the "
                            "squared error the linear (S = 0) model leaves", 0.0, 1.0)
    min_slips: int = param("... and the command reversed by more than S at least this many "
                           "times in the window", 1, 100000)
    min_fraction: float = param("share of the window that must be covered (valid samples) "
                                "before the fit runs", 0.1, 1.0)


@dataclass(frozen=True)
class TrendParams:
    """Valve-health trend and maintenance forecast."""

    bucket_s: float = param("trend points: median of the confident estimates per bucket, s",
                            1.0, 1e6)
    min_bucket_fraction: float = param("a bucket needs this fraction of confident samples", 0.0,
                                       1.0)
    window_h: float = param("trend fitted over the buckets of the last window_h hours, h", 0.01,
                            1e5)
    min_points: int = param("buckets needed before a trend is reported", 3, 100000)
    band_sigmas: float = param("forecast band: degradation rate +- this many standard errors",
                               0.0, 10.0)
    phi_threshold: float = param("maintenance threshold on phi", 0.0, 1.0)
    leak_threshold_frac: float = param("maintenance threshold on the leak, fraction of the range",
                                       0.0, 1.0)


@dataclass(frozen=True)
class X2Params:
    """Tests on the attemperator-outlet (x2) transmitter, where the plant has one
    (``Measurement.x2_c`` finite): the effective spray from the x2 line of eq. 2 and the x1
    transmitter against the x1 predicted from the measured x2 (the x1 line of eq. 2)."""

    x1_window_s: float = param("window of the mean of x1 minus the x1 predicted from the "
                               "measured x2, s", 1.0, 1e4)
    bias_tau_s: float = param("time constant of the learned bias of that residual (steady "
                              "model error: the first full window's mean, then followed while "
                              "the check agrees), s", 10.0, 1e7)
    x1_tol_c: float = param("the x1 transmitter disagrees with x2 when that windowed residual "
                            "minus its bias is farther than this from zero, degC", 0.01, 50.0)


@dataclass(frozen=True)
class DiagnosisConfig:
    """Everything of the ``hrsg_diagnosis`` section."""

    setpoint_c: float = param("outlet setpoint the tracking test and the passing-valve message "
                              "use, degC (-1 = setpoint_c of config/plant.yaml)", -1.0, 700.0)
    publish_period_s: float = param("ValveHealth publication period of the node (sample time), "
                                    "s", 0.5, 1e5)
    summary_period_s: float = param("period of the node's summary on /diagnostics (sample "
                                    "time), s", 0.5, 1e5)
    estimate: EstimateParams = section()
    sensor: SensorParams = section()
    isolation: IsolationParams = section()
    mismatch: MismatchParams = section()
    stiction: StictionParams = section()
    trend: TrendParams = section()
    x2: X2Params = section()

    @classmethod
    def from_params(cls, params: Mapping[str, Any],
                    file: str | Path = f"config/{CONFIG_FILE}") -> DiagnosisConfig:
        """Validated config from a ``hrsg_diagnosis`` ros__parameters mapping (nested or flat);
        raises ConfigError naming the file, key and allowed range."""
        return from_params(cls, params, file, NODE_NAME)


#: Parameters of the ``hrsg_diagnosis`` section (values live in config/diagnosis.yaml only).
PARAMETER_SPECS: tuple[ParamSpec, ...] = specs(DiagnosisConfig)


def load_diagnosis_config(path: str | Path | None = None) -> DiagnosisConfig:
    """The diagnosis config from config/diagnosis.yaml (or ``path``); raises ConfigError."""
    file = Path(path) if path is not None else config_path(CONFIG_FILE)
    return DiagnosisConfig.from_params(load_ros_parameters(NODE_NAME, file), file)
