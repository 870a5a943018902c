name: fig4_18b_im_conv_flux_step_0_9Vs_iron_loss
variant_of: fig4_18b_im_conv_flux_step_0_9Vs
description: >
  Variant with the iron-loss branch in the plant (machine.im.iron_loss: R_Fe = 1400 Ω of Table B.2, machine.im.params.R_fe, in parallel to the magnetizing branch of the T circuit, the loss model the optimizer's (6.3)/(6.7) assume); the controllers and the optimizer keep their model without the branch. Base:   Deadbeat rotor-flux control (4.12)-(4.14), delay-compensated (controller.im), with the
  deadbeat current controller q = 1.0, T_LP = 3 T_s: flux step 0.45 -> 0.9 Vs at 10 ms, zero
  torque, 0 rpm. Induction machine Table B.2 with main-flux saturation (a = 0.25, k = 3: tangential L_m at 0.9 Vs = 0.625 of the secant L_m the controller uses), premagnetized at 0.45 Vs, DC link 560 V (hexagon, assumed), dq rectangle 228 V per axis.
  i_sd* limited to [0, 7] A. The metric is the i_d error over the last window.
reproduces: "Fig. 4.18 (b): IM deadbeat flux control at 0.9 Vs, q = 1.0, with the iron-loss branch"
seed_reports: "undamped oscillations of current and voltage at 0.9 Vs (saturation); transfers to the q axis"
seed: 1
T_s: 62.5e-6
duration: 0.3
machine:
  type: im
  im:
    iron_loss: {enabled: true}
  initial: {psi_r: 0.45}
inverter: {limit: hexagon, u_dc: 560.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  u_limit: [228.0, 228.0]
  deadbeat: {q: 1.0, T_LP: null}
references:
  torque: 0.0
  psi_r: [[0.0, 0.45], [0.01, 0.9]]
metrics: {signal: i_d, oscillation: true, window: 0.1}
seed_values:
  oscillation.end: {value: 0.05, class: bound, bound: at_least, note: "seed: undamped current and voltage oscillation at 0.9 Vs with q = 1 (saturation); our plant stays stable (README: not reproduced)"}
