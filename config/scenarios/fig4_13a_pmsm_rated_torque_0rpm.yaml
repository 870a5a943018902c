name: fig4_13a_pmsm_rated_torque_0rpm
description: >
  Proposed deadbeat (q = 0.5, T_LP = 3 T_s = 0.1875 ms at 16 kHz, nominal Table B.1 parameters) at zero speed: torque reference 0 -> 10.5 N·m (rated, i_q* = 6.99 A) and simultaneously i_d 0 -> -4 A at 2 ms (the i_d step is the one of Fig. 4.13 d; at 2000 rpm it is what makes rated torque reachable: with i_d = 0 the steady q voltage 216.4 V exceeds U_q = 215.6 V). Flux harmonics as in Fig. 2.8 d. The controller converts torque to i_q without reluctance torque, so with i_d = -4 A the air-gap torque settles at 10.8 N·m.
reproduces: "Fig. 4.13 (a): proposed deadbeat q = 0.5, T_LP = 3 T_s, PMSM, zero to rated torque with i_d step, 0 rpm"
seed_reports: "a reference step from zero to nominal torque at zero speed: the sum of u_Rq and ê_q is at the maximum voltage during the transient; the estimator is active because of small parameter uncertainties"
seed: 1
T_s: 62.5e-6
duration: 0.01
machine:
  harmonics:
    - {order: 6, psi_d: 0.0, psi_q: 0.00133, phase: 0.0}
    - {order: 12, psi_d: 0.0, psi_q: 0.0001, phase: 0.0}
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  deadbeat: {q: 0.5, T_LP: null}
references:
  torque: [[0.0, 0.0], [0.002, 10.5]]
  i_d: [[0.0, 0.0], [0.002, -4.0]]
metrics: {signal: torque}
seed_values:
  voltage.u_applied_max_V: {value: 215.0, bound: "at_least", class: "bound", note: "seed: u_Rq + ê_q at the maximum voltage during the transient (the step needs about 806 V); bound: the applied voltage reaches U_q = 215.6 V of the 220 V circle (215 V)"}
