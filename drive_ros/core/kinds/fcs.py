"""Kind ``fcs`` (PMSM): finite-control-set predictive control of the two-level inverter
(Appendix E)."""
from __future__ import annotations

import numpy as np

from ..control.contract import Period, Setup
from ..control.fcs import FCSController
from ..model import ControllerFcs, Scenario, ScenarioError
from ..topics import FCS_TOPICS
from .base import ControllerKind, Record


class FCSLaw:
    """The FCS controller on the plug-in contract: it returns the αβ voltage of the chosen
    switching state."""

    frame = "ab"

    def __init__(self, sc: Scenario, setup: Setup):
        c = sc.controller.fcs
        self.T_s_ns = int(round(setup.T_s * 1e9))
        self.law = FCSController(setup.params, setup.T_s, sc.inverter.u_dc, q=c.q,
                                 governor=c.governor)

    def step(self, p: Period) -> np.ndarray:
        i_d_ref, i_q_ref = p.i_dq_ref.tolist()
        _state, u_ab = self.law.step(p.i_dq, p.theta_el, p.omega_el, i_q_ref, i_d_ref)
        return u_ab

    def records(self, t_ns: int) -> list[Record]:
        sig, t_next = self.law.signals(), t_ns + self.T_s_ns
        pair = lambda v: (float(v[0]), float(v[1]), 0.0)  # noqa: E731
        return [("switch_state", t_next, (float(sig["state"]), float(sig["cost"]), 0.0)),
                ("i_s_dq_pred", t_next, pair(sig["i_pred"])),
                ("i_s_dq_fb", t_next, pair(sig["i_fb"])),
                ("i_s_dq_ref_gov", t_ns, pair(sig["i_ref_gov"]))]


def check(sc: Scenario) -> None:
    """It switches a two-level inverter: the hexagon and an αβ hold."""
    if sc.inverter.limit != "hexagon" or sc.inverter.hold != "ab":
        raise ScenarioError("controller.type", "fcs switches a two-level inverter: needs "
                            "inverter.limit hexagon (u_dc) and hold ab")


KIND = ControllerKind("fcs", ControllerFcs, FCSLaw, topics=lambda sc: FCS_TOPICS, check=check,
                      switches=True)
