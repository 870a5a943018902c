name: fig4_10a_mixed_L_nominal
description: >
  Deadbeat with mixed feedback/feedforward linearization (q = 0.5, (3.44)) with fast estimator T_LP = 3 T_s, nominal L̂ = L (both axes). i_q step 0 -> 1 A at 2 ms, zero speed (the seed gives no step height; 1 A keeps the first deadbeat voltage, 115 V nominal and 196 V at L̂ = 1.7L, inside U_q = 215.6 V, i.e. in the linear range). Error decay over two 1 ms windows from two periods after the step.
reproduces: "Fig. 4.10 (a): deadbeat with mixed feedback/feedforward linearization, nominal L̂ = L, T_LP = 3 T_s, 0 rpm"
seed_reports: "not much difference to the conventional deadbeat controller"
no_seed_number: "qualitative: 'not much difference to the conventional deadbeat' (Fig. 4.3 a); no number is printed"
seed: 1
T_s: 62.5e-6
duration: 0.02
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  deadbeat: {q: 0.5, T_LP: null}
references:
  i_q: [[0.0, 0.0], [0.002, 1.0]]
metrics: {signal: i_q, oscillation: true, window: 0.001}
