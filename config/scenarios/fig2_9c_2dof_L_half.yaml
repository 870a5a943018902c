name: fig2_9c_2dof_L_half
description: Two-degree-of-freedom (model feedforward + PI on the delayed reference) symmetric optimum with the controller assuming half the inductance (L̂ = L/2), zero speed, i_q step 0 -> 1 A at 2 ms.
reproduces: "Fig. 2.9 (c): 2DoF (feedforward + PI), symmetric optimum, L̂ = L/2, 0 rpm"
seed_reports: "both control paths act too little (slow)"
no_seed_number: "qualitative: both control paths act too little (a slow response); no number is printed"
seed: 1
T_s: 62.5e-6
duration: 0.008
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller: {type: pi, pi: {two_dof: true}, scale: {L_d: 0.5, L_q: 0.5}}
references:
  i_q: [[0.0, 0.0], [0.002, 1.0]]
metrics: {signal: i_q}
