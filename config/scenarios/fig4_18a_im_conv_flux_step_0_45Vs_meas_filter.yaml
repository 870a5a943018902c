name: fig4_18a_im_conv_flux_step_0_45Vs_meas_filter
variant_of: fig4_18a_im_conv_flux_step_0_45Vs
description: >
  Variant with an analog first-order anti-aliasing filter T_f = 23 µs per phase in front of the current A/D converter (sensor.filter_time_constant; the seed names no filter, Appendix B only a current transducer and two A/D converters). T_f is calibrated on Fig. 2.8 (a): it is the value that gives the PI's 40.4 % overshoot there (23 µs ≈ T_s/2.7, corner 6.9 kHz near the Nyquist frequency 8 kHz). A check against the seed's stable case: not fitted to this figure. Base: Deadbeat rotor-flux control (4.12)-(4.14), delay-compensated (controller.im), with the deadbeat current controller q = 1.0, T_LP = 3 T_s: flux step 0.2 -> 0.45 Vs at 10 ms, zero torque, 0 rpm. Induction machine Table B.2 with main-flux saturation (a = 0.25, k = 3: tangential L_m at 0.9 Vs = 0.625 of the secant L_m the controller uses), premagnetized at 0.2 Vs, DC link 560 V (hexagon, assumed), dq rectangle 228 V per axis. i_sd* limited to [0, 7] A. The metric is the i_d error over the last window.
reproduces: "Fig. 4.18 (a): IM deadbeat flux control at 0.45 Vs, q = 1.0, with measurement filter"
seed_reports: stable
seed: 1
T_s: 6.25e-05
duration: 0.3
machine:
  type: im
  initial: {psi_r: 0.2}
inverter: {limit: hexagon, u_dc: 560.0, hold: ab}
sensor: {filter_time_constant: 2.3e-05}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  u_limit: [228.0, 228.0]
  deadbeat: {q: 1.0, T_LP: null}
references:
  torque: 0.0
  psi_r:
  - [0.0, 0.2]
  - [0.01, 0.45]
metrics: {signal: i_d, oscillation: true, window: 0.1}
seed_values:
  oscillation.end: {value: 0.05, class: bound, bound: at_most, note: 'seed: stable (any stable loop meets this bound)'}
