name: fig4_6b_ff_L_1_7_fast_est
description: >
  Deadbeat with feedforward linearization (q = 0, (3.37)) with fast estimator T_LP = 3 T_s, L̂ = 1.7L (both axes). i_q step 0 -> 1 A at 2 ms, zero speed (the seed gives no step height; 1 A keeps the first deadbeat voltage, 115 V nominal and 196 V at L̂ = 1.7L, inside U_q = 215.6 V, i.e. in the linear range). Error decay over two 1 ms windows from two periods after the step.
reproduces: "Fig. 4.6 (b): deadbeat with feedforward linearization, L̂ = 1.7L, T_LP = 3 T_s, 0 rpm"
seed_reports: "an overshoot of +70 % (which the two-step delay cannot reduce) corrected by the disturbance estimator with three negative steps on ê, no oscillation"
seed: 1
T_s: 62.5e-6
duration: 0.02
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  deadbeat: {q: 0.0, T_LP: null}
  scale: {L_d: 1.7, L_q: 1.7}
references:
  i_q: [[0.0, 0.0], [0.002, 1.0]]
metrics: {signal: i_q, oscillation: true, window: 0.001, analysis: true}
seed_values:
  step.overshoot: {value: 70.0, class: "identity", note: "identity: with feedforward linearization (q = 0) the first step applies L̂/L = 1.7 of the step, so the overshoot is Δ = 0.7 (70 %) for any correct feedforward loop, whatever the bench does"}
  analysis.deadbeat_stability_limit: {value: 4.0, class: "closed_form", note: "closed form (Appendix D loop from the block equations, no emulation): stable up to 4 L for the feedforward linearization (q = 0) with T_LP = 3 T_s"}
