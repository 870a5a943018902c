name: fig4_13b_pmsm_rated_torque_2000rpm
description: >
  Proposed deadbeat (q = 0.5, T_LP = 3 T_s = 0.1875 ms at 16 kHz, nominal Table B.1 parameters) at 2000 rpm (100 Hz electrical): torque reference 0 -> 10.5 N·m (rated, i_q* = 6.99 A) and simultaneously i_d 0 -> -4 A at 10 ms (the i_d step is the one of Fig. 4.13 d; at 2000 rpm it is what makes rated torque reachable: with i_d = 0 the steady q voltage 216.4 V exceeds U_q = 215.6 V). Flux harmonics as in Fig. 2.8 d. The controller converts torque to i_q without reluctance torque, so with i_d = -4 A the air-gap torque settles at 10.8 N·m. The step is at 10 ms, after the start-up transient in which the estimator learns the 210 V back-EMF from ê = 0.
reproduces: "Fig. 4.13 (b, c, d): proposed deadbeat q = 0.5, T_LP = 3 T_s, PMSM, zero to rated torque with i_d step, 2000 rpm"
seed_reports: "the same at 2000 rpm: because of the back-EMF (about 150 V) u_Rq is smaller and the transient is slower; ê_q compensates the flux harmonics (600 Hz), remaining current ripple less than about 100 mA (1.25 % of the rated current, (c)); with a simultaneous step i_sd 0 -> -4 A (d) performance deteriorates during the transient but is still convincing"
seed: 1
T_s: 62.5e-6
duration: 0.025
machine:
  harmonics:
    - {order: 6, psi_d: 0.0, psi_q: 0.00133, phase: 0.0}
    - {order: 12, psi_d: 0.0, psi_q: 0.0001, phase: 0.0}
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 2000}
controller:
  type: deadbeat
  deadbeat: {q: 0.5, T_LP: null}
references:
  torque: [[0.0, 0.0], [0.01, 10.5]]
  i_d: [[0.0, 0.0], [0.01, -4.0]]
metrics: {signal: torque, ripple: true, tail: 0.01}
seed_values:
  ripple.i_q_rms_A: {value: 0.1, bound: "at_most", class: "calibrated", calibrated: "machine.harmonics: ψ_q6 = 1.33 mVs, ψ_q12 = 0.1 mVs, identified from Fig. 2.8 (d)'s 140 mA (fig2_8d_pi_2000rpm_harmonics) and inherited here: the ripple scales with them", note: "seed: remaining ripple less than about 100 mA (1.25 % of the rated current, Fig. 4.13 c)"}
