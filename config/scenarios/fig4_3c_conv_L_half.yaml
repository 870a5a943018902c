name: fig4_3c_conv_L_half
description: >
  Conventional deadbeat (q = 1, feedback linearization (3.31)) with fast estimator T_LP = 3 T_s, L̂ = 0.5L (both axes). i_q step 0 -> 1 A at 2 ms, zero speed (the seed gives no step height; 1 A keeps the first deadbeat voltage, 115 V nominal and 196 V at L̂ = 1.7L, inside U_q = 215.6 V, i.e. in the linear range). Error decay over two 1 ms windows from two periods after the step.
reproduces: "Fig. 4.3 (c): conventional deadbeat, L̂ = 0.5L, T_LP = 3 T_s, 0 rpm"
seed_reports: "the control voltage is too low, after two sampling steps the controller repeats the action, a series of peaks on u_q; a slow overshoot caused by the disturbance estimator"
no_seed_number: "qualitative: a series of u_q peaks, one every two steps, and a slow overshoot of the estimator; no number is printed"
seed: 1
T_s: 62.5e-6
duration: 0.02
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  deadbeat: {q: 1.0, T_LP: null}
  scale: {L_d: 0.5, L_q: 0.5}
references:
  i_q: [[0.0, 0.0], [0.002, 1.0]]
metrics: {signal: i_q, oscillation: true, window: 0.001}
