"""Kind ``deadbeat`` (PMSM, SynRM): conventional (3.31), feedforward (3.37) or mixed (3.44)
deadbeat with the disturbance estimator (3.10) and the reference governor (chapter 3)."""
from __future__ import annotations

import math

import numpy as np

from ..control.contract import Period, Setup
from ..control.deadbeat import DeadbeatController
from ..model import ControllerDeadbeat, Scenario
from ..topics import DEADBEAT_TOPICS
from .base import ControllerKind, Record

# DeadbeatController.signals() key -> (topic, stamp offset in periods)
DEADBEAT_SIGNALS = {"u_r": ("u_r_dq_cmd", 1), "e_hat": ("e_s_dq_est", 1),
                    "i_pred": ("i_s_dq_pred", 1), "i_fb": ("i_s_dq_fb", 1),
                    "i_ref_gov": ("i_s_dq_ref_gov", 0)}


def deadbeat_limit(sc: Scenario, u_max: float) -> tuple[float, float]:
    """(U_d, U_q) of the deadbeat's rectangle (V): configured, or U_d = 0.2 u_max with the
    corners on the controller's voltage circle (so the rectangle never asks the inverter for
    more)."""
    if sc.controller.u_limit is not None:
        return tuple(sc.controller.u_limit)
    U_d = 0.2 * u_max
    return U_d, math.sqrt(u_max * u_max - U_d * U_d)


def signal_records(signals: dict, topics: dict, t_ns: int, T_s_ns: int) -> list[Record]:
    """Records of a law's ``signals()`` by a key -> (topic, stamp offset) map."""
    out = []
    for key, v in signals.items():
        topic, offset = topics[key]
        z = float(v[2]) if len(v) > 2 else 0.0
        out.append((topic, t_ns + offset * T_s_ns, (float(v[0]), float(v[1]), z)))
    return out


class DeadbeatLaw:
    """The deadbeat current controller on the plug-in contract."""

    frame = "dq"

    def __init__(self, sc: Scenario, setup: Setup):
        p, db, T_s = setup.params, sc.controller.deadbeat, setup.T_s
        self.T_s_ns = int(round(T_s * 1e9))
        self.law = DeadbeatController(
            p.L_d, p.L_q, p.R_s, T_s, deadbeat_limit(sc, setup.u_max),
            q=tuple(db.q) if isinstance(db.q, list) else db.q,
            T_LP=3.0 * T_s if db.T_LP is None else db.T_LP, estimator=db.estimator,
            delay_compensation=db.delay_compensation, governor=db.governor)

    def step(self, p: Period) -> np.ndarray:
        return self.law.step(p.i_dq, p.i_dq_ref, p.omega_el)

    def records(self, t_ns: int) -> list[Record]:
        return signal_records(self.law.signals(), DEADBEAT_SIGNALS, t_ns, self.T_s_ns)


KIND = ControllerKind("deadbeat", ControllerDeadbeat, DeadbeatLaw,
                      topics=lambda sc: DEADBEAT_TOPICS, voltage=deadbeat_limit)
