name: fig4_11a_mixed_2000rpm_fast_est_carrier_pwm
variant_of: fig4_11a_mixed_2000rpm_fast_est
description: >
  Variant with the inverter's switching within each period: regular-sampled symmetric carrier PWM with min/max zero sequence (= SVPWM), T_sw = 2 T_s = 125 µs (8 kHz, double update: the current sampled at every carrier peak and valley; the seed bench's ratio, section 5.1.2: 8 kHz sampling, 4 kHz switching), u_dc = 560 V (Appendix B: 325 V = u_dc/sqrt(3) with SVM; as the dead-time variants), the plant integrated exactly through the switching intervals: inverter.modulation carrier. Base: Deadbeat with mixed feedback/feedforward linearization (q = 0.5, (3.44)) with fast estimator T_LP = 3 T_s at 2000 rpm (100 Hz electrical); flux harmonics ψ_q6 = 1.33 mVs, ψ_q12 = 0.1 mVs (identified from the PI's Fig. 2.8 d, see fig2_8d_pi_2000rpm_harmonics; for this controller the ripple is a prediction), i_q step 0 -> 2 A at 5 ms as in Fig. 2.8 d, ripple over the last 10 ms (whole periods of 100 Hz); our back-EMF at 2000 rpm is 210 V, so the q voltage touches U_q = 215.6 V at the ripple peaks.
reproduces: "Fig. 4.11 (a): mixed deadbeat q = 0.5, T_LP = 3 T_s, 2000 rpm, with carrier PWM"
seed_reports: "the harmonics are compensated almost as well as with the conventional deadbeat of Fig. 4.4 and current tracking is very good; the performance loss of the mixed method is marginal (similar ripple, about 50 mA, 4.1.4)"
seed: 1
T_s: 62.5e-6
duration: 0.03
machine:
  harmonics:
    - {order: 6, psi_d: 0.0, psi_q: 0.00133, phase: 0.0}
    - {order: 12, psi_d: 0.0, psi_q: 0.0001, phase: 0.0}
inverter: {limit: circle, u_max: 220.0, hold: ab, u_dc: 560.0, modulation: carrier, switching_period: 125.0e-6}
load: {mode: speed, speed_rpm: 2000}
controller:
  type: deadbeat
  deadbeat: {q: 0.5, T_LP: null}
references:
  i_q: [[0.0, 0.0], [0.005, 2.0]]
metrics: {signal: i_q, ripple: true, tail: 0.01}
seed_values:
  ripple.i_q_rms_A: {value: 0.05, class: "calibrated", calibrated: "machine.harmonics: ψ_q6 = 1.33 mVs, ψ_q12 = 0.1 mVs, identified from Fig. 2.8 (d)'s 140 mA (fig2_8d_pi_2000rpm_harmonics) and inherited here: the ripple scales with them", note: "seed: similar ripple to the conventional deadbeat of Fig. 4.4, about 50 mA (4.1.4); same voltage-reserve remark as fig4_4"}
