name: fig4_4_conv_2000rpm_harmonics
description: >
  Conventional deadbeat (q = 1, feedback linearization (3.31)) with fast estimator T_LP = 3 T_s at 2000 rpm (100 Hz electrical), correct L̂ and R̂; flux harmonics ψ_q6 = 1.33 mVs, ψ_q12 = 0.1 mVs (identified from the PI's Fig. 2.8 d, see fig2_8d_pi_2000rpm_harmonics; for this controller the ripple is a prediction), i_q step 0 -> 2 A at 5 ms as in Fig. 2.8 d, ripple over the last 10 ms (whole periods of 100 Hz); our back-EMF at 2000 rpm is 210 V, so the q voltage touches U_q = 215.6 V at the ripple peaks.
reproduces: "Fig. 4.4 (a): conventional deadbeat, correct L̂ and R̂, T_LP = 3 T_s, 2000 rpm"
seed_reports: "current tracking very good; a 600 Hz component in ê (the compensated flux harmonics); i_d well maintained at 0 A during the i_q transient; remaining ripple about 50 mA RMS (4.1.4), against 140 mA of the PI"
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
  deadbeat: {q: 1.0, T_LP: null}
references:
  i_q: [[0.0, 0.0], [0.005, 2.0]]
metrics: {signal: i_q, ripple: true, tail: 0.01}
seed_values:
  ripple.i_q_rms_A: {value: 0.05, class: "calibrated", calibrated: "machine.harmonics: ψ_q6 = 1.33 mVs, ψ_q12 = 0.1 mVs, identified from Fig. 2.8 (d)'s 140 mA (fig2_8d_pi_2000rpm_harmonics) and inherited here: the ripple scales with them", note: "remaining ripple about 50 mA RMS (4.1.4; axis not stated, compared with i_q); our back-EMF of 210 V (Table B.1) leaves little reserve below U_q = 215.6 V, the q voltage touches the limit at the ripple peaks"}
