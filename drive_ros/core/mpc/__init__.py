"""Model predictive torque control of the PMSM (seed chapter 5, Appendix F; EPE paper): loss model,
Ritz parameterization with sampled constraints, and the per-sample QP.

No rclpy here. The QP solvers live in :mod:`.solvers` (not imported here).
"""
from .losses import (W_L_DEFAULT, LossComponents, i_d_min, iron_conductance, loss_components,
                     loss_power, loss_reduction, optimal_id_steady_state, steady_state_optimum,
                     torque_offset)
from .problem import CURRENT_LIMITS, MPCProblem
from .ritz import (METHODS, RitzModel, bernstein_matrix, interlay_delta, interlay_epsilon,
                   power_basis, sampling_matrix)

__all__ = ["W_L_DEFAULT", "LossComponents", "i_d_min", "iron_conductance", "loss_components",
           "loss_power", "loss_reduction", "optimal_id_steady_state", "steady_state_optimum",
           "torque_offset", "CURRENT_LIMITS", "MPCProblem", "METHODS", "RitzModel",
           "bernstein_matrix", "interlay_delta", "interlay_epsilon", "power_basis",
           "sampling_matrix"]
