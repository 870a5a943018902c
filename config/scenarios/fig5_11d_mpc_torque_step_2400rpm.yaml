name: fig5_11d_mpc_torque_step_2400rpm
description: >
  MPC torque control (daqp QP), speed imposed at 2400 rpm by the load drive, torque step 0 -> 10 N·m
  at 5 ms, 8 kHz. Voltage circle 280 V: an assumption (the seed does not give the limit of these
  experiments; the paper's 250 V would make 2400 rpm infeasible in steady state with Table B.1).
reproduces: "Fig. 5.11 (d): MPC torque step at 2400 rpm, speed imposed"
seed_reports: "fast, smooth torque change, i_d decoupled from the i_q transient; i_d depends on speed (loss optimum); at 2400 rpm i_d is reduced during the transient (dynamic field weakening)"
seed: 1
T_s: 125.0e-6
duration: 0.015
inverter: {limit: circle, u_max: 280.0, hold: ab}
load: {mode: speed, speed_rpm: 2400}
controller: {type: mpc, mpc: {solver: daqp}}
references:
  torque: [[0.0, 0.0], [0.005, 10.0]]
metrics: {signal: torque, field_weakening: true}
seed_values:
  field_weakening.depth_A: {value: 0.5, bound: "at_least", class: "bound", note: "seed: i_sd is reduced during the torque transient (dynamic field weakening; the seed gives no depth: bound 0.5 A below its final value)"}
  voltage.u_applied_max_V: {value: 277.2, bound: "at_least", class: "bound", note: "seed: the voltage constraint is active (the most constraints of all cases): the applied voltage reaches 99 % of the assumed 280 V limit"}
  step.rise_time: {value: 0.002, bound: "at_most", class: "bound", note: "seed: with the field weakening the reference torque is reached within the prediction horizon of 2 ms (without it, it would not be)"}
