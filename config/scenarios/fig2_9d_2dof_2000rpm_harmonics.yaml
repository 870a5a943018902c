name: fig2_9d_2dof_2000rpm_harmonics
description: >
  2DoF (model feedforward + PI on the delayed reference) at 2000 rpm (100 Hz electrical) with spatial flux harmonics (6th and 12th in
  the dq frame), i_q step 0 -> 1 A at 5 ms. The seed gives no harmonic amplitudes: ψ_q6 = 1.33 mVs (0.4 % of ψ_PM)
  was identified from Fig. 2.8 (d) (PI ripple 140 mA RMS on q, 50 mA on d), so for the plain PI
  that ripple is a calibration, not a prediction; every other controller's ripple is a prediction.
reproduces: "Fig. 2.9 (d): 2DoF (feedforward + PI), symmetric optimum, 2000 rpm, flux harmonics"
seed_reports: "disturbance (harmonic ripple) response identical to the sole PI"
seed: 1
T_s: 62.5e-6
duration: 0.03
machine:
  harmonics:
    - {order: 6, psi_d: 0.0, psi_q: 0.00133, phase: 0.0}
    - {order: 12, psi_d: 0.0, psi_q: 0.0001, phase: 0.0}
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 2000}
controller: {type: pi, pi: {two_dof: true}}
references:
  i_q: [[0.0, 0.0], [0.005, 1.0]]
metrics: {signal: i_q}
seed_values:
  step.ripple_rms: {value: 0.14, rel_tol: 0.05, relative_to: "fig2_8d_pi_2000rpm_harmonics", class: "identity", note: "identity: a two-degree-of-freedom controller shapes only the reference path; its feedback is the PI's, so the harmonic ripple (a disturbance response) is the PI's for any correct implementation, whatever the bench does (the seed: 'identical to the sole PI')"}
