name: fig2_8b_pi_L_double
description: PI symmetric optimum with the controller assuming twice the inductance (L̂ = 2L, Δ = 1), zero speed, i_q step 0 -> 2 A at 2 ms. Stability limit (analysis summary) of the derived loop with the exact plant 3.52 L, of the printed (2.37) 3.50 L (the seed states Δ = 1.7, L̂ = 2.7 L).
reproduces: "Fig. 2.8 (b): PI, symmetric optimum, L̂ = 2L, 0 rpm"
seed_reports: "a badly damped oscillation and a much stronger overshoot; stability limit stated at Δ = 1.7 (L̂ = 2.7 L)"
seed: 1
T_s: 62.5e-6
duration: 0.008
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller: {type: pi, scale: {L_d: 2.0, L_q: 2.0}}
references:
  i_q: [[0.0, 0.0], [0.002, 2.0]]
metrics: {signal: i_q, analysis: true}
seed_values:
  overshoot_relative_to_2_8a: {value: 1.5, path: step.overshoot, class: bound, bound: at_least, relative_to: fig2_8a_pi_nominal, figure: "Fig. 2.8 (b) vs (a): much stronger overshoot", note: "bound on a ratio: the seed says only \"much stronger overshoot\" than (a), read as at least 1.5 times (a)'s overshoot (both ours, so the ratio does not carry (a)'s 40.4 % vs 31 %)"}
  analysis.pi_stability_limit: {value: 2.7, class: misprint, model: analysis.pi_stability_limit_2_37, note: "seed: stability limit at Δ = 1.7, i.e. L̂ = 2.7 L; its printed (2.37) gives 3.50 (exactly 7/2 for R = 0), the derived loop with the exact plant 3.52 (the bench agrees, test_seed_pi)"}
