name: fig2_5b_deadbeat_delay_comp
description: >
  Plain conventional deadbeat of section 2.5 (q = 1, no disturbance estimator, which the section does not have yet) with the delay compensation (2.29): the feedback is the prediction i[k+1|k]. Zero speed, i_q step 0 -> 1.2 A at 2 ms: the seed applies 140 V after the step, and L_q 1.2 A / T_s = 138 V.
reproduces: "Fig. 2.5 (b): deadbeat with delay compensation (Smith predictor)"
seed_reports: "after the reference step 140 V are applied, and as the feedback shows no change after one step, the voltage is applied again in the next step: a correct magnitude of double duration, an oscillation although the controller is correctly tuned (a); with the prediction (2.29) as feedback the step response is as desired, deadbeat (b)"
seed: 1
T_s: 62.5e-6
duration: 0.012
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  deadbeat: {q: 1.0, T_LP: null, estimator: false, delay_compensation: true}
references:
  i_q: [[0.0, 0.0], [0.002, 1.2]]
metrics: {signal: i_q, oscillation: true, window: 0.001}
seed_values:
  voltage.u_applied_max_V: {value: 140.0, class: calibrated, calibrated: "references.i_q: the step height 1.2 A was chosen so that L_q·1.2 A/T_s = 138 V comes near the seed's 140 V (the seed gives no step height)", note: "applied once, with the prediction (2.29) as feedback"}
  oscillation.sign_changes: {value: 1, class: bound, bound: at_most, note: "seed: the step response is as desired, deadbeat (no oscillation: at most one sign change of the error)"}
