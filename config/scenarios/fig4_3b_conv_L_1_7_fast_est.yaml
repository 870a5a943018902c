name: fig4_3b_conv_L_1_7_fast_est
description: >
  Conventional deadbeat (q = 1, feedback linearization (3.31)) with fast estimator T_LP = 3 T_s, L̂ = 1.7L (both axes). i_q step 0 -> 1 A at 2 ms, zero speed (the seed gives no step height; 1 A keeps the first deadbeat voltage, 115 V nominal and 196 V at L̂ = 1.7L, inside U_q = 215.6 V, i.e. in the linear range). Error decay over two 1 ms windows from two periods after the step.
reproduces: "Fig. 4.3 (b): conventional deadbeat, L̂ = 1.7L, T_LP = 3 T_s, 0 rpm"
seed_reports: "the stability limit at L̂ = 1.7L with a fast disturbance estimator: too high control voltage, the too strong counteraction repeats, an undamped oscillation"
seed: 1
T_s: 62.5e-6
duration: 0.02
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  deadbeat: {q: 1.0, T_LP: null}
  scale: {L_d: 1.7, L_q: 1.7}
references:
  i_q: [[0.0, 0.0], [0.002, 1.0]]
metrics: {signal: i_q, oscillation: true, window: 0.001, analysis: true}
seed_values:
  oscillation.decay: {value: 1.0, class: prediction, note: "seed: undamped oscillation at its stated stability limit 1.7 L (decay = late / early error peak, 1 = undamped); the analysis puts the limit at 1.75 L, so at 1.7 L the oscillation decays slowly"}
  analysis.deadbeat_stability_limit: {value: 1.7, bound: "at_most", class: "closed_form", note: "closed form (Appendix D loop from the block equations, no emulation): the figure shows an undamped oscillation at 1.7 L, i.e. the limit at or below 1.7 L; ours is 1.76 L (1.75 Euler), so 1.7 L is stable and the oscillation decays: not reproduced, as the README says (the old ±10 % band passed 1.76 and answered another question)"}
  decay_vs_mixed: {path: oscillation.decay, value: 2, ordinal: true, order: "Fig. 4.3 (b) vs 4.10 (b): oscillation at 1.7 L", class: prediction, note: "seed: the conventional deadbeat oscillates undamped, the mixed one nearly not (rank 2 of 2)"}
