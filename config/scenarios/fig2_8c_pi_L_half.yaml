name: fig2_8c_pi_L_half
description: PI symmetric optimum with the controller assuming half the inductance (L̂ = L/2), zero speed, i_q step 0 -> 2 A at 2 ms.
reproduces: "Fig. 2.8 (c): PI, symmetric optimum, L̂ = L/2, 0 rpm"
seed_reports: "settling time doubled"
seed: 1
T_s: 62.5e-6
duration: 0.008
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller: {type: pi, scale: {L_d: 0.5, L_q: 0.5}}
references:
  i_q: [[0.0, 0.0], [0.002, 2.0]]
metrics: {signal: i_q}
seed_values:
  step.settling_time: {value: 2.0, relative_to: "fig2_8a_pi_nominal", class: "prediction", note: "seed: the settling time doubled against the nominal Fig. 2.8 (a) (the ratio; the seed prints no settling times)"}
