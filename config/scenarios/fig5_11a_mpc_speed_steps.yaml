name: fig5_11a_mpc_speed_steps
description: >
  Speed PI (symmetric optimum on J, every 8 periods = 1 kHz) over the MPC torque controller
  (Fig. 5.8), load drive deactivated: free inertia J = 0.01 kg·m² (an assumption: the seed does not
  give the bench inertia), speed steps 0 -> 1000 rpm at 10 ms and -> 2000 rpm at 150 ms, 8 kHz,
  voltage circle 280 V (assumption, see fig5_11b).
reproduces: "Fig. 5.11 (a): speed steps 0 -> 1000 -> 2000 rpm with the PI speed loop over the MPC"
seed_reports: "torque increased rapidly by a high but feasible voltage peak; i_d depends on the speed (losses at 2000 rpm reduced by about 2.5 %)"
seed: 1
T_s: 125.0e-6
duration: 0.3
inverter: {limit: circle, u_max: 280.0, hold: ab}
load: {mode: inertia, J: 0.01, load_torque: 0.0}
controller: {type: mpc, mpc: {solver: daqp}}
speed_control: {enabled: true, decimation: 8, tau_max: 10.5}
references:
  speed_rpm: [[0.0, 0.0], [0.01, 1000.0], [0.15, 2000.0]]
metrics: {signal: speed, t_step: 0.15}
seed_values:
  voltage.u_applied_max_V: {value: 280.0, bound: "at_most", class: "identity", note: "identity: the seed's 'high but feasible voltage peak': a constrained MPC keeps the voltage within its 280 V circle by construction"}
