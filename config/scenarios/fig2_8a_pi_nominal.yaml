name: fig2_8a_pi_nominal
description: PI symmetric optimum at nominal inductance, zero speed, i_q step 0 -> 2 A at 2 ms.
reproduces: "Fig. 2.8 (a): PI, symmetric optimum, nominal parameters, 0 rpm"
seed_reports: "characteristic overshoot 40.4 % (measured); the discrete loop (2.37) gives about 31 %"
seed: 1
T_s: 62.5e-6
duration: 0.008
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller: {type: pi}
references:
  i_q: [[0.0, 0.0], [0.002, 2.0]]
metrics: {signal: i_q, analysis: true}
seed_values:
  step.overshoot: {value: 40.4, class: "prediction", model: "analysis.pi_overshoot_euler_pct", note: "prediction (the bench run against the seed's bench measurement; it fails): the seed's 40.4 % is measured on its bench, not computed from (2.37), so it is no misprint; its own loop (2.36)/(2.37) (Euler plant, as printed) gives 31 % (shown beside ours), our bench (exact plant) 31.1 %"}
