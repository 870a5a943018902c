"""Kind ``mpc`` (PMSM): flatness-based long-horizon MPC of the torque (chapter 5)."""
from __future__ import annotations

import numpy as np

from ..control.contract import Period, Setup
from ..control.mpc import MPCController
from ..model import ControllerMpc, Scenario, ScenarioError
from ..topics import MPC_TOPICS
from .base import ControllerKind, Record
from .deadbeat import signal_records

# MPCController.signals() key -> (topic, stamp offset in periods)
MPC_SIGNALS = {"i_pred": ("i_s_dq_pred", 1), "e_hat": ("e_s_dq_est", 1),
               "i_plan_end": ("i_s_dq_plan_end", 1), "solver": ("mpc_solver", 1)}


class MPCLaw:
    """The MPC on the plug-in contract."""

    frame = "dq"

    def __init__(self, sc: Scenario, setup: Setup):
        m = sc.controller.mpc
        self.T_s_ns = int(round(setup.T_s * 1e9))
        self.law = MPCController(setup.params, setup.T_s, setup.u_max, horizon=m.horizon,
                                 n=m.n, w_L=m.w_L, solver=m.solver, q=m.q,
                                 estimator=m.estimator, T_LP=m.T_LP,
                                 method=m.constraints, i_max=m.i_max)

    def step(self, p: Period) -> np.ndarray:
        return self.law.step(p.i_dq, p.tau_ref, p.omega_m)

    def records(self, t_ns: int) -> list[Record]:
        return signal_records(self.law.signals(), MPC_SIGNALS, t_ns, self.T_s_ns)


def check(sc: Scenario) -> None:
    """A horizon of at least one period; the iron loss its i_d bound (5.12) comes from."""
    if not sc.controller.mpc.horizon >= sc.T_s:
        raise ScenarioError("controller.mpc.horizon", f"must be >= T_s = {sc.T_s:g} s, got "
                                                      f"{sc.controller.mpc.horizon:g}")
    if sc.machine.params.k_fe == 0.0:
        raise ScenarioError("machine.params.k_fe", "must be > 0 for controller.type mpc (its "
                                                   "i_d bound (5.12) comes from the iron loss)")


KIND = ControllerKind("mpc", ControllerMpc, MPCLaw, topics=lambda sc: MPC_TOPICS, check=check,
                      cost=10.0)
