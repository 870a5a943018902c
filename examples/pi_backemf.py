"""A current-controller plug-in: dq PI with back-EMF feed-forward (``controller.type: custom``).

Run it against the bench (from the repository root)::

    drive-ros run examples/pi_backemf.yaml --out out/pi_backemf
    drive-ros run examples/pi_backemf.yaml --set controller.custom.params.feedforward=false ...

The control law, per axis x ∈ {d, q}, sampled at t_k and applied from t_k+1 (Fig. 2.4)::

    e[k]    = i*[k] − i[k]
    u_ff[k] = ω_el [−L̂_q i_q[k],  L̂_d i_d[k] + ψ̂_PM]        (cross-coupling and back-EMF)
    u[k+1]  = clip(K_p e[k] + x[k−1] + K_i T_s e[k] + u_ff[k])   (to the voltage circle u_max)
    x[k]    = x[k−1] + K_i T_s (e[k] + (u[k+1] − u_unclipped)/K_p)   (back-calculation)

with the internal-model tuning K_p = α_c L̂, K_i = α_c R̂ (the PI zero cancels the RL pole, so
the loop without delay is α_c/(s + α_c)) and the anti-windup of motulator's ``PIController``
(the integrator follows the voltage that is really commanded). The feed-forward makes each axis
a plain R-L load at any speed; without it the integrator has to build up the back-EMF itself.
"""
from __future__ import annotations

import math

from drive_ros import Controller, Signal


class PIBackEMF(Controller):
    """dq PI current controller with back-EMF and cross-coupling feed-forward.

    Parameters
    ----------
    setup : drive_ros.Setup
        T_s, the controller's machine model (L̂_d, L̂_q, R̂_s, ψ̂_PM), the voltage limit u_max.
    alpha_c : float
        Closed-loop bandwidth α_c (rad/s).
    feedforward : bool
        Add the back-EMF and cross-coupling feed-forward u_ff.
    """

    frame = "dq"
    signals = {"u_s_dq_ff": Signal("V", "feed-forward part u_ff of the command, d (x), q (y)",
                                   stamp="t_k+1")}

    def __init__(self, setup, alpha_c: float = 2 * math.pi * 400.0, feedforward: bool = True):
        super().__init__(setup)
        if not alpha_c > 0:
            raise ValueError(f"alpha_c must be > 0 rad/s, got {alpha_c!r}")
        m = setup.params
        self.L_d, self.L_q, self.psi_pm = m.L_d, m.L_q, m.psi_pm
        self.K_p = (alpha_c * m.L_d, alpha_c * m.L_q)  # V/A
        self.K_iT = (alpha_c * m.R_s * setup.T_s, alpha_c * m.R_s * setup.T_s)  # K_i T_s, V/A
        self.feedforward = bool(feedforward)
        self.u_max = setup.u_max

    def reset(self) -> None:
        self.x = (0.0, 0.0)  # integrator states x[k−1] (V)

    def step(self, p):
        i_d, i_q = p.i_dq
        e = (p.i_dq_ref[0] - i_d, p.i_dq_ref[1] - i_q)
        w = p.omega_el if self.feedforward else 0.0
        ff = (-w * self.L_q * i_q, w * (self.L_d * i_d + self.psi_pm))
        u = [self.K_p[j] * e[j] + self.x[j] + self.K_iT[j] * e[j] + ff[j] for j in (0, 1)]
        norm = math.hypot(u[0], u[1])
        scale = min(1.0, self.u_max / norm) if norm > 0 else 1.0
        u_lim = (u[0] * scale, u[1] * scale)
        self.x = tuple(self.x[j] + self.K_iT[j] * (e[j] + (u_lim[j] - u[j]) / self.K_p[j])
                       for j in (0, 1))
        return u_lim, {"u_s_dq_ff": ff}
