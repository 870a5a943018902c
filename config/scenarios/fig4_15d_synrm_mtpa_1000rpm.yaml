name: fig4_15d_synrm_mtpa_1000rpm
description: >
  SynRM, seed deadbeat tuning (q = 0.25/0.125, T_LP = 6 T_s): premagnetization i_d 0 -> 1 A at
  5 ms, then rated current at the MTPA angle 60° (i_q 0 -> sqrt(3) A at 30 ms, |i| = 2 A), 1000 rpm.
  The end point (1, sqrt(3)) A is rated torque of the model (1.67 N·m).
reproduces: "Fig. 4.15 (d): SynRM, premagnetization and zero to maximum torque at 60°, 1000 rpm"
seed_reports: "because of the strong saturation at rated current, the command voltage oscillates slightly"
no_seed_number: "qualitative: as (c) at 1000 rpm; no number is printed"
seed: 1
T_s: 62.5e-6
duration: 0.08
machine: {type: synrm}
inverter: {limit: hexagon, u_dc: 560.0, hold: ab}
load: {mode: speed, speed_rpm: 1000}
controller:
  type: deadbeat
  deadbeat: {q: [0.25, 0.125], T_LP: 375.0e-6}
references:
  i_d: [[0.0, 0.0], [0.005, 1.0]]
  i_q: [[0.0, 0.0], [0.03, 1.7320508075688772]]
metrics: {signal: i_q, oscillation: true, window: 0.02}
