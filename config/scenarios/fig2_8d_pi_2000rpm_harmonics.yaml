name: fig2_8d_pi_2000rpm_harmonics
description: >
  PI symmetric optimum at 2000 rpm (100 Hz electrical) with spatial flux harmonics (6th and 12th in
  the dq frame), i_q step 0 -> 2 A at 5 ms. The seed gives no harmonic amplitudes: the values here
  are a plant assumption of this project (ψ_6 of about 0.6 % of ψ_PM), documented in the README.
reproduces: "Fig. 2.8 (d): PI, symmetric optimum, 2000 rpm, flux harmonics"
seed_reports: "600 Hz current ripple (6 x 100 Hz), about 140 mA RMS on q and 50 mA RMS on d"
seed: 1
T_s: 62.5e-6
duration: 0.03
machine:
  harmonics:
    - {order: 6, psi_d: 0.0007, psi_q: 0.002, phase: 0.0}
    - {order: 12, psi_d: 0.0001, psi_q: 0.0003, phase: 0.5}
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 2000}
controller: {type: pi}
references:
  i_q: [[0.0, 0.0], [0.005, 2.0]]
metrics: {signal: i_q}
