name: fig4_10b_mixed_L_1_7_fast_est
description: >
  Deadbeat with mixed feedback/feedforward linearization (q = 0.5, (3.44)) with fast estimator T_LP = 3 T_s, L̂ = 1.7L (both axes). i_q step 0 -> 1 A at 2 ms, zero speed (the seed gives no step height; 1 A keeps the first deadbeat voltage, 115 V nominal and 196 V at L̂ = 1.7L, inside U_q = 215.6 V, i.e. in the linear range). Error decay over two 1 ms windows from two periods after the step.
reproduces: "Fig. 4.10 (b): deadbeat with mixed feedback/feedforward linearization, L̂ = 1.7L, T_LP = 3 T_s, 0 rpm"
seed_reports: "the overshoot remains for two sampling steps and is then controlled to the reference by deadbeat controller and estimator together, nearly no oscillation in contrast to the conventional controller"
seed: 1
T_s: 62.5e-6
duration: 0.02
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  deadbeat: {q: 0.5, T_LP: null}
  scale: {L_d: 1.7, L_q: 1.7}
references:
  i_q: [[0.0, 0.0], [0.002, 1.0]]
metrics: {signal: i_q, oscillation: true, window: 0.001, analysis: true}
seed_values:
  analysis.deadbeat_stability_limit: {value: 3.0, class: misprint, model: analysis.deadbeat_stability_limit_euler, note: "seed: '(1 + 1/q) L = 3 L' for q = 0.5 with T_LP = 3 T_s; its own Appendix D equations give 2.08 L with that estimator and 3 L only without it (analysis.deadbeat_stability_limit_no_estimator)"}
  decay_vs_mixed: {path: oscillation.decay, value: 1, ordinal: true, order: "Fig. 4.3 (b) vs 4.10 (b): oscillation at 1.7 L", class: prediction, note: "seed: nearly no oscillation (rank 1 of 2)"}
