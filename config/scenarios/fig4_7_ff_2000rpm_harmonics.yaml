name: fig4_7_ff_2000rpm_harmonics
description: >
  Deadbeat with feedforward linearization (q = 0, (3.37)) with fast estimator T_LP = 3 T_s at 2000 rpm (100 Hz electrical), correct L̂ and R̂; flux harmonics ψ_q6 = 1.33 mVs, ψ_q12 = 0.1 mVs (identified from the PI's Fig. 2.8 d, see fig2_8d_pi_2000rpm_harmonics; for this controller the ripple is a prediction), i_q step 0 -> 2 A at 30 ms, ripple over the last 10 ms (whole periods of 100 Hz); our back-EMF at 2000 rpm is 210 V, so the q voltage touches U_q = 215.6 V at the ripple peaks. Without feedback, the start-up from i = 0 at 2000 rpm excites a slowly decaying 100 Hz oscillation between i_d and i_q (about 200 mA RMS still at 20-30 ms), hence the later step and the longer record: the ripple over 50-60 ms is the stationary one.
reproduces: "Fig. 4.7 (a): deadbeat with feedforward linearization, correct L̂ and R̂, T_LP = 3 T_s, 2000 rpm"
seed_reports: "the estimator compensates the harmonics less well (smaller voltage than in Fig. 4.4) and current tracking becomes very poor; a ripple of more than 100 mA RMS from harmonics and cross-coupling, with an oscillating interaction between i_d and i_q (4.1.4)"
seed: 1
T_s: 62.5e-6
duration: 0.06
machine:
  harmonics:
    - {order: 6, psi_d: 0.0, psi_q: 0.00133, phase: 0.0}
    - {order: 12, psi_d: 0.0, psi_q: 0.0001, phase: 0.0}
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 2000}
controller:
  type: deadbeat
  deadbeat: {q: 0.0, T_LP: null}
references:
  i_q: [[0.0, 0.0], [0.03, 2.0]]
metrics: {signal: i_q, ripple: true, tail: 0.01}
seed_values:
  ripple.i_q_rms_A: {value: 0.1, bound: "at_least", class: "calibrated", calibrated: "machine.harmonics: ψ_q6 = 1.33 mVs, ψ_q12 = 0.1 mVs, identified from Fig. 2.8 (d)'s 140 mA (fig2_8d_pi_2000rpm_harmonics) and inherited here: the ripple scales with them", note: "seed: more than 100 mA RMS"}
