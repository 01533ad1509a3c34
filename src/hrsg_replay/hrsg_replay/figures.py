"""The replay figures (PNG) from a replay trace (:func:`hrsg_replay.analysis.build_trace`)."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from hrsg_core.trace import Trace, time_axis

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

#: The files :func:`plot_replay` writes (the paper's phi_hat-vs-phi_true figure first).
REPLAY_FIGURES: tuple[str, ...] = ("phi_hat_vs_phi_true.png", "x_estimates.png",
                                   "shadow_command.png")


class _Figures:
    def __init__(self, out: Path, xlabel: str, title: str, dpi: int) -> None:
        self.out, self.xlabel, self.title, self.dpi = out, xlabel, title, dpi
        self.paths: list[Path] = []

    def new(self) -> tuple[Any, Any]:
        return plt.subplots(figsize=(7.5, 3.8))

    def save(self, fig: Any, ax: Any, ylabel: str, what: str, name: str) -> None:
        ax.set_xlabel(self.xlabel)
        ax.set_ylabel(ylabel)
        ax.legend(loc="best", fontsize=7)
        ax.set_title(f"{what}\n{self.title}", fontsize=9)
        fig.tight_layout()
        path = self.out / name
        fig.savefig(path, dpi=self.dpi)
        plt.close(fig)
        self.paths.append(path)


def _plot_phi(figs: _Figures, trace: Trace, t: np.ndarray) -> None:
    fig, ax = figs.new()
    ax.plot(t, trace["phi_true_raw"], ".", ms=1.5, color="0.65",
            label="1 - pos/cmd (raw, u_cmd >= 10 % range)")
    ax.plot(t, trace["phi_true"], color="k", lw=1.4, label="phi_true (60 s running median)")
    if np.isfinite(trace["phi"]).any():
        ax.plot(t, trace["phi"], color="tab:green", lw=0.9, ls="--",
                label="phi (simulator truth)")
    ax.plot(t, trace["phi_hat"], color="tab:red", lw=1.1, label="phi_hat (PINN)")
    finite = np.isfinite(trace["phi_true"]).any()
    lo = min(-0.05, float(np.nanmin(trace["phi_true"])) - 0.05) if finite else -0.05
    ax.set_ylim(max(lo, -2.0), 1.05)
    if lo < -0.1:
        ax.axhline(0.0, color="0.3", lw=0.6)
        ax.text(0.01, 0.03, "phi_true < 0: more spray than commanded (a leak: additive "
                "fault, outside the multiplicative model)", transform=ax.transAxes, fontsize=7)
    figs.save(fig, ax, "loss of effectiveness", "phi_hat vs phi_true = 1 - u_actual/u_cmd",
              REPLAY_FIGURES[0])


def _plot_observer(figs: _Figures, trace: Trace, t: np.ndarray) -> None:
    fig, ax = figs.new()
    ax.plot(t, trace["x1_meas_c"], color="0.6", lw=0.6, label="x1 measured")
    ax.plot(t, trace["x1_hat_c"], color="tab:blue", lw=0.9, label="x1_hat (SMO)")
    if np.isfinite(trace["x2_c"]).any():
        ax.plot(t, trace["x2_c"], color="k", lw=1.2, label="x2 (simulator truth)")
    ax.plot(t, trace["x2_hat_c"], color="tab:purple", lw=0.9, ls="--", label="x2_hat (SMO)")
    figs.save(fig, ax, "temperature, degC", "SMO estimates", REPLAY_FIGURES[1])


def _plot_shadow(figs: _Figures, trace: Trace, t: np.ndarray, u_max_kg_s: float) -> None:
    fig, ax = figs.new()
    ax.step(t, trace["u_cmd_kg_s"], where="post", color="k", lw=1.1, label="DCS command")
    ax.step(t, trace["u_rec_kg_s"], where="post", color="tab:orange", lw=0.9,
            label="recommendation (shadow)")
    ax.axhline(u_max_kg_s, color="0.5", lw=0.6, ls=":", label="valve range")
    figs.save(fig, ax, "spray, kg/s", "Shadow mode: recommended vs DCS valve command",
              REPLAY_FIGURES[2])


def plot_replay(trace: Trace, out_dir: str | Path, *, title: str, u_max_kg_s: float,
                with_phi: bool, with_observer: bool, with_shadow: bool,
                dpi: int = 110) -> list[Path]:
    """The chosen figures of :data:`REPLAY_FIGURES` into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scale, tlabel = time_axis(trace)
    t = trace["t_s"] / scale
    figs = _Figures(out, tlabel, title, dpi)
    if with_phi:
        _plot_phi(figs, trace, t)
    if with_observer:
        _plot_observer(figs, trace, t)
    if with_shadow:
        _plot_shadow(figs, trace, t, u_max_kg_s)
    return figs.paths
