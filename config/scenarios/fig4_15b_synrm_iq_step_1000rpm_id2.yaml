name: fig4_15b_synrm_iq_step_1000rpm_id2
description: >
  SynRM (drive_ros.core.synrm: Hinkkanen power-function flux model with saturation and
  cross-saturation, assumed machine, see its docstring) with the seed's deadbeat tuning
  q = 0.25 (d) / 0.125 (q), T_LP = 6 T_s = 0.375 ms on the linear model L_d = 350 mH,
  L_q = 280 mH. Small-signal step i_q 0 -> 0.5 A at 10 ms, i_d = 2 A
  (saturated), 1000 rpm imposed by the load drive.
reproduces: "Fig. 4.15 (b): SynRM small-signal i_q step at i_sd = 2 A, 1000 rpm"
seed_reports: "the response is very fast and reliable (no numbers given)"
seed: 1
T_s: 62.5e-6
duration: 0.06
machine:
  type: synrm
  initial: {i_d: 2.0}
inverter: {limit: hexagon, u_dc: 560.0, hold: ab}
load: {mode: speed, speed_rpm: 1000}
controller:
  type: deadbeat
  deadbeat: {q: [0.25, 0.125], T_LP: 375.0e-6}
references:
  i_d: 2.0
  i_q: [[0.0, 0.0], [0.01, 0.5]]
metrics: {signal: i_q, oscillation: true, window: 0.02}
seed_values:
  oscillation.late: {value: 0.01, class: bound, bound: at_most, note: "seed: very fast and reliable, no sustained oscillation (late error at most 0.01 A; any stable loop meets this bound, the seed gives no number for 'very fast')"}
