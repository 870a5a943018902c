name: fig4_10d_mixed_L_1_7_slow_est
description: >
  Deadbeat with mixed feedback/feedforward linearization (q = 0.5, (3.44)) with slow estimator T_LP = 2 ms, L̂ = 1.7L (both axes). i_q step 0 -> 1 A at 2 ms, zero speed (the seed gives no step height; 1 A keeps the first deadbeat voltage, 115 V nominal and 196 V at L̂ = 1.7L, inside U_q = 215.6 V, i.e. in the linear range). Error decay over two 1 ms windows from two periods after the step. The seed does not name the inductance of (d); L̂ = 1.7L is assumed, as in Fig. 4.3 (d) and 4.6 (d).
reproduces: "Fig. 4.10 (d): deadbeat with mixed feedback/feedforward linearization, L̂ = 1.7L, T_LP = 2 ms, 0 rpm"
seed_reports: "with a slow disturbance estimator the response is excellent, the overshoot error almost completely vanishes after two sampling steps"
no_seed_number: "qualitative: the overshoot error almost vanishes after two sampling steps; no number is printed"
seed: 1
T_s: 62.5e-6
duration: 0.02
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  deadbeat: {q: 0.5, T_LP: 0.002}
  scale: {L_d: 1.7, L_q: 1.7}
references:
  i_q: [[0.0, 0.0], [0.002, 1.0]]
metrics: {signal: i_q, oscillation: true, window: 0.001}
