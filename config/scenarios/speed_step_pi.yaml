name: speed_step_pi
description: >
  Speed control cascade: speed PI (symmetric optimum on J, 1 kHz = every 16 periods) over the PI
  current loop, PMSM of Table B.1 on a free inertia J = 0.002 kg·m² (an assumption: the seed does not
  give the bench inertia), speed step 0 -> 500 rpm at 2 ms, torque limited to the rated 10.5 N·m.
reproduces: "Fig. 5.8 cascade structure (speed PI over the current loop), with the PI current controller"
seed_reports: "no figure with PI current control; the seed's speed steps (Fig. 5.11) use the MPC (later issue)"
no_seed_number: "not a seed figure: a PI current loop under a speed PI, which the seed never shows (its speed steps, Fig. 5.11 a, use the MPC)"
seed: 1
T_s: 62.5e-6
duration: 0.05
inverter: {limit: circle, u_max: 220.0, hold: ab}
load:
  mode: inertia
  J: 0.002
  load_torque: 0.0
controller: {type: pi, pi: {decoupling: true}}
speed_control:
  enabled: true
  decimation: 16
  tau_max: 10.5
references:
  speed_rpm: [[0.0, 0.0], [0.002, 500.0]]
metrics: {signal: speed}
