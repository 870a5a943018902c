name: fig5_9a_mpc_unconstrained_n5
description: >
  Flatness-based MPC (cost (5.10), w_L = 0.05, horizon 2 ms, 8 kHz), polynomial degree n = 5,
  unconstrained optimization; torque step 0 -> 10 N·m at 1 ms at standstill; current box |i_q| <= 7.32 A (tau <= 11 N·m),
  voltage circle 330 V as in the seed's simulation.
reproduces: "Fig. 5.9 (a): MPC step response, unconstrained optimization, n = 5, 0 rpm, tau <= 11 N·m, |u| <= 330 V"
seed_reports: "n = 5 faster than n = 3; constraints (QP) slow the response; LP closed loop virtually identical to QP, open-loop predictions differ at the horizon end"
seed: 1
T_s: 125.0e-6
duration: 0.006
inverter: {limit: circle, u_max: 330.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller:
  type: mpc
  mpc: {n: 5, solver: unconstrained, i_max: 7.32}
references:
  torque: [[0.0, 0.0], [0.001, 10.0]]
metrics: {signal: torque}
seed_values:
  step.rise_time: {value: 1, ordinal: true, order: "Fig. 5.9: rise time over the degree n (unconstrained)", class: "prediction", note: "seed: n = 5 much faster than n = 3 (rank 1 of 2)"}
