"""Online physics-informed neural network estimating the valve loss of effectiveness (eq. 4-6).

Paper eq. 4: ``phih = PINN(x1, x2h, u; W)`` with a sigmoid output; eq. 5: physics loss, the
residual of the x2 line of eq. 2, plus a weight penalty; eq. 6: a gradient step at every sample on
a sliding window. Parameters: :mod:`hrsg_pinn.config` (windows in seconds, turned into sample
counts for the stream's dt_s by :func:`hrsg_pinn.config.sample_plan`). Two formulations
(``formulation``): ``paper`` (as printed: the SMO's x2h in the residual, plain gradient descent,
one update every sample) and ``default`` (residual from measured signals, excitation gate,
anchored bias-dominated network with Adam, guards, change detection, confidence in [0, 1]).

Outputs per sample: phih in [0, 1], a status (HOLD, INVALID_INPUT, RESTORED), a confidence in
[0, 1] and ``excitation_kg_s``; non-finite input is rejected (status INVALID_INPUT).
Network inputs (both): ``(x1 - setpoint)/feature_scale_c``, ``(x2 - x2_nominal)/feature_scale_c``,
``u/u_max`` with setpoint and x2_nominal from config/plant.yaml. The network and the closed-form
loss live in :mod:`hrsg_pinn.network`, the row buffers in :mod:`hrsg_pinn.buffers`.

Rationale and the two formulations in full: docs/method-notes.md, "PINN fault estimator",
``hrsg_pinn/estimator.py``.
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hrsg_core.signals import (
    STATUS_HOLD,
    STATUS_INVALID_INPUT,
    STATUS_OK,
    STATUS_RESTORED,
    Disturbances,
    FaultEstimate,
    Measurement,
    StateEstimate,
)
from hrsg_pinn.buffers import RowFifo, RowRing
from hrsg_pinn.config import (
    FORMULATIONS,
    NODE_NAME,
    PARAMETER_SPECS,
    PinnConfig,
    SamplePlan,
    load_pinn_config,
    pinn_config,
    sample_plan,
)
from hrsg_pinn.network import logit_np, loss_and_grad, sigmoid
from hrsg_pinn.residual import RAW_WIDTH, ChangeDetector, SgFits, measured_row, raw_row, sg_fits
from hrsg_pinn.savgol import savgol_coefficients
from hrsg_pinn.tensor_rows import clone_tree, rows_of, rows_tensor
from hrsg_plant_sim.model import (
    ModelConfig,
    ModelParams,
    load_model_config,
    spray_for_setpoint_kg_s,
    steady_x2_c,
    x2_rate_c_s,
)

#: Adam's denominator guard (Kingma & Ba 2015); a property of the algorithm, not a tuning knob.
ADAM_EPS = 1e-8


class PinnFaultEstimator:
    """Online PINN fault estimator (paper eq. 4-6); formulation per ``cfg.formulation``.

    The network of eq. 4 is a 3 -> ``hidden`` (tanh) -> 1 MLP whose weights W are held in ONE
    flat float64 tensor ``theta = [W1 (hidden x 3), b1 (hidden), w2 (hidden), b2]`` and updated
    by hand-written gradient descent (paper) / Adam (default): at this size torch.optim's
    per-parameter bookkeeping would cost more than the network itself.

    Cost (per learning sample): the loss of eq. 5 and its gradient are evaluated in closed form
    (:meth:`_loss_and_grad`, numpy on the tensors' shared memory; checked against torch
    autograd of :meth:`_physics_loss` in tests/unit/test_pinn.py) instead of building an
    autograd graph, each training row's residual coefficients and network inputs are computed
    once when the row enters the window, and the "last good" snapshot is copied into
    preallocated buffers. ``theta``, ``_m``, ``_v`` stay torch tensors (state_dict, guard).
    """

    def __init__(self, cfg: PinnConfig, model: ModelParams, u_max_kg_s: float,
                 model_cfg: ModelConfig | None = None) -> None:
        self.cfg = cfg
        self.model = model
        self.u_max_kg_s = float(u_max_kg_s)
        mc = model_cfg if model_cfg is not None else load_model_config()
        self._x1_center_c = mc.setpoint_c
        u_nom = max(0.0, spray_for_setpoint_kg_s(mc.params, mc.setpoint_c, mc.nominal))
        self._x2_center_c = steady_x2_c(mc.params, u_nom, mc.nominal)
        n = mc.nominal
        self._res_scale = model.K3 * self.u_max_kg_s * max(abs(n.d4 - n.d5), 1.0)
        self.reset()

    # -- set-up ------------------------------------------------------------------------------
    def reset(self) -> None:
        """Fresh weights (seeded), empty buffers, phi_hat at its initial value."""
        H = self.cfg.hidden
        gen = torch.Generator().manual_seed(self.cfg.seed)
        dp = self.cfg.default
        theta = torch.zeros(5 * H + 1, dtype=torch.float64)
        W1, b1, w2, b2 = self._unpack(theta)
        if self.cfg.formulation == "default":
            W1.copy_(torch.randn(H, 3, generator=gen, dtype=torch.float64) * dp.init_weight_std)
            w2.copy_(torch.randn(H, generator=gen, dtype=torch.float64) * dp.init_weight_std)
            b2.fill_(math.log(dp.phi_init / (1.0 - dp.phi_init)))
            lr = torch.full_like(theta, dp.lr * dp.weight_lr_ratio)
            lr[-1] = dp.lr
            self._lr = lr
            self._anchor = theta.clone()          # regularise toward the initial weights
            reg = torch.full_like(theta, dp.lam_reg)
            reg[-1] = dp.lam_reg_bias
            self._reg_w = reg
            self._b2_min = (math.log(dp.phi_floor / (1.0 - dp.phi_floor)) if dp.phi_floor > 0.0
                            else -math.inf)
        else:
            # torch.nn.Linear's default initialisation: U(-1/sqrt(fan_in), 1/sqrt(fan_in))
            for t, fan_in in ((W1, 3), (b1, 3), (w2, H), (b2, H)):
                t.copy_((torch.rand(t.shape, generator=gen, dtype=torch.float64) * 2 - 1)
                        / math.sqrt(fan_in))
            self._lr = torch.full_like(theta, self.cfg.paper.lr)
            self._anchor = torch.zeros_like(theta)  # eq. 5: lam_reg ||W||^2
            self._reg_w = torch.full_like(theta, self.cfg.paper.lam_reg)
            self._b2_min = -math.inf
        self.theta = theta
        self._m = torch.zeros_like(theta)
        self._v = torch.zeros_like(theta)
        self._t_adam = 0
        with torch.no_grad():
            self._phi_hat = float(self.phi_of(self._x1_center_c, self._x2_center_c, 0.0)[0])
        self._good: dict[str, Any] = {"theta": theta.clone(), "m": self._m.clone(),
                                      "v": self._v.clone(), "t_adam": 0, "phi_hat": self._phi_hat}
        # window lengths in samples: set by _use_period at the first sample's dt_s
        self._plan: SamplePlan | None = None
        self._raw: deque[tuple[float, ...]] = deque(
            maxlen=None if self.cfg.formulation == "default" else 2)
        self._train: deque[tuple[float, ...]] = deque()
        # per training row (same order as _train): (f1, f2, f3, a, b, t), the normalised network
        # inputs, the residual's coefficients res = a + phi b (see _physics_loss) and the time
        self._pre = RowFifo(6)
        # the default formulation's _raw rows (hrsg_pinn.residual.raw_row) as a numpy window
        self._raw_np = RowRing(1, RAW_WIDTH)
        self._sg: dict[float, SgFits] = {}
        self._t_last_excited: float | None = None
        self._fill = 0.0
        self.n_updates = 0
        self.n_restored = 0
        self.n_clipped = 0
        self.n_rejected = 0
        self.last_loss = math.nan
        self._change = ChangeDetector(dp.change_threshold, dp.change_drift, dp.change_var_tau_s)

    def _use_period(self, dt_s: float) -> SamplePlan:
        """The sample counts for ``dt_s``; on a new period the buffers are resized to them
        (their newest rows kept)."""
        plan = self._plan
        if plan is not None and plan.dt_s == dt_s:
            return plan
        plan = sample_plan(self.cfg, dt_s)
        if self.cfg.formulation == "default":
            self._raw = deque(self._raw, maxlen=plan.sg_window)
            self._raw_np = RowRing(plan.sg_window, RAW_WIDTH)
            for r in self._raw:
                self._raw_np.append(r)
        else:
            self._train = deque(self._train, maxlen=plan.paper_window)
            pre = self._pre.view()[-plan.paper_window:].copy()
            self._pre = RowFifo(6, plan.paper_window)
            for r in pre:
                self._pre.append(tuple(r))
        self._plan = plan
        return plan

    def _unpack(self, theta: torch.Tensor) -> tuple[torch.Tensor, ...]:
        H = self.cfg.hidden
        return (theta[:3 * H].view(H, 3), theta[3 * H:4 * H], theta[4 * H:5 * H], theta[5 * H])

    def _save_good(self) -> None:
        """Record the current weights, optimizer moments and output as the "last good" state
        (copied into the snapshot's own buffers: no allocation per update)."""
        g = self._good
        for key, src in (("theta", self.theta), ("m", self._m), ("v", self._v)):
            buf = g[key]
            if buf.shape == src.shape and buf.dtype == src.dtype:
                buf.copy_(src.detach())
            else:
                g[key] = src.detach().clone()
        g["t_adam"] = self._t_adam
        g["phi_hat"] = self._phi_hat

    def _restore(self, snap: Mapping[str, Any]) -> None:
        """Back to the last good weights. The Adam moments are cleared so the retried steps
        start small (restoring them too would replay the same rejected step forever)."""
        self.theta = snap["theta"].clone()
        self._m.zero_()
        self._v.zero_()
        self._t_adam = 0
        self._phi_hat = float(snap["phi_hat"])

    @property
    def phi_hat(self) -> float:
        return self._phi_hat

    # -- checkpointing -----------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Weights, optimizer state, anchor weights, buffers and counters (torch.save-able,
        loadable with ``torch.load(weights_only=True)``). Every value is a fresh copy. The
        buffers ``raw`` (SG window) and ``train`` (training window) are float64 tensors with
        one row per buffered sample, oldest first (columns as the rows of ``_raw`` /
        ``_train``): one tensor instead of a list of tuples keeps ``copy.deepcopy`` of the
        dict (the guard's last-good state, every sample) cheap. :meth:`load_state_dict` also
        accepts sequences of rows (older checkpoints)."""
        return {"formulation": self.cfg.formulation, "hidden": self.cfg.hidden,
                "theta": self.theta.detach().clone(), "m": self._m.clone(), "v": self._v.clone(),
                "t_adam": self._t_adam, "anchor": self._anchor.clone(),
                "good": clone_tree(self._good), "phi_hat": self._phi_hat,
                "raw": rows_tensor(self._raw), "train": rows_tensor(self._train),
                "t_last_excited": self._t_last_excited, "fill": self._fill,
                "n_updates": self.n_updates, "n_restored": self.n_restored,
                "n_clipped": self.n_clipped,
                "n_rejected": self.n_rejected, "last_loss": self.last_loss,
                "change": self._change.state_dict()}

    def load_state_dict(self, d: Mapping[str, Any]) -> None:
        """Inverse of :meth:`state_dict` (formulation and hidden size must match the config)."""
        if d["formulation"] != self.cfg.formulation or int(d["hidden"]) != self.cfg.hidden:
            raise ValueError(f"checkpoint ({d['formulation']!r}, hidden {d['hidden']}) does not "
                             f"match the config ({self.cfg.formulation!r}, hidden "
                             f"{self.cfg.hidden})")
        self.theta = d["theta"].detach().clone().to(torch.float64)
        self._m = d["m"].detach().clone().to(torch.float64).contiguous()
        self._v = d["v"].detach().clone().to(torch.float64).contiguous()
        self._t_adam = int(d["t_adam"])
        self._anchor = d["anchor"].clone()
        self._good = clone_tree(d["good"])
        self._phi_hat = float(d["phi_hat"])
        paper = self.cfg.formulation == "paper"
        raw, train = rows_of(d["raw"]), rows_of(d["train"])
        self._plan = None
        self._raw = deque(raw, maxlen=2 if paper else None)
        self._train = deque(train)
        self._pre = RowFifo(6)
        row_pre = self._pre_paper if paper else self._pre_default
        for r in self._train:
            self._pre.append(row_pre(r))
        if not paper and raw:
            self._use_period(raw[-1][1])          # column 1: the rows' dt_s
        elif paper and train:
            self._use_period(train[-1][3])        # column 3: the interval h = dt_s
        self._t_last_excited = d["t_last_excited"]
        self._fill = float(d["fill"])
        self.n_updates = int(d["n_updates"])
        self.n_restored = int(d["n_restored"])
        self.n_clipped = int(d["n_clipped"])
        self.n_rejected = int(d["n_rejected"])
        self.last_loss = float(d["last_loss"])
        self._change.load_state_dict(d.get("change", {}))

    # -- network -----------------------------------------------------------------------------
    def features(self, x1_c: Any, x2_c: Any, u_kg_s: Any) -> torch.Tensor:
        """Normalised network inputs (module docstring) as a (n, 3) float64 tensor."""
        s = self.cfg.feature_scale_c
        x1 = torch.as_tensor(x1_c, dtype=torch.float64).reshape(-1)
        x2 = torch.as_tensor(x2_c, dtype=torch.float64).reshape(-1)
        u = torch.as_tensor(u_kg_s, dtype=torch.float64).reshape(-1)
        return torch.stack([(x1 - self._x1_center_c) / s, (x2 - self._x2_center_c) / s,
                            u / self.u_max_kg_s], dim=-1)

    def logit_of(self, feats: torch.Tensor, theta: torch.Tensor | None = None) -> torch.Tensor:
        """NN(features; W): tanh hidden layer, linear output (the logit of phi_hat)."""
        W1, b1, w2, b2 = self._unpack(self.theta if theta is None else theta)
        return torch.tanh(feats @ W1.T + b1) @ w2 + b2

    def phi_of(self, x1_c: Any, x2_c: Any, u_kg_s: Any) -> torch.Tensor:
        """Eq. 4: phi_hat = sigmoid(NN(x1, x2, u; W))."""
        return torch.sigmoid(self.logit_of(self.features(x1_c, x2_c, u_kg_s)))

    # -- the per-sample step -----------------------------------------------------------------
    def step(self, meas: Measurement, est: StateEstimate) -> FaultEstimate:
        """Buffer sample k, take the gradient step(s) if allowed, return phi_hat_k."""
        raw = raw_row(meas, est)
        if raw is None:
            self.n_rejected += 1
            self._raw.clear()  # a derivative / SG window must not span the hole
            self._raw_np.clear()
            return self._out(meas, False, math.nan, 0.0, STATUS_INVALID_INPUT)
        plan = self._use_period(float(meas.dt_s))
        if self.cfg.formulation == "paper":
            return self._step_paper(meas, est)
        return self._step_default(meas, raw, plan)

    def _out(self, meas: Measurement, active: bool, loss: float, excitation: float,
             status: int) -> FaultEstimate:
        return FaultEstimate(sample_index=meas.sample_index, phi_hat=self._phi_hat,
                             confidence=self._confidence(meas.t_s), learning_active=active,
                             loss=loss, excitation_kg_s=excitation, status=status)

    def _confidence(self, t_s: float) -> float:
        if self.cfg.formulation == "paper":
            return 1.0 if self.n_updates > 0 else 0.0
        if self._t_last_excited is None:
            return 0.0
        dp = self.cfg.default
        return float(self._fill * math.exp(-max(0.0, t_s - self._t_last_excited)
                                           / dp.confidence_tau_s))

    def _physics_loss(self, feats: torch.Tensor, x2_c: torch.Tensor, x2dot_c_s: torch.Tensor,
                      u_kg_s: torch.Tensor,
                      d: Disturbances) -> Callable[[torch.Tensor], torch.Tensor]:
        """Eq. 5 as a torch function of theta (the reference :meth:`_loss_and_grad` computes in
        closed form; kept for checking it against autograd and for experiments):
        mean((dx2/dt - x2_rate(x2, (1 - phi) u, d))^2) / scale^2 + reg.

        x2_rate (model.py) is affine in the effective spray:
        ``x2_rate(x2, (1-phi) u) = x2_rate(x2, 0) + (1 - phi) * [x2_rate(x2, u) - x2_rate(x2, 0)]``,
        so the scaled residual is ``a + phi b`` with ``a`` the residual at phi = 0 and ``b`` the
        spray term; both are constants of the training row.
        """
        base = x2_rate_c_s(self.model, x2_c, torch.zeros_like(u_kg_s), d)
        spray = x2_rate_c_s(self.model, x2_c, u_kg_s, d) - base
        a = (x2dot_c_s - base - spray) / self._res_scale     # residual at phi = 0
        b = spray / self._res_scale                          # d(residual)/d(phi)

        def loss_fn(theta: torch.Tensor) -> torch.Tensor:
            phi = torch.sigmoid(self.logit_of(feats, theta))
            res = a + phi * b
            return (res * res).mean() + (self._reg_w * (theta - self._anchor) ** 2).sum()
        return loss_fn

    # -- closed-form loss, gradient and forward pass (numpy, float64) -----------------------
    def _row_coefficients(self, x2_c: float, x2dot_c_s: float, u_kg_s: float, d2: float,
                          d4: float, d5: float, d6: float) -> tuple[float, float]:
        """(a, b) of one training row: scaled residual ``a + phi b`` (see _physics_loss)."""
        d = Disturbances(d1=0.0, d2=d2, d3=0.0, d4=d4, d5=d5, d6=d6, d7=1.0)
        base = x2_rate_c_s(self.model, x2_c, 0.0, d)
        spray = x2_rate_c_s(self.model, x2_c, u_kg_s, d) - base
        return (x2dot_c_s - base - spray) / self._res_scale, spray / self._res_scale

    def _feature_row(self, x1_c: float, x2_c: float, u_kg_s: float) -> tuple[float, float, float]:
        s = self.cfg.feature_scale_c
        return ((x1_c - self._x1_center_c) / s, (x2_c - self._x2_center_c) / s,
                u_kg_s / self.u_max_kg_s)

    def _pre_default(self, row: tuple[float, ...]) -> tuple[float, ...]:
        t, x1s, x2h, x2m, x2dot, u, d2, d4, d5, d6 = row
        return (*self._feature_row(x1s, x2h, u),
                *self._row_coefficients(x2m, x2dot, u, d2, d4, d5, d6),
                t)

    def _pre_paper(self, row: tuple[float, ...]) -> tuple[float, ...]:
        x1, x2a, x2b, h, u, d2, d4, d5, d6 = row
        x2m = 0.5 * (x2a + x2b)
        x2dot = (x2b - x2a) / h
        return (*self._feature_row(x1, x2b, u),
                *self._row_coefficients(x2m, x2dot, u, d2, d4, d5, d6),
                0.0)

    def _guarded_update(self, pre: np.ndarray, steps: int, probe: np.ndarray,
                        weights: np.ndarray | None = None) -> tuple[float, int]:
        """``steps`` descent steps on the window's loss (rows ``pre`` = f1, f2, f3, a, b, t;
        ``weights``: per-row weights of the mean, normalised to mean 1, None = equal);
        restore the last good state on a non-finite loss/gradient; trust region on the
        phi_hat step at the ``probe`` features (default formulation)."""
        with np.errstate(all="ignore"):
            return self._guarded_update_np(pre, steps, probe, weights)

    def _guarded_update_np(self, pre: np.ndarray, steps: int, probe: np.ndarray,
                           weights: np.ndarray | None) -> tuple[float, int]:
        phi_before = self._phi_hat
        loss_val = math.nan
        adam = self.cfg.formulation == "default"
        F, a, b = pre[:, :3], pre[:, 3], pre[:, 4]
        if weights is not None:
            # weighted mean of r^2 = mean of (sqrt(w) r)^2, and sqrt(w) r = sqrt(w) a + phi sqrt(w)
            # b
            sw = np.sqrt(weights)
            a, b = a * sw, b * sw
        lr = self._lr.numpy()
        reg = self._reg_w.numpy()
        anchor = self._anchor.numpy()
        th = self.theta.detach().numpy()
        if adam:
            dp = self.cfg.default
            b1, b2 = dp.adam_beta1, dp.adam_beta2
            m, v = self._m.numpy(), self._v.numpy()
        for _ in range(steps):
            loss_val, grad = loss_and_grad(th, F, a, b, reg, anchor, self.cfg.hidden)
            if not (math.isfinite(loss_val) and np.isfinite(grad).all()):
                self._restore(self._good)
                self.n_restored += 1
                return math.nan, STATUS_RESTORED
            if adam:
                self._t_adam += 1
                m *= b1
                m += (1.0 - b1) * grad
                v *= b2
                v += (1.0 - b2) * grad * grad
                m_hat = m / (1.0 - b1 ** self._t_adam)
                v_hat = v / (1.0 - b2 ** self._t_adam)
                th = th - lr * m_hat / (np.sqrt(v_hat) + ADAM_EPS)
                if th[-1] < self._b2_min:          # projection onto b2 >= logit(phi_floor)
                    th[-1] = self._b2_min
            else:                                       # eq. 6: W <- W - eta grad L
                th = th - lr * grad
        H = self.cfg.hidden
        phi_new = sigmoid(float(logit_np(th, probe, H)))
        if not math.isfinite(phi_new):
            self._restore(self._good)
            self.n_restored += 1
            return loss_val, STATUS_RESTORED
        plan = self._plan
        max_step = plan.max_phi_step if adam and plan is not None else math.inf
        if abs(phi_new - phi_before) > max_step:
            # trust region: shrink this sample's update until phi_hat moves <= max_step
            # (sigmoid o NN is monotone along the segment for small steps; bisection)
            th_old = self._good["theta"].numpy()
            step = th - th_old
            lo, hi = 0.0, 1.0
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                ph = sigmoid(float(logit_np(th_old + mid * step, probe, H)))
                if abs(ph - phi_before) > max_step:
                    hi = mid
                else:
                    lo = mid
            th = th_old + lo * step
            phi_new = sigmoid(float(logit_np(th, probe, H)))
            self.n_clipped += 1
        self.theta = torch.from_numpy(th)
        self._phi_hat = phi_new
        self.n_updates += 1
        self._save_good()
        return loss_val, STATUS_OK

    # paper ----------------------------------------------------------------------------------
    def _step_paper(self, meas: Measurement, est: StateEstimate) -> FaultEstimate:
        prev = self._raw[-1] if self._raw else None
        self._raw.append((meas.t_s, est.x2_hat_c))
        if prev is not None and meas.t_s > prev[0]:
            d = meas.d
            row = (meas.x1_c, prev[1], est.x2_hat_c, meas.t_s - prev[0],
                   meas.u_cmd_kg_s, d.d2, d.d4, d.d5, d.d6)
            self._train.append(row)
            self._pre.append(self._pre_paper(row))
        if not self._train:
            return self._out(meas, False, math.nan, meas.u_cmd_kg_s, STATUS_HOLD)
        pc = self.cfg.paper
        probe = np.array(self._feature_row(meas.x1_c, est.x2_hat_c, meas.u_cmd_kg_s))
        loss, status = self._guarded_update(self._pre.view(), pc.steps_per_sample, probe)
        self.last_loss = loss
        self._t_last_excited = meas.t_s
        return self._out(meas, status == STATUS_OK, loss, meas.u_cmd_kg_s, status)

    # default --------------------------------------------------------------------------------
    def _fits(self, plan: SamplePlan) -> SgFits:
        fits = self._sg.get(plan.dt_s)
        if fits is None:
            fits = self._sg[plan.dt_s] = sg_fits(self.cfg, plan)
        return fits

    def _derived_sample(self, plan: SamplePlan) -> tuple[tuple[float, ...], float, float]:
        """Training row for the SG window centre, and the window's min command and span
        (:func:`hrsg_pinn.residual.measured_row` on the rows of ``_raw``)."""
        return measured_row(self._raw_np.view(), self._fits(plan), self.model)

    def _step_default(self, meas: Measurement, raw_row: tuple[float, ...],
                      plan: SamplePlan) -> FaultEstimate:
        dp = self.cfg.default
        if self._raw and (self._raw[-1][1] != meas.dt_s or not math.isclose(
                meas.t_s - self._raw[-1][0], meas.dt_s, rel_tol=1e-6, abs_tol=1e-9)):
            self._raw.clear()              # a gap, a jump in time or a new period: restart
            self._raw_np.clear()
        self._raw.append(raw_row)
        self._raw_np.append(raw_row)
        # the SG filter's delay (of the newest window: the x1 or the measured x2 fit)
        h_s = self._fits(plan).delay_of(self._raw_np.view()) * meas.dt_s
        while self._train and self._train[0][0] < meas.t_s - h_s - dp.window_s:
            self._train.popleft()
            self._pre.popleft()
        if len(self._raw) < plan.sg_window:
            return self._out(meas, False, math.nan, 0.0, STATUS_HOLD)
        row, u_min, u_span = self._derived_sample(plan)
        if not all(math.isfinite(v) for v in row):
            self.n_rejected += 1
            return self._out(meas, False, math.nan, u_min, STATUS_INVALID_INPUT)
        excited = u_min >= dp.u_gate_kg_s and u_span <= dp.u_span_max_kg_s
        if not excited:
            return self._out(meas, False, math.nan, u_min, STATUS_HOLD)
        self._train.append(row)
        self._pre.append(self._pre_default(row))
        self._t_last_excited = meas.t_s
        self._fill = min(1.0, len(self._train) * meas.dt_s / dp.window_s)
        if len(self._train) < plan.min_samples:
            return self._out(meas, False, math.nan, u_min, STATUS_HOLD)
        pre = self._pre.view()
        weights = None
        if dp.window_tau_s > 0.0:
            w = np.exp((pre[:, 5] - pre[-1, 5]) / dp.window_tau_s)
            weights = w * (len(w) / w.sum())
        loss, status = self._guarded_update(pre, plan.steps, pre[-1, :3], weights)
        self.last_loss = loss
        if status == STATUS_OK and self._change.update(
                float(pre[-1, 3] + self._phi_hat * pre[-1, 4]), meas.dt_s):
            while self._train and self._train[0][0] < row[0] - dp.change_keep_s:
                self._train.popleft()     # a change: the window re-opens
                self._pre.popleft()
        return self._out(meas, status == STATUS_OK, loss, u_min, status)


def make_estimator(model_cfg: ModelConfig, params: PinnConfig | Mapping[str, Any] | None = None,
                   formulation: str | None = None, model: ModelParams | None = None,
                   file: str | Path = "config/nodes.yaml") -> PinnFaultEstimator:
    """Estimator from the checked :class:`PinnConfig` or the hrsg_pinn ros__parameters it is
    built from (default: config/nodes.yaml).

    ``formulation`` overrides the config's; ``model`` the estimator's model coefficients
    (default ``model_cfg.params``, i.e. no mismatch).
    """
    cfg = params if isinstance(params, PinnConfig) else pinn_config(params, file)
    if formulation is not None:
        cfg = cfg.with_formulation(formulation)
    return PinnFaultEstimator(cfg, model if model is not None else model_cfg.params,
                              model_cfg.valve.u_max_kg_s, model_cfg)


__all__ = ["PinnConfig", "PinnFaultEstimator", "PARAMETER_SPECS", "load_pinn_config",
           "make_estimator", "savgol_coefficients", "FORMULATIONS", "NODE_NAME"]
