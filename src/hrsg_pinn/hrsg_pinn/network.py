"""The PINN's network (eq. 4) and the closed-form loss (eq. 5) on one flat weight vector.

``theta = [W1 (hidden x 3), b1 (hidden), w2 (hidden), b2]`` (float64): a 3 -> ``hidden`` (tanh)
-> 1 MLP whose output is the logit of phi_hat. Pure numpy functions of theta; no state.
"""
from __future__ import annotations

import math

import numpy as np


def sigmoid(x: float) -> float:
    """Logistic function of a float without overflow (NaN stays NaN)."""
    if x >= 0.0:
        return 1.0 / (1.0 + math.exp(-x))
    e = math.exp(x)
    return e / (1.0 + e)


def logit_np(th: np.ndarray, f: np.ndarray, hidden: int) -> np.ndarray:
    """NN(f; th) for feature rows ``f`` (n, 3) or one row (3,)."""
    H = hidden
    return np.tanh(f @ th[:3 * H].reshape(H, 3).T + th[3 * H:4 * H]) @ th[4 * H:5 * H] + th[5 * H]


def loss_and_grad(th: np.ndarray, F: np.ndarray, a: np.ndarray, b: np.ndarray, reg: np.ndarray,
                  anchor: np.ndarray, hidden: int) -> tuple[float, np.ndarray]:
    """Eq. 5 loss over training rows and its gradient wrt theta, in closed form.

    Rows: features ``F`` (n, 3), scaled residual ``r = a + phi b``. ``z = F W1^T + b1,
    h = tanh z, l = h w2 + b2, phi = sigmoid(l)``; ``L = mean(r^2) + sum(reg (th - anchor)^2)``;
    ``dL/dl = 2 r b phi (1 - phi) / n``, ``dL/dw2 = h^T dL/dl``, ``dL/db2 = sum dL/dl``,
    ``dL/dz = (dL/dl w2^T)(1 - h^2)``, ``dL/dW1 = (dL/dz)^T F``, ``dL/db1 = sum_rows dL/dz``,
    plus ``2 reg (th - anchor)``.
    """
    H = hidden
    w2 = th[4 * H:5 * H]
    hd = np.tanh(F @ th[:3 * H].reshape(H, 3).T + th[3 * H:4 * H])
    phi = 1.0 / (1.0 + np.exp(-(hd @ w2 + th[5 * H])))
    res = a + phi * b
    dth = th - anchor
    rdth = reg * dth
    loss = float(res @ res) / len(res) + float(rdth @ dth)
    g = (2.0 / len(res)) * res * b * phi * (1.0 - phi)
    dz = np.multiply.outer(g, w2) * (1.0 - hd * hd)
    grad = np.empty_like(th)
    grad[:3 * H] = (dz.T @ F).reshape(-1)
    grad[3 * H:4 * H] = dz.sum(axis=0)
    grad[4 * H:5 * H] = g @ hd
    grad[5 * H] = g.sum()
    grad += 2.0 * rdth
    return loss, grad
