name: demo
description: >
  Merkes MT5 1050 PMSM (Table B.1); the load drive (speed mode) ramps it up to 2000 rpm in 30 ms
  while the PI current control (symmetric optimum, T_n = 8 T_s, V_R = L/(4 T_s), 16 kHz) holds
  i = 0 against the rising back-EMF; then a torque step 0 -> 5 N·m at 40 ms (i_q* = 3.33 A).
reproduces: "Section 2.7 / Fig. 2.8: PI current control, symmetric optimum, step at 2000 rpm (no flux harmonics)"
seed_reports: "Fig. 2.8a: 40.4 % overshoot measured at 0 rpm; (2.37) gives about 31 % (see README, Seed numbers)"
no_seed_number: "not a seed figure: the demonstration scenario (the PI of Fig. 2.8 a at 16 kHz)"
seed: 1
T_s: 62.5e-6
duration: 0.05
machine:
  type: pmsm
inverter:
  limit: circle
  u_max: 220.0
  hold: ab
load:
  mode: speed
  speed_rpm: [[0.0, 0.0], [0.03, 2000.0]]
  interp: linear
controller:
  type: pi
  pi:
    decoupling: false
references:
  torque: [[0.0, 0.0], [0.04, 5.0]]
metrics:
  signal: i_q
