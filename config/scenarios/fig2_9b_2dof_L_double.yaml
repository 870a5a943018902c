name: fig2_9b_2dof_L_double
description: Two-degree-of-freedom (model feedforward + PI on the delayed reference) symmetric optimum with the controller assuming twice the inductance (L̂ = 2L, Δ = 1), zero speed, i_q step 0 -> 1 A at 2 ms.
reproduces: "Fig. 2.9 (b): 2DoF (feedforward + PI), symmetric optimum, L̂ = 2L, 0 rpm"
seed_reports: "feedforward error very high, close to the stability limit, same oscillations as without feedforward"
no_seed_number: "qualitative: oscillations close to the stability limit, 'the same as without feedforward' (Fig. 2.8 b); no number is printed"
seed: 1
T_s: 62.5e-6
duration: 0.008
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller: {type: pi, pi: {two_dof: true}, scale: {L_d: 2.0, L_q: 2.0}}
references:
  i_q: [[0.0, 0.0], [0.002, 1.0]]
metrics: {signal: i_q}
