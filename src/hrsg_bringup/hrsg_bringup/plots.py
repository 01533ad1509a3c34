"""The paper's six result figures (section 5) as PNG files, from traces. Synthetic data only.

======================  =======================================================  ===========
file                    content                                                   paper fig.
======================  =======================================================  ===========
phi_hat.png             PINN estimate phi_hat(t) vs the true fault phi(t)        fig:phi_hat
x2_hat.png              SMO estimate x2_hat(t) vs the true x2(t)                 fig:SMO
x2_error.png            |x2 - x2_hat|                                            fig:est_error
x1_tracking.png         x1 with the controller (and the PID, if given) vs x1_ref fig:SMC_output
tracking_error.png      e = x1 - x1_ref (and the PID's), +-1 degC band           fig:tracking_error
valve_command.png       spray command u(t), controller vs PID                    fig:control_input
======================  =======================================================  ===========

All tracking curves use the TRUE x1 (``x1_c``). Every title says "synthetic". The PID curves
appear only when a PID trace is passed (``hrsg sim`` runs a PID comparison by default).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from hrsg_core.trace import Trace, time_axis

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

FIGURE_FILES: tuple[str, ...] = (
    "phi_hat.png", "x2_hat.png", "x2_error.png", "x1_tracking.png", "tracking_error.png",
    "valve_command.png",
)

_SYNTH = "synthetic data (hrsg_plant_sim)"


def _title(ax: plt.Axes, what: str, subtitle: str) -> None:
    ax.set_title(f"{what} — {_SYNTH}\n{subtitle}", fontsize=9)


def _shade_warmup(ax: plt.Axes, t_scale: float, warmup_s: float | None) -> None:
    if warmup_s and warmup_s > 0:
        ax.axvspan(0.0, warmup_s / t_scale, color="0.9", zorder=0, label="warm-up")


def plot_paper_figures(trace: Trace, out_dir: str | Path, *, controller: str,
                       subtitle: str = "", pid_trace: Trace | None = None,
                       warmup_s: float | None = None, u_max_kg_s: float | None = None,
                       dpi: int = 110) -> list[Path]:
    """Write the six figures for ``trace`` (run with ``controller``) into ``out_dir``.

    ``pid_trace`` (same scenario, PID controller) adds the baseline to the x1, error and valve
    figures. Returns the written paths in :data:`FIGURE_FILES` order.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scale, tlabel = time_axis(trace)
    t = trace["t_s"] / scale
    tp = pid_trace["t_s"] / scale if pid_trace is not None else t
    paths: list[Path] = []

    def new() -> tuple[plt.Figure, plt.Axes]:
        fig, ax = plt.subplots(figsize=(7, 3.4))
        _shade_warmup(ax, scale, warmup_s)
        return fig, ax

    def save(fig: plt.Figure, ax: plt.Axes, ylabel: str, title: str, name: str,
             legend: bool = True) -> None:
        ax.set_xlabel(tlabel)
        ax.set_ylabel(ylabel)
        if legend:
            ax.legend(loc="best", fontsize=8)
        _title(ax, title, subtitle)
        fig.tight_layout()
        p = out / name
        fig.savefig(p, dpi=dpi)
        plt.close(fig)
        paths.append(p)

    # 1. phi_hat vs phi
    fig, ax = new()
    ax.plot(t, trace["phi"], color="k", lw=1.4, label="phi (true)")
    ax.plot(t, trace["phi_hat"], color="tab:red", lw=1.0, label="phi_hat (PINN)")
    if "phi_confidence" in trace:
        ax.plot(t, trace["phi_confidence"], color="tab:gray", lw=0.7, ls=":", label="confidence")
    ax.set_ylim(-0.05, 1.05)
    save(fig, ax, "loss of effectiveness", f"PINN fault estimate ({controller})", FIGURE_FILES[0])

    # 2. x2_hat vs x2
    fig, ax = new()
    ax.plot(t, trace["x2_c"], color="k", lw=1.4, label="x2 (true)")
    ax.plot(t, trace["x2_hat_c"], color="tab:blue", lw=1.0, ls="--", label="x2_hat (SMO)")
    save(fig, ax, "attemperator outlet temperature, degC", f"SMO estimate of x2 ({controller})",
         FIGURE_FILES[1])

    # 3. |x2 - x2_hat|
    fig, ax = new()
    ax.plot(t, np.abs(trace["x2_c"] - trace["x2_hat_c"]), color="tab:blue", lw=1.0)
    save(fig, ax, "|x2 - x2_hat|, degC", f"Observer estimation error ({controller})",
         FIGURE_FILES[2], legend=False)

    # 4. x1 vs reference (+ PID)
    fig, ax = new()
    ax.plot(t, trace["x1_ref_c"], color="k", lw=1.2, ls="--", label="x1_ref")
    if pid_trace is not None:
        ax.plot(tp, pid_trace["x1_c"], color="tab:orange", lw=1.0, label="x1 (PID)")
    ax.plot(t, trace["x1_c"], color="tab:green", lw=1.0, label=f"x1 ({controller})")
    save(fig, ax, "outlet steam temperature, degC", "Controlled outlet temperature",
         FIGURE_FILES[3])

    # 5. tracking error
    fig, ax = new()
    ax.axhspan(-1.0, 1.0, color="tab:green", alpha=0.12, label="+-1 degC")
    if pid_trace is not None:
        ax.plot(tp, pid_trace["x1_c"] - pid_trace["x1_ref_c"], color="tab:orange", lw=0.9,
                label="e (PID)")
    ax.plot(t, trace["x1_c"] - trace["x1_ref_c"], color="tab:green", lw=1.0,
            label=f"e ({controller})")
    ax.axhline(0.0, color="k", lw=0.6)
    save(fig, ax, "e = x1 - x1_ref, degC", "Tracking error", FIGURE_FILES[4])

    # 6. valve command
    fig, ax = new()
    if pid_trace is not None:
        ax.step(tp, pid_trace["u_cmd_kg_s"], where="post", color="tab:orange", lw=0.9,
                label="u (PID)")
    ax.step(t, trace["u_cmd_kg_s"], where="post", color="tab:green", lw=1.0,
            label=f"u ({controller})")
    if u_max_kg_s is not None:
        ax.axhline(u_max_kg_s, color="0.4", lw=0.7, ls=":", label="valve range")
    save(fig, ax, "spray command, kg/s", "Control input", FIGURE_FILES[5])
    return paths
