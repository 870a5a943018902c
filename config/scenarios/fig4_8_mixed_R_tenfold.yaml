name: fig4_8_mixed_R_tenfold
description: >
  Deadbeat with mixed feedback/feedforward linearization (q = 0.5, (3.44)) with fast estimator T_LP = 3 T_s, the controller's resistance R̂ = 10R. i_q step 0 -> 1 A at 2 ms, zero speed (the seed gives no step height; 1 A keeps the first deadbeat voltage, 115 V nominal and 196 V at L̂ = 1.7L, inside U_q = 215.6 V, i.e. in the linear range). Steady-state ê and u_R over the last 4 ms.
reproduces: "Fig. 4.8 (a): mixed deadbeat q = 0.5, R̂ = 10R, T_LP = 3 T_s"
seed_reports: "the response is identical to the conventional deadbeat of Fig. 4.1 (c), the resistance error is compensated by the disturbance estimator"
no_seed_number: "qualitative: 'identical to the conventional deadbeat of Fig. 4.1 (c)', the resistance error compensated; no number is printed"
seed: 1
T_s: 62.5e-6
duration: 0.012
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  deadbeat: {q: 0.5, T_LP: null}
  scale: {R_s: 10.0}
references:
  i_q: [[0.0, 0.0], [0.002, 1.0]]
metrics: {signal: i_q, estimate: true, tail: 0.004}
