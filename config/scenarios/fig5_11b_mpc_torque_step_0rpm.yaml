name: fig5_11b_mpc_torque_step_0rpm
description: >
  MPC torque control (daqp QP), speed imposed at 0 rpm by the load drive, torque step 0 -> 10 N·m
  at 5 ms, 8 kHz. Voltage circle 280 V: an assumption (the seed does not give the limit of these
  experiments; the paper's 250 V would make 2400 rpm infeasible in steady state with Table B.1).
reproduces: "Fig. 5.11 (b): MPC torque step at 0 rpm, speed imposed"
seed_reports: "fast, smooth torque change, i_d decoupled from the i_q transient; i_d depends on speed (loss optimum); at 2400 rpm i_d is reduced during the transient (dynamic field weakening)"
seed: 1
T_s: 125.0e-6
duration: 0.015
inverter: {limit: circle, u_max: 280.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller: {type: mpc, mpc: {solver: daqp}}
references:
  torque: [[0.0, 0.0], [0.005, 10.0]]
metrics: {signal: torque, field_weakening: true}
seed_values:
  field_weakening.depth_A: {value: 0.1, bound: "at_most", class: "bound", note: "seed: the i_q step does not affect i_d at 0 rpm (no dip; bound 0.1 A, the metric's threshold)"}
