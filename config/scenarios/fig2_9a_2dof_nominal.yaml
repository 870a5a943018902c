name: fig2_9a_2dof_nominal
description: Two-degree-of-freedom (model feedforward + PI on the delayed reference) symmetric optimum at nominal inductance, zero speed, i_q step 0 -> 1 A at 2 ms.
reproduces: "Fig. 2.9 (a): 2DoF (feedforward + PI), symmetric optimum, nominal parameters, 0 rpm"
seed_reports: "very satisfactory reference response at nominal parameters"
no_seed_number: "qualitative: the picture shows a 'very satisfactory' reference response at nominal parameters; no number is printed"
seed: 1
T_s: 62.5e-6
duration: 0.008
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller: {type: pi, pi: {two_dof: true}}
references:
  i_q: [[0.0, 0.0], [0.002, 1.0]]
metrics: {signal: i_q}
