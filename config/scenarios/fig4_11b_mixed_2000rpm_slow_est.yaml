name: fig4_11b_mixed_2000rpm_slow_est
description: >
  Deadbeat with mixed feedback/feedforward linearization (q = 0.5, (3.44)) with slow estimator T_LP = 2 ms at 2000 rpm (100 Hz electrical); flux harmonics ψ_q6 = 1.33 mVs, ψ_q12 = 0.1 mVs (identified from the PI's Fig. 2.8 d, see fig2_8d_pi_2000rpm_harmonics; for this controller the ripple is a prediction), i_q step 0 -> 2 A at 5 ms as in Fig. 2.8 d, ripple over the last 10 ms (whole periods of 100 Hz); our back-EMF at 2000 rpm is 210 V, so the q voltage touches U_q = 215.6 V at the ripple peaks.
reproduces: "Fig. 4.11 (b): mixed deadbeat q = 0.5, T_LP = 2 ms, 2000 rpm"
seed_reports: "the bandwidth of the slow estimator is not sufficient to compensate the flux harmonics, resulting in a current ripple: the harmonics are compensated by the disturbance estimator to the major part, not by the deadbeat controller"
no_seed_number: "qualitative: a current ripple, compensated mostly by the estimator; no ripple value is printed"
seed: 1
T_s: 62.5e-6
duration: 0.03
machine:
  harmonics:
    - {order: 6, psi_d: 0.0, psi_q: 0.00133, phase: 0.0}
    - {order: 12, psi_d: 0.0, psi_q: 0.0001, phase: 0.0}
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 2000}
controller:
  type: deadbeat
  deadbeat: {q: 0.5, T_LP: 0.002}
references:
  i_q: [[0.0, 0.0], [0.005, 2.0]]
metrics: {signal: i_q, ripple: true, tail: 0.01}
