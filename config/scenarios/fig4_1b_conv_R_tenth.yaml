name: fig4_1b_conv_R_tenth
description: >
  Conventional deadbeat (q = 1, feedback linearization (3.31)) with fast estimator T_LP = 3 T_s, the controller's resistance R̂ = R/10. i_q step 0 -> 1 A at 2 ms, zero speed (the seed gives no step height; 1 A keeps the first deadbeat voltage, 115 V nominal and 196 V at L̂ = 1.7L, inside U_q = 215.6 V, i.e. in the linear range). Steady-state ê and u_R over the last 4 ms.
reproduces: "Fig. 4.1 (b): conventional deadbeat, R̂ = R/10, T_LP = 3 T_s"
seed_reports: "u_R is slightly too small in steady state and the current offset is compensated by a higher disturbance estimator output ê; resistance errors in controller and estimator compensate"
seed: 1
T_s: 62.5e-6
duration: 0.012
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  deadbeat: {q: 1.0, T_LP: null}
  scale: {R_s: 0.1}
references:
  i_q: [[0.0, 0.0], [0.002, 1.0]]
metrics: {signal: i_q, estimate: true, tail: 0.004}
seed_values:
  estimate.e_hat_q_V: {value: 3, ordinal: true, order: "Fig. 4.1: steady-state ê_q over R̂", class: "identity", note: "identity: at steady state the estimator's ê_q is the model error (R − R̂)·i_q for any correct estimator, so R/10 ranks above R and 10R below whatever the bench does; the figure's point (the offset is compensated) is the no-steady-error of the step metrics"}
