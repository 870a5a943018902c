name: fig2_8d_pi_2000rpm_harmonics
description: >
  PI symmetric optimum at 2000 rpm (100 Hz electrical) with spatial flux harmonics (6th and 12th in
  the dq frame), i_q step 0 -> 2 A at 5 ms. The seed gives no harmonic amplitudes: ψ_q6 = 1.33 mVs (0.4 % of ψ_PM)
  was identified from Fig. 2.8 (d) (PI ripple 140 mA RMS on q, 50 mA on d), so for the plain PI
  that ripple is a calibration, not a prediction; every other controller's ripple is a prediction.
reproduces: "Fig. 2.8 (d): PI, symmetric optimum, 2000 rpm, flux harmonics"
seed_reports: "600 Hz current ripple (6 x 100 Hz), about 140 mA RMS on q and 50 mA RMS on d"
seed: 1
T_s: 62.5e-6
duration: 0.03
machine:
  harmonics:
    - {order: 6, psi_d: 0.0, psi_q: 0.00133, phase: 0.0}
    - {order: 12, psi_d: 0.0, psi_q: 0.0001, phase: 0.0}
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 2000}
controller: {type: pi}
references:
  i_q: [[0.0, 0.0], [0.005, 2.0]]
metrics: {signal: i_q}
seed_values:
  step.ripple_rms: {value: 0.14, class: calibrated, calibrated: "machine.harmonics: ψ_q6 = 1.33 mVs, ψ_q12 = 0.1 mVs identified from this figure's 140 mA (the seed gives no harmonic amplitudes)", note: "140 mA RMS on q: the i_q RMS about its mean over the last 20 % after the step"}
