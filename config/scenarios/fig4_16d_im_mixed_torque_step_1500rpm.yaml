name: fig4_16d_im_mixed_torque_step_1500rpm
description: >
  Proposed mixed deadbeat (q = 0.5, T_LP = 3 T_s) on the
  induction machine: torque step 0 -> rated 7.4 N·m at 5 ms, 1500 rpm imposed. Induction machine Table B.2 with main-flux saturation (a = 0.25, k = 3: tangential L_m at 0.9 Vs = 0.625 of the secant L_m the controller uses), premagnetized at 0.9 Vs, i_sd* = 0.9 Vs / L_m (no flux control: this figure is about current control), DC link 560 V (hexagon, assumed), dq rectangle 228 V per axis.
  Model error: the current controller's σL_s is twice the plant's (controller.im.sigma_Ls_scale
  = 2). The seed attributes its L̂ > L to saturation (secant L_m above the tangential one);
  in the T-model the current loop's gain σL_s barely depends on L_m (19.6 -> 19.4 mH at
  0.9 Vs), so main-flux saturation alone leaves q = 1 stable here (see README), and the
  dynamic-gain error is imposed explicitly instead.
reproduces: "Fig. 4.16 (d): IM torque step zero to rated, q = 0.5, 1500 rpm"
seed_reports: "the instability does not appear at all; performance identical"
seed: 1
T_s: 62.5e-6
duration: 0.05
machine:
  type: im
  initial: {psi_r: 0.9}
inverter: {limit: hexagon, u_dc: 560.0, hold: ab}
load: {mode: speed, speed_rpm: 1500}
controller:
  type: deadbeat
  u_limit: [228.0, 228.0]
  deadbeat: {q: 0.5, T_LP: null}
  im: {sigma_Ls_scale: 2.0, flux_control: false}
references:
  torque: [[0.0, 0.0], [0.005, 7.4]]
  psi_r: 0.9
metrics: {signal: i_q, oscillation: true, window: 0.02}
seed_values:
  oscillation.late: {value: 0.05, bound: "at_most", class: "calibrated", calibrated: "controller.im.sigma_Ls_scale: 2, the model error imposed to produce Fig. 4.16 (a)'s oscillation (fig4_16a_im_conv_torque_step_0rpm) and inherited here", note: "seed: the instability does not appear at all (with the imposed σ̂L_s = 2σL_s of fig4_16a)"}
