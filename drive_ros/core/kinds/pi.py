"""Kind ``pi`` (PMSM, SynRM): dq PI by the symmetric optimum (section 2.7), with the options
``controller.pi.decoupling`` and ``controller.pi.two_dof`` (Fig. 2.9)."""
from __future__ import annotations

import numpy as np

from ..control.contract import Period, Setup
from ..control.pi import PICurrentController
from ..model import ControllerPi, Scenario
from .base import ControllerKind


class PILaw:
    """The PI current controller on the plug-in contract."""

    frame = "dq"

    def __init__(self, sc: Scenario, setup: Setup):
        p, c = setup.params, sc.controller.pi
        self.law = PICurrentController(p.L_d, p.L_q, p.R_s, p.psi_pm, setup.T_s, setup.u_max,
                                       decoupling=c.decoupling, two_dof=c.two_dof)

    def step(self, p: Period) -> np.ndarray:
        return self.law.step(p.i_dq, p.i_dq_ref, p.omega_el)

    def records(self, t_ns: int) -> list:
        return []


KIND = ControllerKind("pi", ControllerPi, PILaw)
