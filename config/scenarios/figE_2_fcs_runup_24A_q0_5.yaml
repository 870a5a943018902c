name: figE_2_fcs_runup_24A_q0_5
description: >
  Finite-control-set predictive torque control (Appendix E) on the Merkes MT4 0530
  (R = 2.2 Ω, L_d = 10 mH, L_q = 14 mH, n_p = 3; ψ_PM = 0.2222 Vs assumed: 1 N·m/A) with
  saturating q axis (incremental L_q 12.5 mH at 10 A, 5.6 mH at 24 A; the controller
  keeps 14 mH), two-level inverter 560 V, 32.5 kHz, one-step cost (i_q - i_q*)² + i_d²,
  delay compensation, mixed initial condition q = 0.5 with the reference governor.
  Speed PI cascade (every 10 periods, symmetric optimum for J = 2e-3 kg·m², assumed),
  run-up 0 -> 3000 rpm with the current (torque) limit 24 A.
reproduces: "Fig. E.2: FCS run-up 0 -> 3000 rpm, current limit 24 A, q = 0.5"
seed_reports: "at 24 A a ripple peak at 6-7 kHz in the i_q spectrum, which disappears at q = 0.2; step response unchanged"
no_seed_number: "qualitative: at q = 0.5 the 6-7 kHz peak changes little (the number is the q = 1 peak, figE_2_fcs_runup_24A_q1_0)"
seed: 1
T_s: 30.769e-6
duration: 0.04
machine:
  params: {R_s: 2.2, L_d: 0.010, L_q: 0.014, psi_pm: 0.2222222222222222, n_p: 3, k_fe: 0.0,
            i_rated: 5.3, tau_rated: 5.3, speed_rated_rpm: 3000.0, u_rated: 560.0}
  saturation_q: {enabled: true, psi_knee: 0.35, order: 4.0}
inverter: {limit: hexagon, u_dc: 560.0, hold: ab}
load: {mode: inertia, J: 2.0e-3}
controller:
  type: fcs
  fcs: {q: 0.5, governor: true}
references:
  speed_rpm: [[0.0, 3000.0]]
speed_control: {enabled: true, decimation: 10, K_p: 1.9118, T_i: 2.0923e-3, tau_max: 24.0}
metrics: {signal: speed, spectrum: true, window: 0.003, band: [2000.0, 16000.0]}
