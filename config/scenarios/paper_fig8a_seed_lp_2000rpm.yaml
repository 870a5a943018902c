name: paper_fig8a_seed_lp_2000rpm
description: >
  QP vs LP comparison of the EPE paper's Fig. 8: MPC torque step 0 -> 10 N·m at 5 ms with speed
  imposed at 2000 rpm, solver seed_lp, voltage circle 280 V (assumption, see fig5_11*).
reproduces: "EPE paper Fig. 8 (a): torque step at 2000 rpm, solver seed_lp"
seed_reports: "(a) 2000 rpm: no real difference between QP and LP; (b) 2400 rpm: with QP the dynamic field weakening is much more intense and of longer duration"
no_seed_number: "qualitative: at 2000 rpm 'no real difference' between QP and LP (paper Fig. 8 a); no number is printed"
seed: 1
T_s: 125.0e-6
duration: 0.015
inverter: {limit: circle, u_max: 280.0, hold: ab}
load: {mode: speed, speed_rpm: 2000}
controller: {type: mpc, mpc: {solver: seed_lp}}
references:
  torque: [[0.0, 0.0], [0.005, 10.0]]
metrics: {signal: torque}
