name: fig4_3a_conv_L_nominal
description: >
  Conventional deadbeat (q = 1, feedback linearization (3.31)) with fast estimator T_LP = 3 T_s, nominal L̂ = L (both axes). i_q step 0 -> 1 A at 2 ms, zero speed (the seed gives no step height; 1 A keeps the first deadbeat voltage, 115 V nominal and 196 V at L̂ = 1.7L, inside U_q = 215.6 V, i.e. in the linear range). Error decay over two 1 ms windows from two periods after the step.
reproduces: "Fig. 4.3 (a): conventional deadbeat, nominal L̂ = L, T_LP = 3 T_s, 0 rpm"
seed_reports: "the reference is reached after two sampling steps, the delay of the control system"
seed: 1
T_s: 62.5e-6
duration: 0.02
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  deadbeat: {q: 1.0, T_LP: null}
references:
  i_q: [[0.0, 0.0], [0.002, 1.0]]
metrics: {signal: i_q, oscillation: true, window: 0.001}
seed_values:
  step.rise_time: {value: 0.000125, bound: "at_most", class: "identity", note: "identity: with L̂ = L and R̂ = R the deadbeat law reaches the reference two sampling steps (2 T_s = 0.125 ms) after the step for any correct implementation of the two-step delay compensation"}
