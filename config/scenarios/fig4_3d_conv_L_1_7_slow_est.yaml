name: fig4_3d_conv_L_1_7_slow_est
description: >
  Conventional deadbeat (q = 1, feedback linearization (3.31)) with slow estimator T_LP = 2 ms, L̂ = 1.7L (both axes). i_q step 0 -> 1 A at 2 ms, zero speed (the seed gives no step height; 1 A keeps the first deadbeat voltage, 115 V nominal and 196 V at L̂ = 1.7L, inside U_q = 215.6 V, i.e. in the linear range). Error decay over two 1 ms windows from two periods after the step.
reproduces: "Fig. 4.3 (d): conventional deadbeat, L̂ = 1.7L, T_LP = 2 ms, 0 rpm"
seed_reports: "as the stability limit is at Δ ≈ 1 (L̂ = 2L), a badly damped oscillation appears"
no_seed_number: "qualitative: a badly damped oscillation; the seed's 'limit at Δ ≈ 1 (L̂ = 2L)' for the slow estimator is a statement of Appendix D, not a value of the figure"
seed: 1
T_s: 62.5e-6
duration: 0.02
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  deadbeat: {q: 1.0, T_LP: 0.002}
  scale: {L_d: 1.7, L_q: 1.7}
references:
  i_q: [[0.0, 0.0], [0.002, 1.0]]
metrics: {signal: i_q, oscillation: true, window: 0.001}
