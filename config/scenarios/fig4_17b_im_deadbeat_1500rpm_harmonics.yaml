name: fig4_17b_im_deadbeat_1500rpm_harmonics
description: >
  Induction machine at 1500 rpm (25 Hz) with a 6th flux harmonic in the stator-field frame
  (150 Hz in dq; psi_q = 14.1 mVs, about 1.6 % of rated flux: the amplitude that gives 0.200 A
  peak-to-peak with the PI, a calibration to the seed's PI number, the deadbeat number is then a
  prediction). Proposed deadbeat q = 0.5, T_LP = 3 T_s, i_sd* = 0.9 Vs / L_m. Premagnetized at 0.9 Vs, torque step 0 -> 7.4 N·m at 5 ms; ripple over the last 20 ms (three 150 Hz periods). Saturating Table B.2, DC link 560 V (assumed).
reproduces: "Fig. 4.17 (b): IM harmonic effects at 1500 rpm, deadbeat q = 0.5"
seed_reports: "less than 0.1 A with the deadbeat controller"
seed: 1
T_s: 62.5e-6
duration: 0.06
machine:
  type: im
  initial: {psi_r: 0.9}
  harmonics: [{order: 6, psi_d: 0.0, psi_q: 0.0141, phase: 0.0}]
inverter: {limit: hexagon, u_dc: 560.0, hold: ab}
load: {mode: speed, speed_rpm: 1500}
controller:
  type: deadbeat
  u_limit: [228.0, 228.0]
  deadbeat: {q: 0.5, T_LP: null}
  im: {flux_control: false}
references:
  torque: [[0.0, 0.0], [0.005, 7.4]]
  psi_r: 0.9
metrics: {signal: i_q, ripple: true, tail: 0.02}
seed_values:
  ripple.i_q_p2p_A: {value: 0.1, bound: "at_most", class: "calibrated", calibrated: "machine.harmonics: the 6th harmonic's ψ_q identified from Fig. 4.17 (a)'s 0.2 A (fig4_17a_im_pi_1500rpm_harmonics) and inherited here: the ripple scales with it", note: "seed: less than 0.1 A with the deadbeat controller"}
